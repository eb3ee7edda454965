"""Road roughness (docs/model.md section 5): the thesis's RI (eq. 3.1), the International
Roughness Index (ASTM E1926), scaling to either, ISO 8608 classes and the spatial PSD.

ISO 8608:1995 (Table 1 and Annex): displacement PSD Gd(n) = Gd(n0) (n / n0)^-w with
n0 = 0.1 cycles/m and w = 2; classes A-H have Gd(n0) limits 32e-6 * 4^k m^3.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from truckride_sweep.core.atomic import write_figure
from truckride_sweep.core.checks import check_number
from truckride_sweep.core.errors import InputError
from truckride_sweep.core.jitcache import refresh_cache_of
from truckride_sweep.roads.profile import RoadProfile, as_profile

#: Sample spacing of the thesis's roughness index, eq. 3.1 (m).
RI_SPACING_M = 0.3
#: Golden-car parameters of the IRI (ASTM E1926), per unit sprung mass.
IRI_K1 = 653.0
IRI_K2 = 63.3
IRI_C = 6.0
IRI_MU = 0.15
IRI_SPEED_KMH = 80.0
#: Base length of the IRI's moving average (m) and of its initial slope (m).
IRI_BASE_M = 0.25
IRI_INIT_M = 11.0

#: ISO 8608 reference wavenumber (cycles/m) and default waviness.
ISO8608_N0_CPM = 0.1
ISO8608_WAVINESS = 2.0
#: ISO 8608 classes: letter -> (lower limit, geometric mean, upper limit) of Gd(n0) in m^3.
ISO8608_CLASSES: dict[str, tuple[float, float, float]] = {
    letter: (
        0.0 if k == 0 else 32e-6 * 4.0 ** (k - 1),
        16e-6 * 4.0**k,
        math.inf if letter == "H" else 32e-6 * 4.0**k,
    )
    for k, letter in enumerate("ABCDEFGH")
}
#: Default synthesis band (cycles/m): the wavenumber range of the ISO 8608 classification.
ISO8608_N_MIN_CPM = 0.011
ISO8608_N_MAX_CPM = 2.83


def resample_uniform(profile: RoadProfile, spacing_m: float) -> np.ndarray:
    """Elevations at ``start_m + k * spacing_m`` for every k inside the profile (linear interp).

    When ``spacing_m`` is an integer multiple of the profile's spacing this is plain
    decimation, so the result is exact and bit-reproducible.
    """
    ratio = spacing_m / profile.spacing_m
    step = round(ratio)
    if step >= 1 and abs(ratio - step) <= 1e-9 * ratio:
        return np.array(profile.elevation_m[::step])
    n_new = int(math.floor(profile.length_m / spacing_m * (1.0 + 1e-12))) + 1
    x_new = np.arange(n_new) * spacing_m
    x_old = np.arange(profile.n_points) * profile.spacing_m
    return np.interp(x_new, x_old, profile.elevation_m)


# --------------------------------------------------------------------------- RI (eq. 3.1)
def roughness_index_mkm(profile_or_arrays: Any, *, spacing_m: float | None = None) -> float:
    """Thesis roughness index RI (eq. 3.1) in m/km, computed on a 0.3 m grid.

    ``RI = sum_i |z_{i+1} - z_i| / (n dx)`` with ``dx = 0.3 m`` and ``n`` the number of 0.3 m
    increments (the thesis's OCR calls ``n`` "the number of equi-distant measurement points";
    reading it as points changes RI by ``(n - 1) / n``, 0.04 % on a 747 m road). Another grid
    is first resampled at 0.3 m by linear interpolation (decimation when 0.3 m is a multiple
    of its spacing).

    Parameters
    ----------
    profile_or_arrays : RoadProfile, (distance_m, elevation_m) tuple, or elevation array
        The profile. A bare elevation array needs ``spacing_m``.
    spacing_m : float, optional
        Spacing of a bare elevation array.

    Returns
    -------
    float
        ``1000 * sum |z_{i+1} - z_i| / (n * 0.3)`` over the 0.3 m resampled profile, n being
        the number of 0.3 m increments. The sum is exactly rounded (math.fsum), so the value
        does not depend on the machine.
    """
    profile = as_profile(profile_or_arrays, spacing_m)
    z = resample_uniform(profile, RI_SPACING_M)
    if z.size < 2:
        raise InputError(
            f"road '{profile.name}' is {profile.length_m:g} m long; the roughness index needs "
            f"at least {RI_SPACING_M} m."
        )
    total = math.fsum(np.abs(np.diff(z)).tolist())
    return 1000.0 * total / ((z.size - 1) * RI_SPACING_M)


# --------------------------------------------------------------------------- IRI
def golden_car_matrices() -> tuple[np.ndarray, np.ndarray]:
    """Continuous state matrices (A, B) of the IRI golden car, states (zs, zs', zu, zu')."""
    k1, k2, c, mu = IRI_K1, IRI_K2, IRI_C, IRI_MU
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k2, -c, k2, c],
            [0.0, 0.0, 0.0, 1.0],
            [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu],
        ]
    )
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    return a, b


def iri_transition(spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """State transition matrix and input vector of the golden car over one step ``spacing_m``."""
    from scipy.linalg import expm

    a, b = golden_car_matrices()
    dt_s = spacing_m / (IRI_SPEED_KMH / 3.6)
    st = expm(a * dt_s)
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def _iri_kernel_py(slopes, st, pr, z0):  # pragma: no cover - compiled below
    z = z0.copy()
    out = np.empty(slopes.size)
    zz = np.empty(4)
    for j in range(slopes.size):
        for r in range(4):
            zz[r] = st[r, 0] * z[0] + st[r, 1] * z[1] + st[r, 2] * z[2] + st[r, 3] * z[3]
            zz[r] += pr[r] * slopes[j]
        z[:] = zz
        out[j] = abs(z[0] - z[2])
    return out


try:  # the kernel is tiny; numba makes a 15 000-step profile take microseconds
    import numba

    _iri_kernel = numba.njit(cache=True)(_iri_kernel_py)
    refresh_cache_of(_iri_kernel)  # before it is loaded (core/jitcache.py says why)
except ImportError:  # pragma: no cover
    _iri_kernel = _iri_kernel_py


def _iri_rectified_slopes(profile: RoadProfile) -> tuple[np.ndarray, np.ndarray, int]:
    """Rectified slope |zs' - zu'| (m/m) after each step, each step's end (m), and k."""
    dx = profile.spacing_m
    z = np.asarray(profile.elevation_m, dtype=np.float64)
    if profile.length_m < IRI_INIT_M:
        raise InputError(
            f"road '{profile.name}' is {profile.length_m:g} m long; the IRI needs at least "
            f"{IRI_INIT_M:g} m (its initial slope is taken over the first 11 m)."
        )
    # 250 mm moving average (ASTM E1926) written in slope form: the slope of a k-point moving
    # average is (z[j+k] - z[j]) / (k dx). k = nint(0.25 / dx), at least 1.
    k = max(1, int(math.floor(IRI_BASE_M / dx + 0.5 + 1e-9))) if dx < IRI_BASE_M else 1
    slopes = (z[k:] - z[:-k]) / (k * dx)
    # Initial slope over the first 11 m of the (smoothed) profile.
    i11 = max(1, int(round(IRI_INIT_M / dx)))
    i11 = min(i11, z.size - k)
    if k == 1:
        slope0 = (z[i11] - z[0]) / (i11 * dx)
    else:
        slope0 = (np.mean(z[i11 : i11 + k]) - np.mean(z[:k])) / (i11 * dx)
    z0 = np.array([slope0, 0.0, slope0, 0.0])
    st, pr = iri_transition(dx)
    rs = _iri_kernel(np.ascontiguousarray(slopes), st, pr, z0)
    # As in the reference code of ASTM E1926, the average of the k samples starting at x_j is
    # placed at x_j, so step j ends at x_{j+1}; this only matters for segment boundaries.
    ends_m = profile.start_m + np.arange(1, slopes.size + 1) * dx
    return rs, ends_m, k


