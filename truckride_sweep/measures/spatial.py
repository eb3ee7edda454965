"""Road damage where it happens (docs/spatial.md): tyre forces binned on a fixed grid of road
position, the aggregate fourth-power force along the road and its 95th percentile against its
static value (Cole & Cebon 1992), the weighted stress factor (Cebon 1993; Eisenmann 1975),
fleets of jobs on one road, and the spatial repeatability between two force patterns.
Pure numpy; any number of axles (arrays shaped (n_axles, n)).
"""

from __future__ import annotations

import math

import numpy as np

from truckride_sweep.core.checks import check_number
from truckride_sweep.core.errors import InputError

__all__ = [
    "DAMAGE_EXPONENT",
    "MIN_BINS",
    "PERCENTILE",
    "WHEEL_PATHS",
    "aggregate_force",
    "axle_names",
    "bin_along_road",
    "common_bins",
    "eisenmann_factor",
    "fleet_aggregate",
    "gaussian_percentile_ratio",
    "independent_r_sd",
    "job_spatial",
    "percentile_ratio",
    "repeatability",
    "spatial_measure_names",
    "spatial_measures_doc",
    "weighted_stress_factor",
]

#: Damage exponent n of the fourth-power law (AASHO; Eisenmann; Cebon).
DAMAGE_EXPONENT = 4
#: Percentile of the aggregate force over road positions taken as the criterion.
PERCENTILE = 95.0
#: Fewest bins common to every axle a job must cover (so that a 95th percentile means something).
MIN_BINS = 20


def axle_names(n_axles: int) -> tuple[str, ...]:
    """``axle1 .. axleN``, front to rear."""
    return tuple(f"axle{k + 1}" for k in range(n_axles))


#: The wheel paths of a 3-D job (docs/spatial.md section 7), in the order of its tire sets.
WHEEL_PATHS = ("left", "right")


def _row_names(n_axles: int, wheels: tuple[str, ...] | None) -> list[str]:
    """``axle1 ..`` or, with wheel paths, ``axle1_left, axle1_right, axle2_left ..``."""
    if not wheels:
        return list(axle_names(n_axles))
    return [f"{a}_{w}" for a in axle_names(n_axles) for w in wheels]


def spatial_measure_names(n_axles: int, wheels: tuple[str, ...] | None = None) -> list[str]:
    """Metrics columns of `job_spatial`, in order; with `wheels` (a 3-D job's
    `WHEEL_PATHS`) the per-path ratios and the per-wheel columns."""
    rows = _row_names(n_axles, wheels)
    paths = [f"aggregate_p95_ratio_{w}" for w in wheels or ()]
    return (["aggregate_p95_ratio", *paths, *[f"aggregate_p95_ratio_{a}" for a in rows], "wsf",
             "spatial_length_m", *[f"static_load_{a}_n" for a in rows]])


def spatial_measures_doc(n_axles: int, wheels: tuple[str, ...] | None = None
                         ) -> dict[str, str]:
    """Column -> "unit: description" of the spatial measures (as `metrics.MEASURES`)."""
    out = {"aggregate_p95_ratio":
           "1: 95th percentile over the road of the aggregate force sum_j F_j^4 (bins of the "
           "road grid), divided by its static value sum_j P_j^4"
           + ("; in 3-D the larger of the two wheel paths'" if wheels else "")}
    for w in wheels or ():
        out[f"aggregate_p95_ratio_{w}"] = (
            f"1: the same on the {w} wheel path alone (the {w} wheels of every axle)")
    for a in _row_names(n_axles, wheels):
        out[f"aggregate_p95_ratio_{a}"] = (
            f"1: 95th percentile over the road of ({a} force / its static load)^4")
    out["wsf"] = ("1: weighted stress factor sum_j mean(F_j^4) / sum_j P_j^4 over the metric "
                  "window (Eisenmann 1 + 6 s^2 + 3 s^4 for a Gaussian force)")
    out["spatial_length_m"] = "m: road length of the bins every axle covers"
    for a in _row_names(n_axles, wheels):
        out[f"static_load_{a}_n"] = f"N: static load of {a}, the reference of its ratios"
    return out


