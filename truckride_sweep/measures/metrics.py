"""Per-job ride and road-damage measures over the metric window (docs/model.md section 7):
DLC, rms and ISO 2631-1 weighted rms accelerations, force statistics and the road stress
factor, wheel hop, contact-patch length, VDV and comfort band, optionally at a driver position;
the truck's stream layout and the measures of its accumulator (`measures.stream`).
"""

from __future__ import annotations

import math
import re
from functools import lru_cache

import numpy as np

from truckride_sweep.core.checks import check_channels, check_int, check_number, check_signal
from truckride_sweep.core.errors import InputError
from truckride_sweep.measures import iso2631, stream

__all__ = [
    "MEASURES",
    "MIN_SAMPLES",
    "job_measures",
    "measure_names",
    "measures_of_stream",
    "metric_window",
    "point_acceleration",
    "truck_layout",
]

#: Fewest samples a metric window may have (a shorter one gives no meaningful statistics).
MIN_SAMPLES = 16

#: Column name -> "unit: one-line description", in the order `job_measures` returns them.
MEASURES: dict[str, str] = {
    "dlc_f": "1: front dynamic load coefficient, std(F)/mean(F) of the tire force (population std)",
    "dlc_r": "1: rear dynamic load coefficient, std(F)/mean(F) of the tire force (population std)",
    "rms_bounce_ms2": "m/s^2: true rms of the sprung-mass bounce acceleration at the CG",
    "rms_pitch_rads2": "rad/s^2: true rms of the sprung-mass pitch acceleration",
    "rms_bounce_wk_ms2": "m/s^2: rms of the ISO 2631-1 Wk-weighted bounce acceleration",
    "rms_pitch_we_rads2": "rad/s^2: rms of the ISO 2631-1 We-weighted pitch acceleration",
    "force_mean_f_n": "N: mean front tire force",
    "force_max_f_n": "N: maximum front tire force",
    "force_min_f_n": "N: minimum front tire force (0 in wheel hop)",
    "crest_f": "1: front tire force crest factor, max/mean",
    "rsf_f": "1: front road stress factor, mean(F^4)/mean(F)^4 (fourth-power law)",
    "force_mean_r_n": "N: mean rear tire force",
    "force_max_r_n": "N: maximum rear tire force",
    "force_min_r_n": "N: minimum rear tire force (0 in wheel hop)",
    "crest_r": "1: rear tire force crest factor, max/mean",
    "rsf_r": "1: rear road stress factor, mean(F^4)/mean(F)^4 (fourth-power law)",
    "hop_fraction_f": "1: fraction of the window with the front tire off the ground (F <= 0)",
    "hop_fraction_r": "1: fraction of the window with the rear tire off the ground (F <= 0)",
    "patch_length_mean_f_m": "m: mean front contact-patch length (0 in wheel hop)",
    "patch_length_min_f_m": "m: minimum front contact-patch length",
    "patch_length_max_f_m": "m: maximum front contact-patch length",
    "patch_length_mean_r_m": "m: mean rear contact-patch length (0 in wheel hop)",
    "patch_length_min_r_m": "m: minimum rear contact-patch length",
    "patch_length_max_r_m": "m: maximum rear contact-patch length",
    "vdv_bounce_wk_ms175": "m/s^1.75: vibration dose value of the Wk-weighted bounce acceleration",
    "comfort_band": "text: ISO 2631-1 Annex C comfort reaction to rms_bounce_wk_ms2",
    "rms_driver_ms2": "m/s^2: true rms of the vertical acceleration at the driver position",
    "rms_driver_wk_ms2": "m/s^2: rms of the Wk-weighted acceleration at the driver position",
    "vdv_driver_wk_ms175": "m/s^1.75: vibration dose value of the Wk-weighted driver acceleration",
}

_DRIVER_MEASURES = ("rms_driver_ms2", "rms_driver_wk_ms2", "vdv_driver_wk_ms175")


def measure_names(*, driver: bool = False) -> list[str]:
    """Column names `job_measures` returns, in order, with or without the driver channel."""
    return [k for k in MEASURES if driver or k not in _DRIVER_MEASURES]


