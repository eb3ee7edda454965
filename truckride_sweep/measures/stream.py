"""Measures streamed sample by sample inside a time loop (docs/model.md section 7): a layout
built here in Python, one flat float64 accumulator array per run, the numba helpers a kernel
calls once per sample (any number of force and signal channels, nothing named), a replay of
the same helpers over recorded arrays, and the statistics of a finished accumulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from truckride_sweep.core.pointers import data_pointer
from truckride_sweep.measures.filters import sos_step_at, weighting_coefficients
from truckride_sweep.measures.weightings import weighting_parameters

__all__ = [
    "ForceStats",
    "SignalStats",
    "StreamLayout",
    "replay",
    "statistics",
    "stream_count",
    "stream_force",
    "stream_layout",
    "stream_signal",
]

# Layout vector ``lay`` (int64): a header, then three entries per signal channel.
LAY_N_FORCE = 0  # number of force channels
LAY_N_SIGNAL = 1  # number of signal channels
LAY_FORCE_BASE = 2  # index in ``acc`` of force channel 0's block
LAY_SIGNAL_BASE = 3  # index in ``acc`` of signal channel 0's block
LAY_HEADER = 4
#: Per signal channel i, at ``LAY_HEADER + 3 i``: first coefficient section of its filter in
#: ``coef``, first state section in ``acc`` (section k's two states at 2 (s0 + k)), number of
#: sections (0: unweighted).
LAY_PER_SIGNAL = 3

# Accumulator ``acc`` (float64): the window sample count, the count of the current partial
# sums, then the blocks, then the filter states.
ACC_COUNT = 0
ACC_PARTIAL = 1
_ACC_HEADER = 2
#: Samples summed plainly before the partial sums are folded into the compensated totals:
#: cascade summation, whose error does not grow with the window (a plain sum of 128 terms is
#: exact to 128 eps; the totals are Kahan sums of the partials). It keeps the per-sample work
#: to one add per sum.
FOLD_SAMPLES = 128
#: Slots of a force channel's block. The force is scaled by a reference (``F_REF``, a run's
#: static load: u = F / F_ref), and the first two moments are taken of u - 1, so that the
#: variance of a force varying by a few per cent about its static load suffers no
#: cancellation (shifted data). Partial sums (``F_Q*``) of u - 1, (u - 1)^2, u^4 and the patch
#: length; their compensated totals (value, then Kahan compensation); extremes; hop count.
(
    F_REF, F_INV_REF, F_Q1, F_Q2, F_Q4, F_QP, F_S1, F_C1, F_S2, F_C2, F_S4, F_C4, F_SP, F_CP,
    F_MAX, F_MIN, F_HOP, F_PMIN, F_PMAX,
) = range(19)
FORCE_SLOTS = 20
#: Slots of a signal channel's block: partial sums of x^2, y^2, y^4 (y the weighted signal),
#: then their compensated totals.
(S_QX2, S_QY2, S_QY4, S_X2, S_CX2, S_Y2, S_CY2, S_Y4, S_CY4) = range(9)
SIGNAL_SLOTS = 10


@njit(nogil=True, cache=True, inline="always")
def _kahan_add(acc, i, x):
    """Kahan-compensated ``acc[i] += x``, the running compensation in ``acc[i + 1]`` (the sum
    is ``acc[i] - acc[i + 1]``)."""
    y = x - acc[i + 1]
    t = acc[i] + y
    acc[i + 1] = (t - acc[i]) - y
    acc[i] = t


@njit(nogil=True, cache=True)
def _fold(acc, lay):
    """Add every partial sum into its compensated total and restart the partial sums."""
    fb = lay[LAY_FORCE_BASE]
    for j in range(lay[LAY_N_FORCE]):
        b = fb + FORCE_SLOTS * j
        for q, t in ((F_Q1, F_S1), (F_Q2, F_S2), (F_Q4, F_S4), (F_QP, F_SP)):
            _kahan_add(acc, b + t, acc[b + q])
            acc[b + q] = 0.0
    sb = lay[LAY_SIGNAL_BASE]
    for i in range(lay[LAY_N_SIGNAL]):
        b = sb + SIGNAL_SLOTS * i
        for q, t in ((S_QX2, S_X2), (S_QY2, S_Y2), (S_QY4, S_Y4)):
            _kahan_add(acc, b + t, acc[b + q])
            acc[b + q] = 0.0
    acc[ACC_PARTIAL] = 0.0


@njit(nogil=True, cache=True, inline="always")
def stream_count(acc, lay, in_window):
    """Count one sample of the metric window (call once per sample, after the channels); every
    `FOLD_SAMPLES` samples the partial sums are folded into the totals."""
    if in_window:
        acc[ACC_COUNT] += 1.0
        acc[ACC_PARTIAL] += 1.0
        if acc[ACC_PARTIAL] >= FOLD_SAMPLES:
            _fold(acc, lay)


@njit(nogil=True, cache=True, inline="always")
def stream_force(acc, lay, j, force, patch, in_window):
    """Accumulate one sample of force channel `j` (N) and its contact-patch length (m).

    Statistics of docs/model.md section 7: mean and variance (for DLC), fourth moment (road
    stress factor), maximum, minimum, hop count (force <= 0), patch mean, minimum and maximum.
    ``acc`` and ``lay`` are arrays or `data_pointer`s of them; no validation.
    """
    if in_window:
        b = lay[LAY_FORCE_BASE] + FORCE_SLOTS * j
        u = force * acc[b + F_INV_REF]
        d = u - 1.0
        acc[b + F_Q1] += d
        acc[b + F_Q2] += d * d
        u2 = u * u
        acc[b + F_Q4] += u2 * u2
        acc[b + F_MAX] = max(acc[b + F_MAX], force)
        acc[b + F_MIN] = min(acc[b + F_MIN], force)
        if force <= 0.0:
            acc[b + F_HOP] += 1.0
        acc[b + F_QP] += patch
        acc[b + F_PMIN] = min(acc[b + F_PMIN], patch)
        acc[b + F_PMAX] = max(acc[b + F_PMAX], patch)


@njit(nogil=True, cache=True, inline="always")
def stream_signal(acc, lay, coef, i, x, in_window):
    """Advance signal channel `i` by one sample `x` and return its weighted value.

    The channel's weighting filter (if any, `measures.filters.sos_step_at` with its states in
    ``acc``) advances at every sample from the first, run-in included; the sums of x^2, y^2
    and y^4 (rms, weighted rms, VDV) take only samples of the metric window. An unweighted
    channel returns `x`. No validation.
    """
    h = LAY_HEADER + LAY_PER_SIGNAL * i
    n_sec = lay[h + 2]
    y = x
    if n_sec > 0:
        y = sos_step_at(coef, lay[h], acc, lay[h + 1], n_sec, x)
    if in_window:
        b = lay[LAY_SIGNAL_BASE] + SIGNAL_SLOTS * i
        acc[b + S_QX2] += x * x
        y2 = y * y
        acc[b + S_QY2] += y2
        acc[b + S_QY4] += y2 * y2
    return y


@njit(nogil=True, cache=True)
def _replay(acc, lay, coef, forces, patches, signals, window_start, weighted):
    a = data_pointer(acc)
    ly = data_pointer(lay)
    c = data_pointer(coef)
    n_force = lay[LAY_N_FORCE]
    n_signal = lay[LAY_N_SIGNAL]
    for k in range(forces.shape[1] if n_force > 0 else signals.shape[1]):
        in_window = k >= window_start
        for i in range(n_signal):
            weighted[i, k] = stream_signal(a, ly, c, i, signals[i, k], in_window)
        for j in range(n_force):
            stream_force(a, ly, j, forces[j, k], patches[j, k], in_window)
        stream_count(a, ly, in_window)


@dataclass(frozen=True)
class StreamLayout:
    """Where each channel's statistics sit in an accumulator array (build with `stream_layout`).

    Attributes
    ----------
    forces : tuple of str
        Names of the force channels, in kernel order.
    signals : tuple of (str, str or None)
        (name, weighting) of each signal channel, in kernel order.
    sample_rate_hz : float
        Rate at which the kernel feeds samples (the filters are designed for it).
    lay : ndarray
        int64 layout vector (read-only) the helpers take.
    coef : ndarray
        float64 filter coefficients of every weighting used (read-only).
    size : int
        Length of an accumulator array.
    """

    forces: tuple[str, ...]
    signals: tuple[tuple[str, str | None], ...]
    sample_rate_hz: float
    lay: np.ndarray
    coef: np.ndarray
    size: int

    def new_accumulator(self, force_ref_n=None) -> np.ndarray:
        """A fresh accumulator array (filters at rest, sums at zero, extremes at +-inf).

        `force_ref_n` gives each force channel's reference (its static load, N; default 1):
        any positive value works, one near the mean force keeps the variance exact.
        """
        acc = np.zeros(self.size)
        base = int(self.lay[LAY_FORCE_BASE])
        for j in range(len(self.forces)):
            ref = 1.0 if force_ref_n is None else float(force_ref_n[j])
            b = base + FORCE_SLOTS * j
            acc[b + F_REF] = ref
            acc[b + F_INV_REF] = 1.0 / ref
            acc[b + F_MAX] = acc[b + F_PMAX] = -math.inf
            acc[b + F_MIN] = acc[b + F_PMIN] = math.inf
        return acc


@lru_cache(maxsize=64)
def stream_layout(forces: tuple[str, ...], signals: tuple[tuple[str, str | None], ...],
                  sample_rate_hz: float, below_minimum_rate: bool = False) -> StreamLayout:
    """Layout of the streamed statistics of `forces` and `signals` at `sample_rate_hz` (cached).

    Parameters
    ----------
    forces : tuple of str
        Force channel names (statistics: `ForceStats`).
    signals : tuple of (name, weighting or None)
        Signal channels (statistics: `SignalStats`); a weighting is an ISO 2631-1 name ("Wk",
        "We", "Wd", "Wc") whose filter runs at `sample_rate_hz`.
    sample_rate_hz : float
        Rate of the samples, Hz; at least the minimum rate of every weighting used.
    below_minimum_rate : bool
        Design the filters at a lower rate too (`filters.weighting_coefficients`).

    Raises
    ------
    InputError
        An unknown weighting, or a rate too low for one (`filters.check_sample_rate`).
    """
    fs = float(sample_rate_hz)
    coef_parts: list[np.ndarray] = []
    first_section: dict[str, int] = {}
    n_coef_sections = 0
    per_signal = []
    for _name, weighting in signals:
        if weighting is None:
            per_signal.append((None, 0))
            continue
        key = weighting_parameters(weighting).name
        c = weighting_coefficients(key, fs, below_minimum_rate=below_minimum_rate)
        if key not in first_section:
            first_section[key] = n_coef_sections
            coef_parts.append(c)
            n_coef_sections += c.size // 5
        per_signal.append((key, int(c.size // 5)))

    force_base = _ACC_HEADER
    signal_base = force_base + FORCE_SLOTS * len(forces)
    state_base = signal_base + SIGNAL_SLOTS * len(signals)
    state_base += state_base % 2
    lay = np.zeros(LAY_HEADER + LAY_PER_SIGNAL * len(signals), dtype=np.int64)
    lay[LAY_N_FORCE] = len(forces)
    lay[LAY_N_SIGNAL] = len(signals)
    lay[LAY_FORCE_BASE] = force_base
    lay[LAY_SIGNAL_BASE] = signal_base
    state_section = state_base // 2
    for i, (key, n_sec) in enumerate(per_signal):
        h = LAY_HEADER + LAY_PER_SIGNAL * i
        if key is not None:
            lay[h] = first_section[key]
            lay[h + 1] = state_section
            lay[h + 2] = n_sec
            state_section += n_sec
    coef = np.concatenate(coef_parts) if coef_parts else np.zeros(5)
    lay.setflags(write=False)
    coef.setflags(write=False)
    return StreamLayout(forces=tuple(forces), signals=tuple(signals), sample_rate_hz=fs,
                        lay=lay, coef=coef, size=2 * state_section)


@dataclass(frozen=True)
class ForceStats:
    """Statistics of a force channel over the metric window (NaN where the mean is not > 0)."""

    mean_n: float
    std_n: float
    max_n: float
    min_n: float
    stress_factor: float
    hop_fraction: float
    patch_mean_m: float
    patch_min_m: float
    patch_max_m: float


@dataclass(frozen=True)
class SignalStats:
    """rms of a signal, rms and VDV of its weighted version, over the metric window."""

    rms: float
    rms_weighted: float
    vdv_weighted: float


def statistics(layout: StreamLayout, acc: np.ndarray) -> tuple[dict[str, ForceStats],
                                                               dict[str, SignalStats]]:
    """The statistics of a finished accumulator, per force and per signal channel by name.

    Force: mean = F_ref (1 + S1/n), variance = F_ref^2 (S2/n - (S1/n)^2) (population, divisor
    n), stress factor mean(F^4) / mean(F)^4 = (S4/n) / (1 + S1/n)^4. Signal: rms = sqrt(sum
    x^2 / n), weighted rms the same of y, VDV = (sum y^4 / fs)^(1/4) (rectangle rule). An
    unweighted signal has NaN weighted statistics.
    """
    acc = acc.tolist()  # Python floats: element access without numpy scalars
    n = acc[ACC_COUNT]

    def total(b: int, q: int, t: int) -> float:
        return (acc[b + t] - acc[b + t + 1]) + acc[b + q]

    fb = int(layout.lay[LAY_FORCE_BASE])
    sb = int(layout.lay[LAY_SIGNAL_BASE])
    nan = math.nan
    forces = {}
    for j, name in enumerate(layout.forces):
        b = fb + FORCE_SLOTS * j
        if n <= 0.0:
            forces[name] = ForceStats(*([nan] * 9))
            continue
        ref = acc[b + F_REF]
        m1 = total(b, F_Q1, F_S1) / n
        mean = ref * (1.0 + m1)
        var = ref * ref * max(total(b, F_Q2, F_S2) / n - m1 * m1, 0.0)
        rsf = total(b, F_Q4, F_S4) / n / (1.0 + m1) ** 4 if mean > 0.0 else nan
        forces[name] = ForceStats(
            mean_n=mean, std_n=math.sqrt(var), max_n=acc[b + F_MAX],
            min_n=acc[b + F_MIN], stress_factor=rsf,
            hop_fraction=acc[b + F_HOP] / n, patch_mean_m=total(b, F_QP, F_SP) / n,
            patch_min_m=acc[b + F_PMIN], patch_max_m=acc[b + F_PMAX],
        )
    signals = {}
    for i, (name, weighting) in enumerate(layout.signals):
        b = sb + SIGNAL_SLOTS * i
        if n <= 0.0:
            signals[name] = SignalStats(nan, nan, nan)
            continue
        rms = math.sqrt(total(b, S_QX2, S_X2) / n)
        if weighting is None:
            signals[name] = SignalStats(rms, nan, nan)
        else:
            signals[name] = SignalStats(
                rms, math.sqrt(total(b, S_QY2, S_Y2) / n),
                (total(b, S_QY4, S_Y4) / layout.sample_rate_hz) ** 0.25)
    return forces, signals


def replay(layout: StreamLayout, acc: np.ndarray, forces: np.ndarray, patches: np.ndarray,
           signals: np.ndarray, window_start: int) -> np.ndarray:
    """Feed recorded channels through the same helpers a kernel calls, sample by sample.

    Parameters
    ----------
    layout, acc : StreamLayout, ndarray
        The layout and a fresh accumulator (`StreamLayout.new_accumulator`), updated in place.
    forces, patches : ndarray
        (n_force, n) forces (N) and patch lengths (m), C order.
    signals : ndarray
        (n_signal, n) signals, C order, from the first sample (the filters start there).
    window_start : int
        Index of the first sample of the metric window.

    Returns
    -------
    ndarray
        (n_signal, n) weighted signals (unweighted channels: the signal itself).
    """
    n = forces.shape[1] if len(layout.forces) else signals.shape[1]
    weighted = np.empty((len(layout.signals), n))
    _replay(acc, layout.lay, layout.coef, np.ascontiguousarray(forces, dtype=np.float64),
            np.ascontiguousarray(patches, dtype=np.float64),
            np.ascontiguousarray(signals, dtype=np.float64), int(window_start), weighted)
    return weighted
