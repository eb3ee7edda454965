"""Tire-road contact (docs/model.md section 3): the adaptive foot-print tire and the
point-contact tire.

The jitted functions take only arrays and scalars and never validate (the time loop of
`kernel` calls them); `footprint_geometry` inspects one contact and checks its inputs. The road
is a rigid polyline through uniformly spaced samples ``road_z[i]`` at ``x = i * dx``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.ndimage import maximum_filter1d

from truckride_sweep.core.checks import check_number, check_signal
from truckride_sweep.core.errors import InputError
from truckride_sweep.core.jitcache import refresh_cache_of
from truckride_sweep.core.pointers import data_pointer

#: Contact cases reported by `footprint_contact` (docs/model.md section 3.2).
CASE_NONE = 0  # no intersection: wheel hop
CASE_POINTS = 1  # road vertices inside the circle: P1, P2 on the entering / leaving segments
CASE_SEGMENT = 2  # no vertex inside, one or more segments of the shadow cut the circle


def shadow_halfwidth_samples(radius_m: float, spacing_m: float) -> int:
    """Half-width, in samples, of a window that always covers a wheel's shadow [X_c-R, X_c+R]."""
    return int(math.ceil(radius_m / spacing_m)) + 1


def road_tables(road_z: np.ndarray, radius_m: float, spacing_m: float) -> np.ndarray:
    """Per-sample lookup table of the contact search, shape (n, 2), C order.

    Column 0 is `shadow_max`; column 1 is 1 / |segment i|^2 = 1 / (dx^2 + (z[i+1] - z[i])^2),
    the reciprocal the circle-segment quadratic needs, so that the time loop never divides by
    it (the last row repeats the previous segment's value and is never used).
    """
    z = np.asarray(road_z, dtype=np.float64)
    out = np.empty((z.size, 2))
    out[:, 0] = shadow_max(z, radius_m, spacing_m)
    dz = np.diff(z)
    inv = 1.0 / (spacing_m * spacing_m + dz * dz)
    out[:-1, 1] = inv
    out[-1, 1] = inv[-1]
    return out


def shadow_max(road_z: np.ndarray, radius_m: float, spacing_m: float) -> np.ndarray:
    """Highest road elevation within a shadow-covering window around every sample.

    ``out[i] = max(road_z[i-w : i+w+1])`` with ``w = shadow_halfwidth_samples``. The contact
    search uses it to bound the part of the shadow in which a road vertex can be inside the
    circle, so its cost follows the contact-patch length instead of the wheel diameter.
    """
    w = shadow_halfwidth_samples(radius_m, spacing_m)
    return maximum_filter1d(np.asarray(road_z, dtype=np.float64), size=2 * w + 1, mode="nearest")


@njit(nogil=True, cache=True, inline="always")
def _segment_roots(ax, az, dz_seg, dx, r2, inv_a):
    """Roots u1 <= u2 of |A + u D|^2 = R^2 for D = (dx, dz_seg), or NaN when none (2.24).

    ``inv_a`` is 1 / |D|^2 (from `road_tables`).
    """
    a = dx * dx + dz_seg * dz_seg
    b = ax * dx + az * dz_seg
    c = ax * ax + az * az - r2
    disc = b * b - a * c
    if disc < 0.0:
        return np.nan, np.nan
    sq = math.sqrt(disc)
    return (-b - sq) * inv_a, (-b + sq) * inv_a