def metric_window(t_s, run_in_s: float) -> slice:
    """Slice selecting the metric window: every sample after `run_in_s`, (run_in, t_end].

    The window holds the last ``duration_s`` seconds (docs/model.md section 6) as
    ``duration_s / dt`` samples; the sample at exactly ``t = run_in_s`` closes the run-in and
    is not part of it.

    Parameters
    ----------
    t_s : array_like
        Sample times in s, finite and strictly increasing.
    run_in_s : float
        Run-in to discard, s, >= 0. A sample whose time is within one millionth of a sample
        interval of `run_in_s` counts as at it (so that t = k dt rounding cannot move the
        window by a sample).

    Returns
    -------
    slice
        ``slice(start, None)``; ``channel[metric_window(t, run_in)]`` is the window.
    """
    t = check_signal(t_s, "t_s")
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        raise InputError("t_s must be strictly increasing; pass the recorded time vector.")
    run_in = check_number(run_in_s, "run_in_s", "nonneg")
    tol = 1e-6 * float(np.min(dt))
    start = int(np.searchsorted(t, run_in + tol, side="right"))
    if t.size - start < MIN_SAMPLES:
        raise InputError(
            f"run_in_s={run_in:g} leaves {t.size - start} samples of a {t[-1] - t[0]:g} s record; "
            f"shorten the run-in or simulate longer (at least {MIN_SAMPLES} samples)."
        )
    return slice(start, None)


def point_acceleration(acc_bounce_ms2, acc_pitch_rads2, offset_m: float) -> np.ndarray:
    """Vertical acceleration of a body point `offset_m` ahead of the CG (negative: behind).

    With pitch positive nose-up (docs/model.md section 1) a point ahead of the CG moves as
    z + offset_m * theta, so its acceleration is z'' + offset_m * theta'' (small angles).
    """
    zdd = check_signal(acc_bounce_ms2, "acc_bounce_ms2")
    thdd = check_signal(acc_pitch_rads2, "acc_pitch_rads2")
    if zdd.size != thdd.size:
        raise InputError("acc_bounce_ms2 and acc_pitch_rads2 must have the same length.")
    d = check_number(offset_m, "offset_m")
    return zdd + d * thdd



def first_window_sample(run_in_s: float, sample_interval_s: float) -> int:
    """Index k of the first sample of the metric window for samples at t = k dt: the first
    with t > run_in_s, as `metric_window` finds it on the recorded time vector (the same
    tolerance of a millionth of a sample interval). Unvalidated."""
    return int(math.floor(run_in_s / sample_interval_s + 1e-6)) + 1


#: Force channels of the two-axle truck's stream, in kernel order.
TRUCK_FORCES = ("f", "r")


#: Weightings of the truck's measures (`truck_layout`).
TRUCK_WEIGHTINGS = ("Wk", "We")


def truck_layout(sample_rate_hz: float, driver: bool, *,
                 below_minimum_rate: bool = False) -> stream.StreamLayout:
    """The stream layout of the truck's measures (`measures.stream.stream_layout`).

    Forces "f" and "r" (front and rear tire); signals "bounce" (Wk), "pitch" (We) and, with
    `driver`, "driver" (Wk): the kernel feeds z'', theta'' and z'' + d theta''. With
    `below_minimum_rate` the filters are designed below their minimum rate too.
    """
    signals = (("bounce", "Wk"), ("pitch", "We"))
    if driver:
        signals += (("driver", "Wk"),)
    return stream.stream_layout(TRUCK_FORCES, signals, float(sample_rate_hz),
                                below_minimum_rate)


def measures_of_stream(layout: stream.StreamLayout, acc: np.ndarray) -> dict[str, float | str]:
    """The measures of `MEASURES` (in that order) from a finished accumulator of `truck_layout`.

    DLC, crest factor and road stress factor are NaN if the mean force is not positive.
    """
    forces, signals = stream.statistics(layout, acc)
    return _measures_of(forces, signals)