def iri_mkm(profile: RoadProfile) -> float:
    """International Roughness Index of the whole profile (m/km), ASTM E1926 / Sayers (1995).

    The golden quarter-car (k1 = 653, k2 = 63.3, c = 6, mu = 0.15 per unit sprung mass) at
    80 km/h; a 250 mm moving average when the spacing is below 0.25 m; both masses start with
    the mean slope of the first 11 m; the exact state transition over each sample interval
    (the profile linearly interpolated). IRI is the mean rectified suspension slope.

    Parameters
    ----------
    profile : RoadProfile
        At least 11 m long.

    Returns
    -------
    float
        Mean rectified suspension slope of the golden car at 80 km/h, times 1000.
    """
    rs, _, _ = _iri_rectified_slopes(as_profile(profile))
    return 1000.0 * float(np.mean(rs))


def iri_segments_mkm(
    profile: RoadProfile, segment_m: float = 100.0, *, include_partial: bool = False
) -> pd.DataFrame:
    """IRI of consecutive segments (m/km) from one continuous golden-car run over the profile.

    Parameters
    ----------
    profile : RoadProfile
        The road.
    segment_m : float
        Segment length (m), counted from the start of the profile.
    include_partial : bool
        Also report a last, shorter segment.

    Returns
    -------
    pandas.DataFrame
        Columns ``start_m``, ``end_m``, ``iri_mkm``. A segment averages the steps whose end
        lies in ``(start_m, end_m]``; the car is not restarted at segment boundaries.
    """
    profile = as_profile(profile)
    check_number(segment_m, "segment_m", "positive")
    rs, ends, k = _iri_rectified_slopes(profile)
    rel = (ends - profile.start_m) / segment_m
    # a tiny tolerance so that a step ending exactly on a boundary belongs to the segment before
    index = np.ceil(rel - 1e-9).astype(np.int64) - 1
    # the moving average uses up the last k - 1 samples; a segment short by them still counts
    last_end_rel = rel[-1] + (k - 1) * profile.spacing_m / segment_m
    rows = []
    for s in range(int(index.max()) + 1):
        mask = index == s
        full = (s + 1) <= last_end_rel + 1e-6
        if not mask.any() or (not full and not include_partial):
            continue
        start = profile.start_m + s * segment_m
        end = start + segment_m if full else float(ends[mask][-1])
        rows.append((start, end, 1000.0 * float(np.mean(rs[mask]))))
    return pd.DataFrame(rows, columns=["start_m", "end_m", "iri_mkm"])