@njit(nogil=True, cache=True, inline="always")
def footprint_contact(road_z, n, dx, aux, xc, zc, r, inv_06r):
    """Contact chord of a rigid circle on the road polyline (docs/model.md section 3.2;
    thesis (2.17)-(2.24)).

    Parameters
    ----------
    road_z : CPointer(float64)
        Road elevations on a uniform grid, ``x_i = i * dx`` (`data_pointer` of the array).
    n : int
        Number of road samples.
    dx : float
        Road spacing, m.
    aux : CPointer(float64)
        `road_tables` of the road for this radius (row-major pairs: shadow maximum, inverse
        squared segment length).
    xc, zc : float
        Wheel centre, m.
    r : float
        Wheel free radius R_w, m.
    inv_06r : float
        1 / (0.6 r), 1/m (a constant of the search's reach, precomputed: a division on the
        critical path otherwise).

    Returns
    -------
    case : int
        `CASE_NONE`, `CASE_POINTS` or `CASE_SEGMENT`.
    x1, z1, x2, z2 : float
        Chord end points P1 (rear) and P2 (front) relative to the wheel centre (0 when no contact).
    """
    r2 = r * r
    inv_dx = 1.0 / dx
    ic = int(xc * inv_dx)
    h = zc - aux[2 * ic]
    if h >= r:
        # The circle's lowest point is above every vertex of the shadow, and a segment never
        # rises above its higher end: no contact is possible.
        return CASE_NONE, 0.0, 0.0, 0.0, 0.0
    # Beyond |x - xc| = reach the lower arc is above the highest vertex of the shadow, so no
    # vertex out there can be inside; scanning only [xc - reach, xc + reach] is exact.
    # sqrt(a) <= (a + c^2) / (2 c) for any c > 0: an upper bound of the reach without a square
    # root on the critical path; c = 0.3 r is a typical contact half-length, where it is tight.
    reach = (r2 - h * h + 0.09 * r2) * inv_06r if h > 0.0 else r
    if reach > r:
        reach = r
    # floor + 1 rather than ceil: a vertex exactly at the (upper bound of the) reach lies where
    # the arc is at or above the shadow maximum, so it cannot be inside.
    i_lo = int((xc - reach) * inv_dx) + 1
    i_hi = int((xc + reach) * inv_dx)
    if i_lo < 1:
        i_lo = 1
    if i_hi > n - 2:
        i_hi = n - 2

    first = -1
    for i in range(i_lo, i_hi + 1):
        ex = i * dx - xc
        ez = road_z[i] - zc
        if ez >= 0.0 or ex * ex + ez * ez < r2:
            first = i
            break
    # Independent of the forward scan, so that both run at once.
    last = -1
    for i in range(i_hi, i_lo - 1, -1):
        ex = i * dx - xc
        ez = road_z[i] - zc
        if ez >= 0.0 or ex * ex + ez * ez < r2:
            last = i
            break
    if last >= 0:
        # P1: the segment entering the first inside vertex, lower root.
        ax = (first - 1) * dx - xc
        az = road_z[first - 1] - zc
        dzs = road_z[first] - road_z[first - 1]
        u1, _ = _segment_roots(ax, az, dzs, dx, r2, aux[2 * first - 1])
        x1 = ax + u1 * dx
        z1 = az + u1 * dzs
        # P2: the segment leaving the last inside vertex, upper root.
        bx = last * dx - xc
        bz = road_z[last] - zc
        dzs = road_z[last + 1] - road_z[last]
        _, u2 = _segment_roots(bx, bz, dzs, dx, r2, aux[2 * last + 1])
        x2 = bx + u2 * dx
        z2 = bz + u2 * dzs
        return CASE_POINTS, x1, z1, x2, z2

    # No vertex inside: segments may still cut the circle (frequent at coarse spacing, where
    # the patch is shorter than one segment). The cut is not always under the centre: near a
    # vertex on a slope, at touchdown or lift-off, it is the next segment over. Every point of
    # the polyline inside the circle is below the shadow maximum, hence within the reach, so
    # only the segments meeting [xc - reach, xc + reach] are candidates. As with vertices
    # inside, P1 is the entry on the first cutting segment and P2 the exit on the last.
    j_lo = int((xc - reach) * inv_dx)
    j_hi = int((xc + reach) * inv_dx)
    if j_lo < 0:
        j_lo = 0
    if j_hi > n - 2:
        j_hi = n - 2
    j1 = -1
    x1 = 0.0
    z1 = 0.0
    for j in range(j_lo, j_hi + 1):
        ax = j * dx - xc
        az = road_z[j] - zc
        dzs = road_z[j + 1] - road_z[j]
        u1, u2 = _segment_roots(ax, az, dzs, dx, r2, aux[2 * j + 1])
        if u1 > 0.0 and u2 < 1.0 and u2 > u1:
            j1 = j
            x1 = ax + u1 * dx
            z1 = az + u1 * dzs
            break
    if j1 < 0:
        return CASE_NONE, 0.0, 0.0, 0.0, 0.0
    for j in range(j_hi, j1 - 1, -1):
        ax = j * dx - xc
        az = road_z[j] - zc
        dzs = road_z[j + 1] - road_z[j]
        u1, u2 = _segment_roots(ax, az, dzs, dx, r2, aux[2 * j + 1])
        if u1 > 0.0 and u2 < 1.0 and u2 > u1:
            return CASE_SEGMENT, x1, z1, ax + u2 * dx, az + u2 * dzs
    return CASE_NONE, 0.0, 0.0, 0.0, 0.0