#: Per-axle measures (k: axle number, 1 the front) and per-group measures: pattern ->
#: "unit: description" (docs/model.md section 10.7).
AXLE_MEASURES: dict[str, str] = {
    "dlc_axle{k}": "1: dynamic load coefficient of axle {k}'s tire force, std(F)/mean(F)",
    "force_mean_axle{k}_n": "N: mean tire force of axle {k}",
    "force_max_axle{k}_n": "N: maximum tire force of axle {k}",
    "force_min_axle{k}_n": "N: minimum tire force of axle {k}",
    "crest_axle{k}": "1: tire force crest factor of axle {k}, max/mean",
    "rsf_axle{k}": "1: road stress factor of axle {k}, mean(F^4)/mean(F)^4",
    "hop_fraction_axle{k}": "1: fraction of the window with axle {k}'s tires off the ground",
    "patch_length_mean_axle{k}_m": "m: mean contact-patch length of axle {k}",
    "patch_length_min_axle{k}_m": "m: minimum contact-patch length of axle {k}",
    "patch_length_max_axle{k}_m": "m: maximum contact-patch length of axle {k}",
}
GROUP_MEASURES: dict[str, str] = {
    "lsc_{g}": "1: load-sharing coefficient of group {g}: largest mean axle load over the "
               "group's mean axle load",
    "dlc_{g}": "1: dynamic load coefficient of group {g}'s summed tire force",
}
SEAT_MEASURES: dict[str, str] = {
    "rms_seat_wk_ms2": "m/s^2: rms of the Wk-weighted acceleration of the seat (occupant) mass",
    "vdv_seat_wk_ms175": "m/s^1.75: vibration dose value of the Wk-weighted seat acceleration",
    "rms_floor_wk_ms2": "m/s^2: rms of the Wk-weighted cab-floor acceleration under the seat",
    "seat_factor": "1: SEAT factor, rms_seat_wk_ms2 / rms_floor_wk_ms2",
}


def describe_measure(name: str) -> str:
    """"unit: description" of any measure column, per-axle, per-group and seat ones included
    ("" for an unknown name)."""
    if name in MEASURES:
        return MEASURES[name]
    if name in SEAT_MEASURES:
        return SEAT_MEASURES[name]
    for pattern, text in AXLE_MEASURES.items():
        head, _, tail = pattern.partition("{k}")
        if name.startswith(head) and name.endswith(tail):
            k = name[len(head):len(name) - len(tail)]
            if k.isdigit():
                return text.format(k=k)
    for pattern, text in GROUP_MEASURES.items():
        head = pattern[:-3]
        if name.startswith(head) and len(name) > len(head):
            return text.format(g=name[len(head):])
    return ""


@lru_cache(maxsize=64)
def _axle_channels(names: tuple[str, ...]) -> tuple[str, ...]:
    """The force channels of single axles ``axle{k}``, then (3-D) of wheels
    ``axle{k}_left`` / ``_right``, in layout order."""
    return (tuple(f for f in names if re.fullmatch(r"axle[0-9]+", f))
            + tuple(f for f in names if re.fullmatch(r"axle[0-9]+_(left|right)", f)))