# --------------------------------------------------------------------------- binning
def bin_along_road(x_m, force_n, bin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean force per bin of the road grid ``[k bin_m, (k + 1) bin_m)``, k = 0, 1, ...

    The grid is anchored at x = 0 of the road, so it depends on the road and `bin_m` only:
    every job on the road lands on the same bins. A bin's value is the mean of the samples
    whose position falls in it; only bins wholly inside ``[x_m[0], x_m[-1]]`` are returned
    (the partial bins at both ends are dropped).

    Parameters
    ----------
    x_m : array_like
        Road position of each sample, m, increasing.
    force_n : array_like
        The force at each sample, N.
    bin_m : float
        Bin length, m.

    Returns
    -------
    k : ndarray of int64
        Bin indices (bin centre ``(k + 0.5) bin_m``).
    mean_n : ndarray
        Mean force of each bin; every bin returned holds at least one sample.
    """
    b = check_number(bin_m, "bin_m", "positive")
    x = np.asarray(x_m, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    if x.ndim != 1 or x.shape != f.shape or x.size < 2:
        raise InputError("x_m and force_n must be 1-D arrays of one length (at least 2).")
    if np.any(np.diff(x) <= 0.0):
        raise InputError("x_m must be strictly increasing (an axle moving forward).")
    idx = np.floor(x / b).astype(np.int64)
    k_lo = int(math.ceil(x[0] / b - 1e-9))
    k_hi = int(math.floor(x[-1] / b + 1e-9)) - 1  # (k_hi + 1) b <= x[-1]
    if k_hi < k_lo:
        return np.zeros(0, np.int64), np.zeros(0)
    keep = (idx >= k_lo) & (idx <= k_hi)
    rel = idx[keep] - k_lo
    n_bins = k_hi - k_lo + 1
    counts = np.bincount(rel, minlength=n_bins)
    sums = np.bincount(rel, weights=f[keep], minlength=n_bins)
    if np.any(counts == 0):
        raise InputError(f"bin_m = {b:g} m leaves bins without a sample; use bins longer than "
                         "the distance travelled per sample.")
    return np.arange(k_lo, k_hi + 1, dtype=np.int64), sums / counts


def common_bins(ks: list[np.ndarray], values: list[np.ndarray]
                ) -> tuple[np.ndarray, np.ndarray]:
    """The bins present in every pattern, and the patterns on them as rows (shape
    (len(ks), n_common)); each ``ks[i]`` is increasing and ``values[i]`` its values."""
    if not ks:
        raise InputError("common_bins needs at least one pattern.")
    common = ks[0]
    for k in ks[1:]:
        common = np.intersect1d(common, k, assume_unique=True)
    rows = [np.asarray(v, dtype=np.float64)[np.searchsorted(k, common)]
            for k, v in zip(ks, values, strict=True)]
    return common, np.vstack(rows) if rows else np.zeros((0, common.size))


# --------------------------------------------------------------------------- damage measures
def aggregate_force(forces_n, n: float = DAMAGE_EXPONENT) -> np.ndarray:
    """Aggregate force ``sum_j P_j^n`` over the axles (rows) at each position (column).

    A negative force cannot occur (the tyre force is compressive); it is clipped to 0 so that
    an odd or fractional exponent stays defined.
    """
    p = np.atleast_2d(np.asarray(forces_n, dtype=np.float64))
    return np.sum(np.maximum(p, 0.0) ** n, axis=0)


def percentile_ratio(aggregate, static: float, q: float = PERCENTILE) -> float:
    """The `q`-th percentile of `aggregate` over positions (numpy's linear interpolation
    between order statistics) divided by `static`."""
    a = np.asarray(aggregate, dtype=np.float64)
    if a.size == 0:
        return math.nan
    return float(np.percentile(a, q)) / float(static)


def weighted_stress_factor(forces_n, static_n, n: float = DAMAGE_EXPONENT) -> float:
    """Weighted stress factor ``sum_j mean(P_j^n) / sum_j P_sj^n`` (Cebon 1993; Cole & Cebon
    1996): the static-load-weighted mean of the axles' stress factors ``mean((P_j/P_sj)^n)``.

    Parameters
    ----------
    forces_n : array_like, shape (n_axles, n_samples)
        Force records (over time, or over the bins of a road grid).
    static_n : array_like, shape (n_axles,)
        Static loads P_sj.
    """
    p = np.atleast_2d(np.asarray(forces_n, dtype=np.float64))
    ps = np.atleast_1d(np.asarray(static_n, dtype=np.float64))
    if ps.shape != (p.shape[0],):
        raise InputError("static_n must have one value per axle (row of forces_n).")
    return float(np.sum(np.mean(np.maximum(p, 0.0) ** n, axis=1)) / np.sum(ps ** n))


def eisenmann_factor(s: float, n: int = DAMAGE_EXPONENT) -> float:
    """``E[(1 + s Z)^n]`` for Z ~ N(0, 1): ``sum_k C(n, 2k) (2k - 1)!! s^(2k)``; for n = 4
    Eisenmann's stress factor ``1 + 6 s^2 + 3 s^4`` of a Gaussian force of DLC s."""
    total = 0.0
    for k in range(n // 2 + 1):
        double_fact = math.prod(range(1, 2 * k, 2))
        total += math.comb(n, 2 * k) * double_fact * s ** (2 * k)
    return total


def gaussian_percentile_ratio(s: float, n: float = DAMAGE_EXPONENT,
                              q: float = PERCENTILE) -> float:
    """The q-th percentile of ``(P/P_s)^n`` for a Gaussian force of DLC s: ``(1 + z_q s)^n``
    (the map is increasing while 1 + z s > 0 in the upper tail)."""
    from scipy.stats import norm

    return float((1.0 + norm.ppf(q / 100.0) * s) ** n)


# --------------------------------------------------------------------------- one job
def job_spatial(positions_m, forces_n, static_n, bin_m: float, *,
                n: float = DAMAGE_EXPONENT, axles=None, wheels=None
                ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The road-grid forces of one job and its spatial measures.

    Parameters
    ----------
    positions_m : array_like, shape (n_rows, n_samples)
        Road position of each axle's (or tire set's) contact point at each sample of the
        metric window.
    forces_n : array_like, shape (n_rows, n_samples)
        Each row's total tyre force (static included) at those samples.
    static_n : array_like, shape (n_rows,)
        Static loads.
    bin_m : float
        Bin length of the road grid (`bin_along_road`).
    axles, wheels : sequence of str, optional
        The axle (``axle1`` ...) and the wheel path (``"left"`` / ``"right"``, or None) of
        each row: a 3-D job's tire sets (`SimulationResult.wheel_tracks`). Default: row j is
        axle j + 1, one path (the pitch plane).

    Returns
    -------
    table : dict
        Long-form columns ``axle``, ``wheel`` (the path, None in the pitch plane), ``x_m``
        (bin centre) and ``force_n``: each row's bins wholly inside its own window.
    measures : dict
        `spatial_measure_names` -> value: the aggregate and per-row 95th-percentile ratios on
        the bins every row covers (with wheel paths: the aggregate of each path over its own
        wheels, ``aggregate_p95_ratio`` the larger), the weighted stress factor of the time
        records, the road length of the common bins and the static loads.
    """
    x = np.atleast_2d(np.asarray(positions_m, dtype=np.float64))
    p = np.atleast_2d(np.asarray(forces_n, dtype=np.float64))
    ps = np.atleast_1d(np.asarray(static_n, dtype=np.float64))
    if x.shape != p.shape or ps.shape != (p.shape[0],):
        raise InputError("positions_m and forces_n must be (n_axles, n_samples) and static_n "
                         "(n_axles,).")
    b = check_number(bin_m, "bin_m", "positive")
    row_axles = list(axles) if axles is not None else list(axle_names(p.shape[0]))
    row_wheels = list(wheels) if wheels is not None else [None] * p.shape[0]
    if len(row_axles) != p.shape[0] or len(row_wheels) != p.shape[0]:
        raise InputError("axles and wheels must name every row of forces_n.")
    paths = list(dict.fromkeys(w for w in row_wheels if w is not None))
    if paths and None in row_wheels:
        raise InputError("wheels must give a wheel path for every row or for none.")
    names = [a if w is None else f"{a}_{w}" for a, w in zip(row_axles, row_wheels,
                                                           strict=True)]
    ks, vals = [], []
    for j in range(p.shape[0]):
        k, v = bin_along_road(x[j], p[j], b)
        ks.append(k)
        vals.append(v)
    table = {
        "axle": np.concatenate([np.full(k.size, a, dtype=object) for a, k in zip(
            row_axles, ks, strict=True)]),
        "wheel": np.concatenate([np.full(k.size, w, dtype=object) for w, k in zip(
            row_wheels, ks, strict=True)]),
        "x_m": np.concatenate([(k + 0.5) * b for k in ks]),
        "force_n": np.concatenate(vals),
    }
    common, grid = common_bins(ks, vals)
    out: dict[str, float] = {}
    if common.size == 0:
        out["aggregate_p95_ratio"] = math.nan
        out.update({f"aggregate_p95_ratio_{w}": math.nan for w in paths})
        out.update({f"aggregate_p95_ratio_{a}": math.nan for a in names})
    elif not paths:
        out["aggregate_p95_ratio"] = percentile_ratio(aggregate_force(grid, n),
                                                      float(np.sum(ps ** n)))
    else:
        # Each wheel path is a line of the pavement of its own: its damage is the sum over
        # the wheels that run on it, never mixed with the other path's.
        on = {w: np.array([r == w for r in row_wheels]) for w in paths}
        per_path = {w: percentile_ratio(aggregate_force(grid[on[w]], n),
                                        float(np.sum(ps[on[w]] ** n))) for w in paths}
        out["aggregate_p95_ratio"] = max(per_path.values())
        out.update({f"aggregate_p95_ratio_{w}": v for w, v in per_path.items()})
    if common.size > 0:
        for j, a in enumerate(names):
            out[f"aggregate_p95_ratio_{a}"] = percentile_ratio(aggregate_force(grid[j], n),
                                                               float(ps[j] ** n))
    out["wsf"] = weighted_stress_factor(p, ps, n)
    out["spatial_length_m"] = float(common.size * b)
    out.update({f"static_load_{a}_n": float(v) for a, v in zip(names, ps, strict=True)})
    return table, out


# --------------------------------------------------------------------------- fleets
def fleet_aggregate(forces_n: list, static_n: list, weights=None, *,
                    n: float = DAMAGE_EXPONENT) -> tuple[np.ndarray, float]:
    """Fleet aggregate force ``A(x) = sum_v w_v sum_j P_vj(x)^n`` and its static value
    ``sum_v w_v sum_j P_vj,s^n`` (Cole et al. 1996).

    Parameters
    ----------
    forces_n : list of array_like
        Per job (vehicle) v, its axles' forces on the common bins, shape (n_axles_v, n_bins);
        vehicles may have different numbers of axles.
    static_n : list of array_like
        Per job, its static loads (n_axles_v,).
    weights : array_like, optional
        Weight of each job (traffic share); normalised to sum 1. Default: equal weights.
    """
    if not forces_n or len(forces_n) != len(static_n):
        raise InputError("fleet_aggregate needs one force array and one static-load array per "
                         "job, and at least one job.")
    w = _weights(weights, len(forces_n))
    agg = None
    static = 0.0
    for wv, f, s in zip(w, forces_n, static_n, strict=True):
        a = wv * aggregate_force(f, n)
        if agg is not None and a.shape != agg.shape:
            raise InputError("every job of a fleet must be given on the same bins.")
        agg = a if agg is None else agg + a
        static += wv * float(np.sum(np.asarray(s, dtype=np.float64) ** n))
    return agg, static


def _weights(weights, m: int) -> np.ndarray:
    if weights is None:
        return np.full(m, 1.0 / m)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (m,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise InputError("fleet weights must be one non-negative number per job, not all zero.")
    return w / w.sum()


def repeatability(a, b) -> float:
    """Spatial repeatability of two patterns on the same bins: their correlation coefficient
    ``sum (a - m_a)(b - m_b) / (N s_a s_b)`` (Cole & Cebon 1992). Only the dynamic part
    counts: the means are removed. NaN if either pattern is constant."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or x.size < 2:
        raise InputError("repeatability needs two 1-D patterns of one length (at least 2).")
    dx, dy = x - x.mean(), y - y.mean()
    den = math.sqrt(float(dx @ dx) * float(dy @ dy))
    return float(dx @ dy) / den if den > 0.0 else math.nan


def independent_r_sd(a, b, max_lag: int | None = None) -> float:
    """Standard deviation of the correlation coefficient of two *independent* stationary
    patterns with the autocorrelations of `a` and `b` (Bartlett 1935): ``sqrt(sum_k
    rho_a(k) rho_b(k) / N)`` over lags |k| <= `max_lag` (default N // 10).

    Two patterns whose repeatability exceeds about 2 of these are related beyond chance.
    """
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or x.size < 4:
        raise InputError("independent_r_sd needs two 1-D patterns of one length (at least 4).")
    m = x.size
    lag = m // 10 if max_lag is None else int(max_lag)
    lag = max(0, min(lag, m - 1))
    ra, rb = _acf(x, lag), _acf(y, lag)
    if ra is None or rb is None:
        return math.nan
    total = ra[0] * rb[0] + 2.0 * float(np.sum(ra[1:] * rb[1:]))
    return math.sqrt(max(total, 0.0) / m)


def _acf(x: np.ndarray, max_lag: int) -> np.ndarray | None:
    """Biased sample autocorrelation at lags 0..max_lag (None for a constant pattern)."""
    d = x - x.mean()
    var = float(d @ d)
    if var <= 0.0:
        return None
    size = 1 << int(math.ceil(math.log2(2 * d.size)))
    spec = np.fft.rfft(d, size)
    acov = np.fft.irfft(spec * np.conj(spec), size)[:max_lag + 1]
    return acov / var