#: Coefficients of g(s)/s^3 = (sin a - a cos a)/s^3 as a polynomial in u = s^2, s = sin a, for
#: u <= `_SHAPE_U_MAX`: a degree-14 Chebyshev fit on [0, 0.36] to the exact Taylor series
#: (1/3 + 2/15 u + 8/105 u^2 + ...), converted to powers of u. Maximum relative error 4e-15
#: (tests/test_contact_shape.py regenerates and checks it). It replaces asin and one sqrt in
#: every force evaluation.
_SHAPE_COEFFS = (
    0.33333333333333437,
    0.13333333333303923,
    0.07619047622058281,
    0.050793648650678216,
    0.036940928833203025,
    0.028413667282327436,
    0.02277144924303079,
    0.018297499553517654,
    0.01898499437990837,
    -0.0037258014034706145,
    0.0768479971158244,
    -0.160320077253665,
    0.30742554658924787,
    -0.30946723617387395,
    0.17092526540250647,
)
#: Largest u = sin^2(alpha) of the polynomial (alpha <= 36.9 deg, patch <= 0.6 m at R = 0.5 m);
#: beyond it the exact expression is used.
_SHAPE_U_MAX = 0.36


@njit(nogil=True, cache=True, inline="always")
def footprint_shape_u(u):
    """(sin a - a cos a) / sin a as a function of u = sin^2 a, 0 <= u <= 1 (2.6).

    Taking u (not sin a) lets the caller start the polynomial before the square root of the
    chord is known.
    """
    if u <= _SHAPE_U_MAX:
        # Estrin's scheme: the 15 terms in four levels of independent fused multiply-adds
        # instead of Horner's chain of 14; the polynomial is on the critical path of every
        # right-hand side (its latency, not its operation count, sets the step's cost).
        c = _SHAPE_COEFFS
        u2 = u * u
        u4 = u2 * u2
        u8 = u4 * u4
        q0 = c[0] + c[1] * u
        q1 = c[2] + c[3] * u
        q2 = c[4] + c[5] * u
        q3 = c[6] + c[7] * u
        q4 = c[8] + c[9] * u
        q5 = c[10] + c[11] * u
        q6 = c[12] + c[13] * u
        r0 = q0 + q1 * u2
        r1 = q2 + q3 * u2
        r2 = q4 + q5 * u2
        r3 = q6 + c[14] * u2
        p = (r0 + r1 * u4) + (r2 + r3 * u4) * u8
        return u * p
    s = math.sqrt(u)
    return 1.0 - math.asin(s) * math.sqrt(1.0 - u) / s


@njit(nogil=True, cache=True, inline="always")
def footprint_shape(sin_a):
    """sin(alpha) - alpha cos(alpha) as a function of s = sin(alpha), 0 < s <= 1 (2.6)."""
    return sin_a * footprint_shape_u(sin_a * sin_a)


@njit(nogil=True, cache=True, inline="always")
def footprint_force(road_z, n, dx, aux, xc, zc, r, inv_2r, inv_06r, k_radial, c_tire, speed_ms,
                    zu_dot):
    """Vertical force of the adaptive foot-print tire (docs/model.md section 3.3; thesis (2.6),
    (2.11)-(2.16)).

    ``road_z``, ``n``, ``dx``, ``aux``, ``xc``, ``zc``, ``r``, ``inv_06r`` as in
    `footprint_contact`;
    ``inv_2r`` = 1 / (2 r) and ``k_radial`` = K_r. The chord P1P2 has half-angle alpha,
    sin(alpha) = |P1P2| / (2 r), and inclination gamma; the net force is normal to it:
    F_n = 2 K_r r (sin a - a cos a) - c_t (z_u' cos g - V sin g), F_t = max(F_n, 0) cos g.

    Returns
    -------
    force : float
        Vertical tire force F_t >= 0, N.
    sin_alpha : float
        sin of the contact half-angle (0 in wheel hop); the patch length is ``2 r sin_alpha``.
    """
    case, x1, z1, x2, z2 = footprint_contact(road_z, n, dx, aux, xc, zc, r, inv_06r)
    if case == CASE_NONE:
        return 0.0, 0.0
    cx = x2 - x1
    cz = z2 - z1
    chord2 = cx * cx + cz * cz
    if chord2 <= 0.0:
        return 0.0, 0.0
    u = chord2 * (inv_2r * inv_2r)
    if u > 1.0:
        u = 1.0
    # F_t = F_n cos(gamma) with sin(alpha) = |P1P2| / (2 r) and cos(gamma) = cx / |P1P2|: the
    # chord length cancels from the stiffness term and enters the damping term squared, so no
    # square root or division by it is on the critical path.
    ft = cx * (k_radial * footprint_shape_u(u)
               - c_tire * (zu_dot * cx - speed_ms * cz) / chord2)
    sin_a = math.sqrt(u)
    if ft <= 0.0:
        return 0.0, sin_a
    return ft, sin_a