# --------------------------------------------------------------------------- scaling
def scale_profile(profile: RoadProfile, factor: float, *, note: str | None = None) -> RoadProfile:
    """Multiply the profile's deviations from its first elevation by ``factor``.

    ``z_new = z[0] + factor * (z - z[0])``; RI and IRI are linear in this factor. A
    multi-track road scales every track about the first elevation of its reference track.
    """
    check_number(factor, "the scale factor", "positive")
    z_first = profile.elevation_m[0]
    # a multi-track road scales every track about its reference track's first elevation
    z = profile.elevation_m if profile.tracks_m is None else profile.tracks_m
    new = z * factor if z_first == 0.0 else z_first + factor * (z - z_first)
    meta = dict(profile.metadata)
    meta["scale_factor"] = float(meta.get("scale_factor", 1.0)) * factor
    if "gd_n0_m3" in meta:
        meta["gd_n0_m3"] = float(meta["gd_n0_m3"]) * factor * factor
    if note:
        meta.setdefault("notes", [])
        meta["notes"] = [*meta["notes"], note]
    return RoadProfile(profile.name, profile.spacing_m, new, profile.start_m, meta,
                       track_offsets_m=profile.track_offsets_m)


def scale_to_ri(profile: RoadProfile, target_ri_mkm: float, *,
                by_offset_m: float | None = None) -> RoadProfile:
    """Scale a profile (about its first elevation) so that its RI equals ``target_ri_mkm``
    (of a multi-track road: all tracks by the factor of its reference track, or of the line
    at lateral offset ``by_offset_m``)."""
    return _scale_to(profile, target_ri_mkm, "RI", roughness_index_mkm, by_offset_m)


def scale_to_iri(profile: RoadProfile, target_iri_mkm: float, *,
                 by_offset_m: float | None = None) -> RoadProfile:
    """Scale a profile (about its first elevation) so that its IRI equals ``target_iri_mkm``
    (of a multi-track road: all tracks by the factor of its reference track, or of the line
    at lateral offset ``by_offset_m``)."""
    return _scale_to(profile, target_iri_mkm, "IRI", iri_mkm, by_offset_m)