def vehicle_measures_of_stream(layout: stream.StreamLayout, acc: np.ndarray, *,
                               groups: tuple[tuple[str, tuple[int, ...]], ...] = (),
                               two_axle: bool = False) -> dict[str, float | str]:
    """The measures of any vehicle from a finished accumulator of its stream layout.

    The layout's force channels are ``axle1`` ... ``axleN`` then ``group:<name>`` (the summed
    force of a group's axles); its signals "bounce", "pitch", optionally "driver", "seat" and
    "floor". A two-axle vehicle first gets today's ``_f``/``_r`` columns (`MEASURES`, same
    values as ``axle1``/``axle2``), then every vehicle the per-axle columns
    (`AXLE_MEASURES`), the group columns (`GROUP_MEASURES`: LSC from the axles' mean loads,
    DLC of the summed force) and, with a seat, `SEAT_MEASURES`.
    """
    forces, signals = stream.statistics(layout, acc)
    axles = _axle_channels(layout.forces)
    out: dict[str, float | str] = {}
    if two_axle:
        alias = {"f": forces[axles[0]], "r": forces[axles[1]]}
        out.update(_measures_of(alias, signals))
    else:
        out.update(_measures_of({}, signals))
    for name in axles:
        f = forces[name]
        k = name[4:]
        ok = f.mean_n > 0.0
        out[f"dlc_axle{k}"] = f.std_n / f.mean_n if ok else math.nan
        out[f"force_mean_axle{k}_n"] = f.mean_n
        out[f"force_max_axle{k}_n"] = f.max_n
        out[f"force_min_axle{k}_n"] = f.min_n
        out[f"crest_axle{k}"] = f.max_n / f.mean_n if ok else math.nan
        out[f"rsf_axle{k}"] = f.stress_factor
        out[f"hop_fraction_axle{k}"] = f.hop_fraction
        out[f"patch_length_mean_axle{k}_m"] = f.patch_mean_m
        out[f"patch_length_min_axle{k}_m"] = f.patch_min_m
        out[f"patch_length_max_axle{k}_m"] = f.patch_max_m
    for gname, members in groups:
        means = [forces[f"axle{k}"].mean_n for k in members]
        g = forces[f"group:{gname}"]
        mean_axle = g.mean_n / len(members)
        ok = mean_axle > 0.0
        out[f"lsc_{gname}"] = max(means) / mean_axle if ok else math.nan
        out[f"dlc_{gname}"] = g.std_n / g.mean_n if ok else math.nan
    if "roll" in signals:
        # 3-D (docs/model.md section 11.4): roll of the front body, unweighted and We.
        out["rms_roll_rads2"] = signals["roll"].rms
        out["rms_roll_we_rads2"] = signals["roll"].rms_weighted
        out["vdv_roll_we_rads175"] = signals["roll"].vdv_weighted
    if "driver_lat" in signals:
        out["rms_driver_lat_ms2"] = signals["driver_lat"].rms
        out["rms_driver_lat_wd_ms2"] = signals["driver_lat"].rms_weighted
    if "seat" in signals:
        seat, floor = signals["seat"], signals["floor"]
        out["rms_seat_wk_ms2"] = seat.rms_weighted
        out["vdv_seat_wk_ms175"] = seat.vdv_weighted
        out["rms_floor_wk_ms2"] = floor.rms_weighted
        out["seat_factor"] = (seat.rms_weighted / floor.rms_weighted
                              if floor.rms_weighted > 0.0 else math.nan)
    return out


def _measures_of(forces: dict[str, stream.ForceStats],
                 signals: dict[str, stream.SignalStats]) -> dict[str, float | str]:
    """`MEASURES` from the statistics of the front/rear forces ``f``/``r`` (if given) and the
    body signals, in `MEASURES` order."""
    out: dict[str, float | str] = {}
    fr = [a for a in TRUCK_FORCES if a in forces]
    for axle in fr:
        f = forces[axle]
        out[f"dlc_{axle}"] = f.std_n / f.mean_n if f.mean_n > 0.0 else math.nan
    bounce, pitch = signals["bounce"], signals["pitch"]
    out["rms_bounce_ms2"] = bounce.rms
    out["rms_pitch_rads2"] = pitch.rms
    out["rms_bounce_wk_ms2"] = bounce.rms_weighted
    out["rms_pitch_we_rads2"] = pitch.rms_weighted
    for axle in fr:
        f = forces[axle]
        ok = f.mean_n > 0.0
        out[f"force_mean_{axle}_n"] = f.mean_n
        out[f"force_max_{axle}_n"] = f.max_n
        out[f"force_min_{axle}_n"] = f.min_n
        out[f"crest_{axle}"] = f.max_n / f.mean_n if ok else math.nan
        out[f"rsf_{axle}"] = f.stress_factor
    for axle in fr:
        out[f"hop_fraction_{axle}"] = forces[axle].hop_fraction
    for axle in fr:
        f = forces[axle]
        out[f"patch_length_mean_{axle}_m"] = f.patch_mean_m
        out[f"patch_length_min_{axle}_m"] = f.patch_min_m
        out[f"patch_length_max_{axle}_m"] = f.patch_max_m
    out["vdv_bounce_wk_ms175"] = bounce.vdv_weighted
    w = bounce.rms_weighted
    out["comfort_band"] = iso2631.comfort_band(w) if math.isfinite(w) else ""
    if "driver" in signals:
        d = signals["driver"]
        out["rms_driver_ms2"] = d.rms
        out["rms_driver_wk_ms2"] = d.rms_weighted
        out["vdv_driver_wk_ms175"] = d.vdv_weighted
    return out