@njit(nogil=True, cache=True, inline="always")
def point_force(road_z, dx, xc, zc, r, k_tire, c_tire, speed_ms, zu_dot):
    """Vertical force of the point-contact tire (docs/model.md section 3.4; thesis 2.2.1).

    ``road_z`` is a `data_pointer`; the caller keeps ``xc`` inside the road.
    """
    inv_dx = 1.0 / dx
    k = int(xc * inv_dx)
    frac = xc * inv_dx - k
    z0 = road_z[k]
    slope = (road_z[k + 1] - z0) * inv_dx
    z_road = z0 + frac * (road_z[k + 1] - z0)
    f = k_tire * (z_road - (zc - r)) + c_tire * (speed_ms * slope - zu_dot)
    if f <= 0.0:
        return 0.0
    return f


@njit(nogil=True, cache=True)
def _contact_of_arrays(road_z, dx, aux, xc, zc, r):
    return footprint_contact(
        data_pointer(road_z), road_z.shape[0], dx, data_pointer(aux), xc, zc, r, 1.0 / (0.6 * r)
    )


def footprint_geometry(
    road_z: np.ndarray, spacing_m: float, center_x_m: float, center_z_m: float, radius_m: float
) -> dict[str, float]:
    """Contact chord of a wheel at rest on a road polyline, for inspection and tests.

    Parameters
    ----------
    road_z : array_like
        Road elevations, m, at ``x = i * spacing_m``.
    spacing_m : float
        Road spacing, m.
    center_x_m, center_z_m : float
        Wheel centre, m.
    radius_m : float
        Wheel free radius, m.

    Returns
    -------
    dict
        ``case`` (0 none, 1 vertices inside, 2 no vertex inside but segments cut), the chord
        end points ``x1_m, z1_m, x2_m, z2_m`` (absolute), ``alpha_rad`` (half-angle),
        ``gamma_rad`` (inclination) and ``patch_length_m``.
    """
    z = np.ascontiguousarray(check_signal(road_z, "road_z", min_size=3))
    spacing_m = check_number(spacing_m, "spacing_m", "positive")
    radius_m = check_number(radius_m, "radius_m", "positive")
    if not (radius_m <= center_x_m <= (z.size - 1) * spacing_m - radius_m):
        raise InputError("the wheel's shadow must lie inside the road; move center_x_m.")
    aux = road_tables(z, radius_m, spacing_m)
    case, x1, z1, x2, z2 = _contact_of_arrays(z, spacing_m, aux, center_x_m, center_z_m, radius_m)
    if case == CASE_NONE:
        return {"case": 0, "x1_m": np.nan, "z1_m": np.nan, "x2_m": np.nan, "z2_m": np.nan,
                "alpha_rad": 0.0, "gamma_rad": 0.0, "patch_length_m": 0.0}
    chord = math.hypot(x2 - x1, z2 - z1)
    alpha = math.asin(min(1.0, 0.5 * chord / radius_m))
    return {
        "case": int(case),
        "x1_m": center_x_m + x1,
        "z1_m": center_z_m + z1,
        "x2_m": center_x_m + x2,
        "z2_m": center_z_m + z2,
        "alpha_rad": alpha,
        "gamma_rad": math.atan2(z2 - z1, x2 - x1),
        "patch_length_m": 2.0 * radius_m * math.sin(alpha),
    }


@njit(nogil=True, cache=True, fastmath={"contract"}, error_model="numpy")
def footprint_force_call(road_z, n, dx, aux, xc, zc, r, inv_2r, inv_06r, k_radial, c_tire,
                         speed_ms, zu_dot):
    """`footprint_force` as a function of its own, called rather than inlined (the
    specialised kernels, `model.specialise`: one copy of the contact search instead of one
    per tire set keeps their compilation short), compiled with the kernel's floating-point
    options, so that its results are the inlined search's."""
    return footprint_force(road_z, n, dx, aux, xc, zc, r, inv_2r, inv_06r, k_radial, c_tire,
                           speed_ms, zu_dot)


# Before any cached function of this folder is loaded (core/jitcache.py says why).
refresh_cache_of(footprint_force_call)