def _scale_to(profile: RoadProfile, target_mkm: float, what: str, index_mkm,
              by_offset_m: float | None = None) -> RoadProfile:
    target = check_number(target_mkm, f"the target {what} (m/km)", "positive")
    line = profile if by_offset_m is None else RoadProfile(
        profile.name, profile.spacing_m, profile.elevation_at(by_offset_m))
    value = index_mkm(line)
    if value == 0.0:
        raise InputError(f"road '{profile.name}' is flat ({what} = 0) and cannot be scaled to "
                         f"an {what}.")
    return scale_profile(profile, target / value, note=f"scaled to {what} {target:g} m/km")


# --------------------------------------------------------------------------- ISO 8608
def iso8608_class(gd_n0_m3: float) -> str:
    """ISO 8608 road class letter (A-H) of a displacement PSD level Gd(n0) in m^3."""
    check_number(gd_n0_m3, "Gd(n0) (m^3)", "nonneg")
    for letter, (_, _, upper) in ISO8608_CLASSES.items():
        if gd_n0_m3 < upper:
            return letter
    return "H"  # pragma: no cover - H has no upper limit


def iso8608_gd_n0(road_class: str) -> float:
    """Geometric-mean Gd(n0) (m^3) of an ISO 8608 class letter."""
    key = str(road_class).strip().upper()
    if key not in ISO8608_CLASSES:
        raise InputError(f"ISO 8608 class must be one of A-H, not {road_class!r}.")
    return ISO8608_CLASSES[key][1]


def iso8608_psd_m3(n_cpm: np.ndarray, gd_n0_m3: float, waviness: float = 2.0) -> np.ndarray:
    """ISO 8608 displacement PSD Gd(n) = Gd(n0) (n/n0)^-w (m^3) at wavenumbers n (cycles/m)."""
    ratio = ISO8608_N0_CPM / np.asarray(n_cpm, dtype=np.float64)
    if waviness == 2.0:
        # plain multiplications: exactly rounded, so identical on every machine
        return gd_n0_m3 * (ratio * ratio)
    return gd_n0_m3 * np.array([math.pow(r, waviness) for r in ratio.tolist()])


# --------------------------------------------------------------------------- PSD
def profile_psd(
    profile: RoadProfile, *, resolution_cpm: float = 0.01, detrend: str = "linear"
) -> pd.DataFrame:
    """One-sided spatial displacement PSD of a profile by Welch's method.

    Hann windows of ``1 / resolution_cpm`` metres (at most the whole profile), 50 % overlap,
    each window detrended (linear by default, which removes grade).

    Returns
    -------
    pandas.DataFrame
        Columns ``wavenumber_cpm`` (cycles/m, zero excluded) and ``psd_m3`` (m^2 per cycle/m).
    """
    from scipy.signal import welch

    profile = as_profile(profile)
    check_number(resolution_cpm, "resolution_cpm", "positive")
    nperseg = int(min(profile.n_points, round(1.0 / (resolution_cpm * profile.spacing_m))))
    if nperseg < 8:
        raise InputError(f"road '{profile.name}' is too short for a PSD at this resolution.")
    n, p = welch(
        np.asarray(profile.elevation_m),
        fs=1.0 / profile.spacing_m,
        window="hann",
        nperseg=nperseg,
        noverlap=nperseg // 2,
        detrend=detrend,
        scaling="density",
    )
    keep = n > 0
    return pd.DataFrame({"wavenumber_cpm": n[keep], "psd_m3": p[keep]})


