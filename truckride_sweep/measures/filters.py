"""ISO 2631-1 weightings as causal digital filters (docs/model.md section 7): second-order
sections designed for a sampling rate (matched z transform plus a closed-form least-squares
correction), the lowest rate each weighting supports, the per-sample numba update the kernel
runs (two filters at a time, on the lanes of one vector instruction), and `weight_causal` for a
whole record.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit
from numba.core import types
from numba.extending import intrinsic
from scipy import signal as sps

from truckride_sweep.core import lanes
from truckride_sweep.core.checks import check_number, check_signal
from truckride_sweep.core.errors import InputError
from truckride_sweep.core.jitcache import refresh_cache_of
from truckride_sweep.measures.weightings import (
    WEIGHTINGS,
    WeightingParameters,
    weighting_parameters,
)

__all__ = [
    "DESIGN_BAND_HZ",
    "MIN_SAMPLE_RATE_HZ",
    "check_sample_rate",
    "check_time_step",
    "pair_coefficients",
    "pair_state_size",
    "sos_pair_step_at",
    "weight_causal",
    "weighting_coefficients",
    "weighting_sos",
]

#: Band over which the digital response is fitted to the analog one (Hz); the tolerance
#: (1 % and 2 deg to 40 Hz, 3 % to 80 Hz) is stated over 0.5-80 Hz.
DESIGN_BAND_HZ = (0.2, 80.0)
_FIT_POINTS = 600

#: Lowest sampling rate (Hz) at which each weighting's design follows Annex A within 1 % and
#: 2 deg from 0.5 to 40 Hz and 3 % from 40 to 80 Hz. Found by a scan in 1 Hz steps from 150 to
#: 300 Hz (tests/test_filters.py, `lowest_supported_rate`), on the union of 2001
#: log-spaced and 2001 evenly spaced frequencies over 0.5-80 Hz; the 3 % at 80 Hz is what binds
#: (measured 2.92-3.00 % at these rates, 3.02-3.11 % 1 Hz below).
MIN_SAMPLE_RATE_HZ: dict[str, float] = {"Wk": 220.0, "We": 216.0, "Wd": 217.0, "Wc": 218.0}


def _analog_sections(p: WeightingParameters) -> list[tuple[np.ndarray, np.ndarray]]:
    """Annex A sections as (numerator, denominator) coefficients in s, highest power first."""
    w1, w2, w3, w4 = (2.0 * math.pi * f for f in (p.f1_hz, p.f2_hz, p.f3_hz, p.f4_hz))
    sections = [
        ([p.gain, 0.0, 0.0], [1.0, w1 / p.q1, w1 * w1]),  # Hh (the gain K rides on it)
        ([0.0, 0.0, w2 * w2], [1.0, w2 / p.q2, w2 * w2]),  # Hl
        ([0.0, w4 * w4 / w3, w4 * w4], [1.0, w4 / p.q4, w4 * w4]),  # Ht
    ]
    if p.f5_hz is not None:
        w5, w6 = 2.0 * math.pi * p.f5_hz, 2.0 * math.pi * p.f6_hz
        sections.append(([1.0, w5 / p.q5, w5 * w5], [1.0, w6 / p.q6, w6 * w6]))  # Hs
    return [(np.array(b), np.array(a)) for b, a in sections]


def _matched_quadratic(c1: float, c0: float, t: float) -> np.ndarray:
    """[1, d1, d2] whose roots in z are exp(r T) for the roots r of s^2 + c1 s + c0."""
    disc = 0.25 * c1 * c1 - c0
    root = math.sqrt(abs(disc)) * t
    spread = math.cos(root) if disc < 0.0 else math.cosh(root)
    return np.array([1.0, -2.0 * math.exp(-0.5 * c1 * t) * spread, math.exp(-c1 * t)])


def _poly_zinv(c: np.ndarray, zinv: np.ndarray) -> np.ndarray:
    return c[0] + zinv * (c[1] + zinv * c[2])


def _fit_gain(model: np.ndarray, target: np.ndarray, weight: np.ndarray) -> float:
    """Real g minimising sum |weight (g model - target)|^2 (closed form)."""
    w2 = weight * weight
    return float(np.sum(w2 * (np.conj(model) * target).real) / np.sum(w2 * np.abs(model) ** 2))


@lru_cache(maxsize=64)
def _design(name: str, fs: float) -> np.ndarray:
    """Second-order sections (scipy layout, read-only) of weighting `name` at `fs` Hz.

    Each analog section (Hh, Hl, Ht, Hs) becomes one biquad by the matched z transform,
    z = exp(s T), which keeps its poles and finite zeros exact (so the DC zero of Hh is exact
    and the modes decay at the analog rates); the gains of Hh and Hs and the numerator of Hl
    (standing in for the three zeros at s = infinity of Hl Ht) are then fitted to the analog
    response over `DESIGN_BAND_HZ`. Why this mapping (measured at 1 kHz, worst weighting,
    magnitude and phase over 0.5-40 Hz / magnitude over 40-80 Hz): this design 0.002 %,
    0.018 deg / 0.007 %; bilinear 0.56 %, 0.27 deg / 3.4 %; bilinear with Hl prewarped to
    100 Hz 0.41 %, 1.0 deg / 1.4 %; plain matched z 1.6 %, 1.1 deg / 6.2 %. The tolerance then
    holds down to 216-220 Hz (bilinear: 1065 Hz) at the bilinear cascade's cost per sample.

    Unvalidated: `name` is a key of WEIGHTINGS; any fs > 0 is designed (tests probe rates below
    the supported minimum). Closed form, no iteration and no random start.
    """
    p = WEIGHTINGS[name]
    t = 1.0 / fs
    analog = _analog_sections(p)
    f = np.linspace(DESIGN_BAND_HZ[0], min(DESIGN_BAND_HZ[1], 0.45 * fs), _FIT_POINTS)
    s = 2j * np.pi * f
    zinv = np.exp(-s * t)
    h = [np.polyval(b, s) / np.polyval(a, s) for b, a in analog]
    den = [_matched_quadratic(a[1], a[2], t) for _b, a in analog]
    a_of = [_poly_zinv(d, zinv) for d in den]

    # Hh: the double zero at s = 0 maps to z = 1 exactly, so the DC gain is exactly 0.
    num_h = np.array([1.0, -2.0, 1.0])
    num_h = num_h * _fit_gain(_poly_zinv(num_h, zinv) / a_of[0], h[0], 1.0 / np.abs(h[0]))

    # Ht keeps its matched zero at exp(-w3 T); Hl's numerator is fitted so that Hl Ht follows
    # the analog product (linear least squares on real and imaginary parts, relative weight).
    num_t = np.array([1.0, -math.exp(-2.0 * math.pi * p.f3_hz * t), 0.0])
    target = h[1] * h[2]
    base = _poly_zinv(num_t, zinv) / (a_of[1] * a_of[2])
    weight = 1.0 / np.abs(target)
    cols = np.stack([base, base * zinv, base * zinv * zinv], axis=1) * weight[:, None]
    rhs = target * weight
    m = np.concatenate([cols.real, cols.imag])
    scale = np.linalg.norm(m, axis=0)
    num_l = np.linalg.lstsq(m / scale, np.concatenate([rhs.real, rhs.imag]), rcond=None)[0]
    num_l = num_l / scale

    rows = [np.r_[num_h, den[0]], np.r_[num_l, den[1]], np.r_[num_t, den[2]]]
    if len(analog) == 4:
        # Hs: matched zeros, gain fitted.
        b, _a = analog[3]
        num_s = _matched_quadratic(b[1] / b[0], b[2] / b[0], t)
        model = _poly_zinv(num_s, zinv) / a_of[3]
        rows.append(np.r_[num_s * _fit_gain(model, h[3], 1.0 / np.abs(h[3])), den[3]])
    sos = np.array(rows, dtype=np.float64)
    sos.setflags(write=False)
    return sos


def _dt_bound_s(rate_hz: float) -> float:
    """1 / rate_hz rounded down to three significant figures."""
    dt = 1.0 / rate_hz
    scale = 10.0 ** (math.floor(math.log10(dt)) - 2)
    return math.floor(dt / scale) * scale


def check_sample_rate(name: str, sample_rate_hz: float) -> None:
    """Raise `InputError` if `sample_rate_hz` is too low for the digital weighting `name`.

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc" (case-insensitive).
    sample_rate_hz : float
        Rate at which the filter runs (1 / dt_s in the simulation kernel), Hz.

    Raises
    ------
    InputError
        Unknown weighting, a rate that is not a positive number, or a rate below
        `MIN_SAMPLE_RATE_HZ[name]`.
    """
    key = weighting_parameters(name).name
    fs = check_number(sample_rate_hz, "sample_rate_hz", "positive")
    low = MIN_SAMPLE_RATE_HZ[key]
    if fs < low:
        raise InputError(
            f"the {key} weighting needs a sampling rate of at least {low:g} Hz to follow "
            f"ISO 2631-1 Annex A within tolerance but gets {fs:g} Hz; use dt_s <= "
            f"{_dt_bound_s(low):g} s."
        )


def check_time_step(names, dt_s: float, what: str = "the ride measures") -> None:
    """Raise `InputError` if a filter run once per step of `dt_s` seconds (at 1/dt_s) is too
    coarse for any weighting of `names`; the sentence names dt_s, the weighting, the rate it
    needs and the largest dt_s that works. `dt_s` must already be a positive number."""
    for name in names:
        key = weighting_parameters(name).name
        low = MIN_SAMPLE_RATE_HZ[key]
        if 1.0 / dt_s < low:
            raise InputError(
                f"dt_s = {dt_s:g} s is too coarse for the ISO 2631-1 {key} weighting of {what} "
                f"(its filter runs at 1/dt_s = {1.0 / dt_s:.4g} Hz and needs at least {low:g} "
                f"Hz); use dt_s <= {_dt_bound_s(low):g} s."
            )


def weighting_sos(name: str, sample_rate_hz: float) -> np.ndarray:
    """Second-order sections of an ISO 2631-1 weighting at a sampling rate (cached, read-only).

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc" (case-insensitive).
    sample_rate_hz : float
        Sampling rate in Hz, at least `MIN_SAMPLE_RATE_HZ[name]`.

    Returns
    -------
    numpy.ndarray
        (n_sections, 6) float64 rows [b0, b1, b2, 1, a1, a2] as `scipy.signal.sosfilt` takes
        them: sections Hh, Hl, Ht and (Wk only) Hs, band limiting included.
    """
    check_sample_rate(name, sample_rate_hz)
    return _design(weighting_parameters(name).name, float(sample_rate_hz))


@lru_cache(maxsize=64)
def _flat(name: str, fs: float) -> np.ndarray:
    sos = _design(name, fs)
    flat = np.ascontiguousarray(np.delete(sos, 3, axis=1).ravel())
    flat.setflags(write=False)
    return flat


def weighting_coefficients(name: str, sample_rate_hz: float, *,
                           below_minimum_rate: bool = False) -> np.ndarray:
    """The sections of `weighting_sos` as one flat float64 array (read-only; two of them
    make the coefficients of `sos_pair_step_at` with `pair_coefficients`).

    With ``below_minimum_rate=True`` a rate under `MIN_SAMPLE_RATE_HZ` is designed too (the
    design exists at any rate, but no longer follows Annex A within tolerance: for studies of
    coarse time steps only).

    Returns
    -------
    numpy.ndarray
        [b0, b1, b2, a1, a2] of each section in turn, length 5 * n_sections.
    """
    if below_minimum_rate:
        check_number(sample_rate_hz, "sample_rate_hz", "positive")
    else:
        check_sample_rate(name, sample_rate_hz)
    return _flat(weighting_parameters(name).name, float(sample_rate_hz))


#: Coefficients per stage of a pair of filters (`pair_coefficients`): b0, b1, b2, -a1, -a2, each
#: on four lanes (section v of lane 0 and of lane 1, then section v + M of each).
PAIR_COEFS = 20
#: States per stage: s1 and s2 of the transposed direct form II, each on the four lanes.
PAIR_STATES = 8
#: After a pair's stages, its last stage's first-half output of the previous sample (two
#: lanes), which the second half takes one sample later (`sos_pair_step_at`).
PAIR_CARRY = 2
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0, 0.0])


@njit(inline="always", cache=True, nogil=True)
def pair_state_size(n_stages):
    """Floats of state a pair of `n_stages` stages takes (`sos_pair_step_at`)."""
    return PAIR_STATES * n_stages + PAIR_CARRY


def pair_coefficients(coef_a: np.ndarray | None, coef_b: np.ndarray | None) -> np.ndarray:
    """Two filters' sections (`weighting_coefficients`, or None: no filter) laid out for
    `sos_pair_step_at`: 2 M sections per lane in M stages, stage v holding sections v and
    v + M of both lanes; per stage [b0, b1, b2, -a1, -a2], each as (lane 0 section v, lane 1
    section v, lane 0 section v + M, lane 1 section v + M).

    The filters are padded with identity sections (b0 = 1, the rest 0), which pass their
    input through exactly (1 x + 0 = x; their states stay 0), to the longer one's length
    rounded up to even, at least 2: a missing filter is a delay of one sample like the rest.

    Returns
    -------
    numpy.ndarray
        float64, `PAIR_COEFS` per stage (``size // PAIR_COEFS`` stages, at least one).
    """
    rows = [np.zeros((0, 5)) if c is None else np.asarray(c, dtype=np.float64).reshape(-1, 5)
            for c in (coef_a, coef_b)]
    n = max(max(r.shape[0] for r in rows), 2)
    n += n % 2
    sign = np.array([1.0, 1.0, 1.0, -1.0, -1.0])
    padded = [np.vstack([r, np.tile(_IDENTITY, (n - r.shape[0], 1))]) * sign for r in rows]
    m = n // 2
    # (stage, coefficient, half, lane): half 0 holds sections 0 .. M - 1, half 1 the rest
    quad = np.stack([np.stack([p[:m], p[m:]], axis=2) for p in padded], axis=3)
    return np.ascontiguousarray(quad.ravel())


@intrinsic
def _stage(typingctx, coef, c, state, s, xa, xb, xc, xd):
    """One stage of `sos_pair_step_at` (two biquad sections of each lane): coefficients at
    ``coef[c : c + 20]``, states at ``state[s : s + 8]``, input lanes (xa, xb, xc, xd);
    returns the four output lanes."""
    if not (lanes.accepts(coef) and lanes.accepts(state) and isinstance(c, types.Integer)
            and isinstance(s, types.Integer)):
        return None
    f64 = types.float64
    sig = types.UniTuple(f64, 4)(coef, c, state, s, f64, f64, f64, f64)

    def codegen(context, builder, signature, args):
        ty = signature.args
        cp = lanes.data_address(context, builder, ty[0], args[0])
        sp = lanes.data_address(context, builder, ty[2], args[2])
        ci = lanes.index_i64(context, builder, args[1], ty[1])
        si = lanes.index_i64(context, builder, args[3], ty[3])
        x = lanes.pack_quad(builder, *args[4:])
        b0, b1, b2, na1, na2 = (lanes.load_quad(builder, cp, ci, 4 * k) for k in range(5))
        s1 = lanes.load_quad(builder, sp, si, 0)
        s2 = lanes.load_quad(builder, sp, si, 4)
        # y = b0 x + s1; s1 <- b1 x - a1 y + s2; s2 <- b2 x - a2 y (sosfilt's recursion)
        y = lanes.fma(builder, b0, x, s1)
        s1 = lanes.fma(builder, b1, x, lanes.fma(builder, na1, y, s2))
        s2 = lanes.fma(builder, b2, x, builder.fmul(na2, y))
        lanes.store_quad(builder, s1, sp, si, 0)
        lanes.store_quad(builder, s2, sp, si, 4)
        return context.make_tuple(builder, signature.return_type,
                                  [lanes.lane(builder, y, k) for k in range(4)])

    return sig, codegen


@njit(inline="always", cache=True, nogil=True)
def sos_pair_step_at(coef, c0, state, s0, n_stages, xa, xb):
    """Advance two cascades of biquads by one input sample each; return their output samples
    of the sample before (0, 0 at the first call).

    The digital weighting of docs/model.md section 7 (thesis (3.12)-(3.16)) with the
    coefficients of `weighting_coefficients` laid out by `pair_coefficients`: transposed
    direct form II per section, the recursion of `scipy.signal.sosfilt`, each product and sum
    rounded as one fused multiply-add on every machine. The 2 M sections of each cascade run
    as a wavefront on four lanes: at sample n the first M sections of both channels take
    sample n while the last M take the first half's output of sample n - 1, so each vector
    instruction advances two sections of each channel and every section does exactly the
    arithmetic of the cascade run in order (the outputs are those of the in-order cascade, a
    sample later). After the record's last sample, one call with zero input returns that
    sample's outputs (and ends the filters).

    Stage v uses ``coef[c0 + 20 v : c0 + 20 v + 20]`` and updates ``state[s0 + 8 v : s0 + 8 v
    + 8]``; the first half's carried output sits at ``state[s0 + 8 M : s0 + 8 M + 2]``
    (`pair_state_size`), so several pairs share one coefficient and one state array (arrays
    or `data_pointer`s). No validation, no allocation.
    """
    o = s0 + PAIR_STATES * n_stages
    xc = state[o]
    xd = state[o + 1]
    for v in range(n_stages):
        xa, xb, xc, xd = _stage(coef, c0 + PAIR_COEFS * v, state, s0 + PAIR_STATES * v,
                                xa, xb, xc, xd)
    state[o] = xa
    state[o + 1] = xb
    return xc, xd


def weight_causal(name: str, signal, sample_rate_hz: float) -> np.ndarray:
    """Weight a record from t = 0 with the causal digital ISO 2631-1 filter, as an instrument.

    The filter starts from rest at the first sample (zero state) and runs over the whole
    record; take the rms or VDV over the part after the start-up transient (the run-in).

    Parameters
    ----------
    name : str
        "Wk", "We", "Wd" or "Wc" (case-insensitive).
    signal : array_like
        One-dimensional record, finite, at least 2 samples (m/s^2, or rad/s^2 for We).
    sample_rate_hz : float
        Sampling rate in Hz, at least `MIN_SAMPLE_RATE_HZ[name]`.

    Returns
    -------
    numpy.ndarray
        Weighted record, float64, same length and unit as `signal`.
    """
    sos = weighting_sos(name, sample_rate_hz)
    # sosfilt's Cython layer wants writable coefficients; the cached array is read-only.
    return sps.sosfilt(np.array(sos), check_signal(signal, "signal"))


# Before any cached function of this folder is loaded (core/jitcache.py says why).
refresh_cache_of(sos_pair_step_at)
