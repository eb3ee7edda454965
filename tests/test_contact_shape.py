"""The foot-print shape function g(s) = sin(a) - a cos(a), s = sin(a), used by the kernel.

The kernel evaluates g with a polynomial in u = s^2 instead of asin; this checks it against the
exact Taylor series (rational coefficients computed here with `fractions`) and against the
closed form, and that regenerating the fit reproduces the shipped coefficients.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from truckride_sweep.model.contact import _SHAPE_COEFFS, _SHAPE_U_MAX, footprint_shape


def series_coefficients(n_terms: int = 80) -> list[float]:
    """g(s)/s^3 = sum_k c_k u^k from asin(s) = sum a_n s^(2n+1) and sqrt(1-u) = sum b_m u^m:
    g = s - s sqrt(1 - u) asin(s)/s, so c_k = -(a * b)_(k+1) (Cauchy product)."""
    a = [Fraction(math.comb(2 * n, n), 4**n * (2 * n + 1)) for n in range(n_terms + 1)]
    b = []
    for m in range(n_terms + 1):
        c = Fraction(1)
        for j in range(m):
            c *= Fraction(1, 2) - j
        b.append(c / math.factorial(m) * (-1) ** m)
    prod = [sum(a[n] * b[k - n] for n in range(k + 1)) for k in range(n_terms + 1)]
    assert prod[0] == 1
    return [float(-p) for p in prod[1:]]


SERIES = series_coefficients()


def g_series(s: float) -> float:
    u = s * s
    return s**3 * sum(c * u**k for k, c in enumerate(SERIES))


def test_series_leading_terms():
    """Hand expansion: g = s^3/3 + 2 s^5/15 + 8 s^7/105 + ..."""
    assert SERIES[:3] == pytest.approx([1 / 3, 2 / 15, 8 / 105], rel=1e-15)


def test_polynomial_relative_error_below_1e14():
    """Over the fitted range (0 < u <= 0.36) the polynomial is within 1e-14 relative of the
    series (the Chebyshev fit's error is 4e-15; the series is summed to 80 terms, 0.36^80)."""
    worst = 0.0
    for s in np.linspace(1e-4, math.sqrt(_SHAPE_U_MAX), 3001):
        worst = max(worst, abs(footprint_shape(float(s)) / g_series(float(s)) - 1.0))
    assert worst < 1e-14


def test_closed_form_beyond_the_fit_and_continuity():
    """Above u = 0.36 the exact expression is used; both branches agree at the switch to 1e-14."""
    for s in (0.61, 0.7, 0.9, 0.999, 1.0):
        a = math.asin(s)
        assert footprint_shape(s) == pytest.approx(math.sin(a) - a * math.cos(a), rel=1e-14)
    s0 = math.sqrt(_SHAPE_U_MAX)
    below, above = footprint_shape(s0 * (1 - 1e-12)), footprint_shape(s0 * (1 + 1e-12))
    assert above == pytest.approx(below, rel=1e-10)


def test_coefficients_regenerate():
    """A degree-14 Chebyshev fit on [0, 0.36] to the series gives the shipped polynomial: the
    same values within 1e-14 absolute over the range (g/s^3 lies between 1/3 and 0.42 there),
    and both within 1e-14 of the series.

    The values are compared, not the monomial coefficients: those of a degree-14 fit are
    ill-conditioned, and the least-squares solve of another LAPACK build (an AMD EPYC with
    numpy 2.4's OpenBLAS) moves the high-order ones by up to 0.1 while the polynomial's values
    move by 7e-15."""
    x = np.linspace(0.0, _SHAPE_U_MAX, 4001)
    y = np.array([sum(c * u**k for k, c in enumerate(SERIES)) for u in x])
    cheb = np.polynomial.chebyshev.Chebyshev.fit(x, y, 14, domain=[0, _SHAPE_U_MAX])
    poly = cheb.convert(kind=np.polynomial.Polynomial, domain=[0, _SHAPE_U_MAX],
                        window=[0, _SHAPE_U_MAX])
    shipped = np.polynomial.Polynomial(_SHAPE_COEFFS)
    assert np.max(np.abs(poly(x) - shipped(x))) < 1e-14
    assert np.max(np.abs(shipped(x) - y)) < 1e-14
    assert np.max(np.abs(poly(x) - y)) < 1e-14
    # the low-order coefficients are well determined: the series' own to 1e-9
    np.testing.assert_allclose(_SHAPE_COEFFS[:4], SERIES[:4], atol=1e-9)