def psd_class_table(
    profile: RoadProfile | None = None,
    *,
    psd: pd.DataFrame | None = None,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
) -> pd.DataFrame:
    """Compare a profile's Welch PSD with the ISO 8608 class bands, octave by octave.

    Octave bands are centred on ``n0 * 2^j`` inside ``[n_min_cpm, n_max_cpm]`` (0.0125 ...
    1.6 cycles/m by default) wherever the PSD has at least two bins. For each band the table
    gives the mean measured PSD, the equivalent Gd(n0) (the band's arithmetic mean of
    ``psd * (n / n0)^2``, i.e. the level of the w = 2 line through the band) and its class.
    """
    if psd is None:
        if profile is None:
            raise InputError("give a profile or a PSD table.")
        psd = profile_psd(as_profile(profile))
    n = psd["wavenumber_cpm"].to_numpy()
    p = psd["psd_m3"].to_numpy()
    rows = []
    for j in range(-4, 6):
        centre = ISO8608_N0_CPM * 2.0**j
        low, high = centre / math.sqrt(2.0), centre * math.sqrt(2.0)
        if centre < n_min_cpm or centre > n_max_cpm:
            continue
        sel = (n >= low) & (n < high)
        if sel.sum() < 2:
            continue
        gd_equiv = float(np.mean(p[sel] * (n[sel] / ISO8608_N0_CPM) ** 2))
        rows.append(
            {
                "band_centre_cpm": centre,
                "band_low_cpm": low,
                "band_high_cpm": high,
                "n_bins": int(sel.sum()),
                "psd_mean_m3": float(np.mean(p[sel])),
                "gd_n0_equiv_m3": gd_equiv,
                "iso_class": iso8608_class(gd_equiv),
            }
        )
    return pd.DataFrame(
        rows,
        columns=[
            "band_centre_cpm",
            "band_low_cpm",
            "band_high_cpm",
            "n_bins",
            "psd_mean_m3",
            "gd_n0_equiv_m3",
            "iso_class",
        ],
    )


def fit_iso8608(
    psd: pd.DataFrame,
    *,
    n_min_cpm: float = ISO8608_N_MIN_CPM,
    n_max_cpm: float = ISO8608_N_MAX_CPM,
) -> dict[str, float | str]:
    """Fit the ISO 8608 line to a PSD, octave band by octave band.

    The PSD is first averaged in octave bands (`psd_class_table`), which keeps the fit
    nearly free of the downward bias of a log-domain fit to raw Welch bins. Returns Gd(n0)
    with w fixed at 2 (geometric mean of the bands' equivalent Gd(n0)), its class, and the free
    least-squares line through the band means in log-log axes (Gd(n0), w).
    """
    table = psd_class_table(psd=psd, n_min_cpm=n_min_cpm, n_max_cpm=n_max_cpm)
    if len(table) < 2:
        raise InputError("the PSD covers fewer than 2 octave bands of 0.011-2.83 cycles/m.")
    gd2 = 10.0 ** float(np.mean(np.log10(table["gd_n0_equiv_m3"].to_numpy())))
    x = np.log10(table["band_centre_cpm"].to_numpy() / ISO8608_N0_CPM)
    y = np.log10(table["gd_n0_equiv_m3"].to_numpy()) - 2.0 * x  # band level at its centre
    slope, intercept = np.polyfit(x, y, 1)
    return {
        "gd_n0_m3": gd2,
        "iso_class": iso8608_class(gd2),
        "gd_n0_free_m3": 10.0**intercept,
        "waviness_free": -float(slope),
    }