def job_measures(
    *,
    sample_rate_hz: float,
    force_f_n,
    force_r_n,
    acc_bounce_ms2,
    acc_pitch_rads2,
    patch_length_f_m,
    patch_length_r_m,
    acc_driver_ms2=None,
    window_start: int = 0,
    force_ref_n: tuple[float, float] | None = None,
) -> dict[str, float | str]:
    """Ride and road-damage measures of one job from its recorded channels.

    The channels are whole records from the start of the run (t = 0): the ISO 2631-1
    weighting filters run over all of it, as in the kernel, and every statistic is taken over
    ``channel[window_start:]``, the metric window. The samples go through the same
    accumulators as in the kernel (`measures.stream`), so a run recorded at every step gives
    the kernel's streamed measures.

    Parameters
    ----------
    sample_rate_hz : float
        Sampling rate of every channel, Hz (at least 220 Hz, the weightings' lowest rate).
    force_f_n, force_r_n : array_like
        Front and rear vertical tire force, N.
    acc_bounce_ms2 : array_like
        Sprung-mass bounce acceleration at the CG, m/s^2.
    acc_pitch_rads2 : array_like
        Sprung-mass pitch acceleration, rad/s^2.
    patch_length_f_m, patch_length_r_m : array_like
        Front and rear contact-patch length, m.
    acc_driver_ms2 : array_like, optional
        Vertical acceleration at the driver position, m/s^2 (see `point_acceleration`); adds
        rms_driver_ms2, rms_driver_wk_ms2 and vdv_driver_wk_ms175.
    window_start : int
        Index of the first sample of the metric window (`metric_window`); 0: the whole record.
    force_ref_n : (float, float), optional
        Reference of each force's accumulator (the static loads, as the kernel uses); default
        the window's mean force. It changes results only at rounding level.

    Returns
    -------
    dict
        Keys as in `MEASURES` (order included), values Python floats, and `comfort_band` a string.
        DLC, crest factor and road stress factor are NaN if the mean force is not positive.
    """
    fs = check_number(sample_rate_hz, "sample_rate_hz", "positive")
    ch, n = check_channels(
        force_f_n=force_f_n,
        force_r_n=force_r_n,
        acc_bounce_ms2=acc_bounce_ms2,
        acc_pitch_rads2=acc_pitch_rads2,
        patch_length_f_m=patch_length_f_m,
        patch_length_r_m=patch_length_r_m,
        acc_driver_ms2=acc_driver_ms2,
        min_size=MIN_SAMPLES,
    )
    k0 = check_int(window_start, "window_start", 0)
    if n - k0 < MIN_SAMPLES:
        raise InputError(f"window_start = {k0} leaves {max(n - k0, 0)} samples of {n}; pass at "
                         f"least {MIN_SAMPLES} samples after it.")
    driver = "acc_driver_ms2" in ch
    layout = truck_layout(fs, driver)
    forces = np.vstack([ch["force_f_n"], ch["force_r_n"]])
    if force_ref_n is None:
        means = forces[:, k0:].mean(axis=1)
        force_ref_n = tuple(float(m) if m > 0.0 else 1.0 for m in means)
    else:
        force_ref_n = tuple(check_number(v, "force_ref_n", "positive") for v in force_ref_n)
    signals = [ch["acc_bounce_ms2"], ch["acc_pitch_rads2"]]
    if driver:
        signals.append(ch["acc_driver_ms2"])
    acc = layout.new_accumulator(force_ref_n)
    stream.replay(layout, acc, forces, np.vstack([ch["patch_length_f_m"],
                                                  ch["patch_length_r_m"]]),
                  np.vstack(signals), k0)
    return measures_of_stream(layout, acc)