def psd_figure(profile: RoadProfile, psd: pd.DataFrame | None = None):
    """A matplotlib Figure of the profile's PSD (log-log) over the ISO 8608 class boundaries.

    The first line of its axes is the PSD as given (or `profile_psd`), the last the w = 2 fit.
    Built on matplotlib's Agg canvas: no pyplot state and no display needed.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    profile = as_profile(profile)
    psd = profile_psd(profile) if psd is None else psd
    fig = Figure(figsize=(7.0, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    n = psd["wavenumber_cpm"].to_numpy()
    ax.loglog(n, psd["psd_m3"].to_numpy(), color="k", lw=1.0, label=f"{profile.name} (Welch)")
    n_line = np.array([max(n.min(), 1e-3), n.max()])
    for k, letter in enumerate("ABCDEFGH"):
        lower, mean, _ = ISO8608_CLASSES[letter]
        if k > 0:
            ax.loglog(n_line, iso8608_psd_m3(n_line, lower), color="0.6", lw=0.8, ls="--")
        ax.text(
            n_line[0] * 1.1,
            float(iso8608_psd_m3(n_line[:1], mean)[0]),
            letter,
            color="0.4",
            fontsize=9,
            va="center",
        )
    fit = fit_iso8608(psd)
    ax.loglog(
        n_line,
        iso8608_psd_m3(n_line, float(fit["gd_n0_m3"])),
        color="tab:red",
        lw=1.0,
        label=(f"w = 2 fit: Gd(n0) = {float(fit['gd_n0_m3']):.3g} m^3 (class {fit['iso_class']})"),
    )
    p = psd["psd_m3"].to_numpy()
    ax.set_ylim(max(p[p > 0].min(), 1e-12) / 3.0, p.max() * 10.0)
    ax.set_xlabel("wavenumber n (cycles/m)")
    ax.set_ylabel("displacement PSD Gd(n) (m^3)")
    ax.set_title(f"{profile.name}: spatial PSD and ISO 8608 classes")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(loc="lower left", fontsize=8)
    return fig


def plot_psd(
    profile: RoadProfile,
    path: str | Path,
    *,
    psd: pd.DataFrame | None = None,
    dpi: int = 110,
) -> Path:
    """Write `psd_figure` as a PNG (atomically: nothing half-written is left on error)."""
    return write_figure(psd_figure(profile, psd), path, dpi)


# --------------------------------------------------------------------------- summary
def road_summary(profile: RoadProfile) -> dict[str, Any]:
    """Name, length, spacing, RI, IRI (NaN below 11 m), fitted ISO 8608 Gd(n0) and class
    (of a multi-track road: of its reference track; `track_summaries` gives every track)."""
    profile = as_profile(profile)
    try:
        iri = iri_mkm(profile)
    except InputError:
        iri = math.nan
    try:
        fit = fit_iso8608(profile_psd(profile))
        gd, cls = float(fit["gd_n0_m3"]), str(fit["iso_class"])
    except InputError:
        gd, cls = math.nan, "-"
    return {
        "name": profile.name,
        "length_m": profile.length_m,
        "spacing_m": profile.spacing_m,
        "ri_mkm": roughness_index_mkm(profile),
        "iri_mkm": iri,
        "gd_n0_m3": gd,
        "iso_class": cls,
        "kind": str(profile.metadata.get("kind", "file")),
    }


def track_summaries(profile: RoadProfile) -> list[dict[str, Any]]:
    """`road_summary` of every track, one row per track, the reference track first and the
    others from left to right; each row adds ``track`` (label), ``track_offset_m`` and
    ``reference``. A single-track road gives its one `road_summary` row unchanged."""
    profile = as_profile(profile)
    if not profile.is_multitrack:
        return [road_summary(profile)]
    ref = profile.reference_track
    order = [ref] + [j for j in range(profile.n_tracks - 1, -1, -1) if j != ref]
    rows = []
    for j in order:
        row = road_summary(profile.track(j))
        row.update(name=profile.name, track=profile.track_labels[j],
                   track_offset_m=float(profile.track_offsets_m[j]), reference=j == ref)
        rows.append(row)
    return rows


def format_summary_table(rows: Sequence[dict[str, Any]]) -> str:
    """Plain-text table of road summaries (as printed by ``sweep roads list``); rows of
    `track_summaries` of a multi-track road add a ``track`` column (offset, label and ``ref``
    for the reference track)."""
    with_tracks = any("track" in r for r in rows)
    kind_width = max([len(str(r["kind"])) for r in rows] + [4])
    name_width = max([len(str(r["name"])) for r in rows] + [16])
    header = (
        f"{'name':<{name_width}} {'length_m':>9} {'spacing_m':>9} {'RI_m/km':>8} "
        f"{'IRI_m/km':>9} {'Gd(n0)_m3':>10} {'ISO':>3}  {'kind':<{kind_width}}"
    )
    lines = [f"{header}  track" if with_tracks else header.rstrip()]
    for r in rows:
        iri = "n/a" if math.isnan(r["iri_mkm"]) else f"{r['iri_mkm']:.3f}"
        gd = "n/a" if math.isnan(r["gd_n0_m3"]) else f"{r['gd_n0_m3']:.3g}"
        line = (
            f"{r['name']:<{name_width}} {r['length_m']:>9.2f} {r['spacing_m']:>9.4g} "
            f"{r['ri_mkm']:>8.3f} {iri:>9} {gd:>10} {r['iso_class']:>3}  {r['kind']}"
        )
        if with_tracks:
            lines.append(f"{line:<{len(header)}}  {_track_cell(r)}")
        else:
            lines.append(line)
    return "\n".join(lines)


def _track_cell(row: dict[str, Any]) -> str:
    if "track" not in row:
        return "-"
    cell = f"y={row['track_offset_m']:+.3f} m"
    if not str(row["track"]).startswith("y="):
        cell += f" {row['track']}"
    return cell + (" (ref)" if row["reference"] else "")
