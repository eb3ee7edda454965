"""Measures streamed sample by sample inside a time loop (docs/model.md section 7): a layout
built here in Python, one flat float64 accumulator array per run, the numba helpers a kernel
calls once per sample (any number of force and signal channels, nothing named; the signals
two at a time, on the two lanes of one vector instruction), a replay of the same helpers over
recorded arrays, and the statistics of a finished accumulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from llvmlite import ir
from numba import njit
from numba.core import cgutils, types
from numba.extending import intrinsic

from truckride_sweep.core import lanes
from truckride_sweep.core.jitcache import refresh_cache_of
from truckride_sweep.core.pointers import data_pointer
from truckride_sweep.measures.filters import (
    PAIR_COEFS,
    pair_coefficients,
    pair_state_size,
    sos_pair_step_at,
    weighting_coefficients,
)
from truckride_sweep.measures.weightings import weighting_parameters

__all__ = [
    "ForceStats",
    "SignalStats",
    "StreamLayout",
    "n_pairs",
    "pair_entries",
    "put_weighted_pair",
    "replay",
    "statistics",
    "stream_close",
    "stream_count",
    "stream_flush_pair",
    "stream_force",
    "stream_layout",
    "stream_patch",
    "stream_signal_pair",
    "stream_signal_pair_at",
]

# Layout vector ``lay`` (int64): a header, then three entries per pair of signal channels.
LAY_N_FORCE = 0  # number of force channels
LAY_N_SIGNAL = 1  # number of signal channels
LAY_FORCE_BASE = 2  # index in ``acc`` of force channel 0's block
LAY_SIGNAL_BASE = 3  # index in ``acc`` of signal pair 0's block
LAY_SAMPLE_BASE = 4  # index in ``acc`` of force channel 0's buffer of samples
LAY_HEADER = 5
#: Signal channels 2 p and 2 p + 1 are pair p, advanced together (`stream_signal_pair`; an odd
#: last channel has an idle partner fed zeros). Per pair, at ``LAY_HEADER + 3 p``: index in
#: ``coef`` of its filter coefficients (`filters.pair_coefficients`), index in ``acc`` of its
#: filter states (`filters.pair_state_size`), number of filter stages (at least 1: an
#: unweighted channel's filter is an identity).
LAY_PER_PAIR = 3

# Accumulator ``acc`` (float64): the window sample count (set by `stream_close`), whether
# patches are streamed, then the blocks, the filter states and the force samples' buffers.
ACC_COUNT = 0
ACC_PATCH = 1  # 1.0: the force channels' patch lengths are streamed; 0.0: they are not
_ACC_HEADER = 2
#: Samples summed plainly before the partial sums are folded into the compensated totals:
#: cascade summation, whose error does not grow with the window (a plain sum of 128 terms is
#: exact to 128 eps; the totals are Kahan sums of the partials). It keeps the per-sample work
#: to one add per sum. A power of two: the fold is due when the window's sample index, masked
#: by FOLD_SAMPLES - 1, is all ones (no counter in memory). A force channel's samples (and
#: its patch lengths) are buffered for as many samples and summed at the fold, four samples
#: to an instruction (`_force_blocks`): its statistics cost one store a sample in the loop.
FOLD_SAMPLES = 128
#: Floats of a force channel's buffer: FOLD_SAMPLES forces, then as many patch lengths.
SAMPLE_SLOTS = 2 * FOLD_SAMPLES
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
#: Slots of a signal pair's block, each two float64 (channel 2 p, then 2 p + 1): partial sums
#: of x^2, y^2, y^4 (y the weighted signal), then their compensated totals.
(S_QX2, S_QY2, S_QY4, S_X2, S_CX2, S_Y2, S_CY2, S_Y4, S_CY4) = range(9)
PAIR_SLOTS = 18
#: Each pair's filter states, and the force samples' buffers, start at a multiple of four
#: floats, so that where the array is 32-byte aligned no load of four lanes spans two cache
#: lines.
_STATE_ALIGN = 4


@njit(nogil=True, cache=True, inline="always")
def n_pairs(n_signal):
    """Signal pairs of `n_signal` channels (an odd last one has an idle partner)."""
    return (n_signal + 1) // 2


@njit(nogil=True, cache=True, inline="always")
def _kahan_add(acc, i, c, x):
    """Kahan-compensated ``acc[i] += x``, the running compensation in ``acc[c]`` (the sum is
    ``acc[i] - acc[c]``)."""
    y = x - acc[c]
    t = acc[i] + y
    acc[c] = (t - acc[i]) - y
    acc[i] = t


@intrinsic
def _add_squares_pair(typingctx, acc, b, xa, xb, ya, yb):
    """``acc[b : b + 2] += x^2``, ``acc[b + 2 : b + 4] += y^2``, ``acc[b + 4 : b + 6] += y^4``
    on the two lanes (x = (xa, xb), y = (ya, yb)), each sum a fused multiply-add."""
    if not (lanes.accepts(acc) and isinstance(b, types.Integer)):
        return None
    sig = types.void(acc, b, types.float64, types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        ap = lanes.data_address(context, builder, signature.args[0], args[0])
        bi = lanes.index_i64(context, builder, args[1], signature.args[1])
        x = lanes.pack(builder, args[2], args[3])
        y = lanes.pack(builder, args[4], args[5])
        y2 = builder.fmul(y, y)
        for k, (u, v) in enumerate(((x, x), (y, y), (y2, y2))):
            total = lanes.fma(builder, u, v, lanes.load_pair(builder, ap, bi, 2 * k))
            lanes.store_pair(builder, total, ap, bi, 2 * k)
        return context.get_dummy_value()

    return sig, codegen


def _lane_sum(builder, v):
    """(v0 + v1) + (v2 + v3) of four lanes: one order of rounding, on every machine."""
    h = [lanes.lane(builder, v, k) for k in range(4)]
    return builder.fadd(builder.fadd(h[0], h[1]), builder.fadd(h[2], h[3]))


def _lane_reduce(builder, v, op):
    """`op` (`lanes.maxnum` or `lanes.minnum`) over the four lanes of v."""
    h = [lanes.lane(builder, v, k) for k in range(4)]
    return op(builder, op(builder, h[0], h[1]), op(builder, h[2], h[3]))


def _block_loop(builder, ap, buf, n4, init, update):
    """Run ``update(x, values)`` over the ``n4`` quads of samples from ``ap[buf]`` (x: four
    samples; values: the running four-lane vectors, one per entry of `init`, each starting at
    that scalar in every lane); return the final vectors."""
    slots = [cgutils.alloca_once_value(builder, ir.Constant(lanes.QUAD, [v] * 4))
             for v in init]
    with cgutils.for_range(builder, n4) as loop:
        at = builder.add(buf, builder.mul(loop.index, ir.Constant(buf.type, 4)))
        new = update(lanes.load_quad(builder, ap, at), [builder.load(s) for s in slots])
        for slot, v in zip(slots, new, strict=True):
            builder.store(v, slot)
    return [builder.load(s) for s in slots]


def _add_to(builder, ap, bi, slot, value, op=None):
    """``ap[bi + slot] = ap[bi + slot] + value`` (or ``op(ap[bi + slot], value)``)."""
    p = builder.gep(ap, [builder.add(bi, ir.Constant(bi.type, slot))])
    old = builder.load(p)
    builder.store(builder.fadd(old, value) if op is None else op(builder, old, value), p)


def _block_signature(acc, b, buf, n4, emit):
    """Typing of a block intrinsic ``f(acc, b, buf, n4)`` (`_force_quads`, `_patch_quads`):
    its signature and codegen, which calls ``emit(builder, ap, bi, fi, ni)`` with the float64*
    of `acc` and the three indices as i64; None for arguments it does not take."""
    if not (lanes.accepts(acc) and all(isinstance(t, types.Integer) for t in (b, buf, n4))):
        return None

    def codegen(context, builder, signature, args):
        ty = signature.args
        ap = lanes.data_address(context, builder, ty[0], args[0])
        emit(builder, ap, *(lanes.index_i64(context, builder, a, t)
                            for a, t in zip(args[1:], ty[1:], strict=True)))
        return context.get_dummy_value()

    return types.void(acc, b, buf, n4), codegen


def _emit_force_quads(builder, ap, bi, fi, ni):
    inv = builder.load(builder.gep(ap, [builder.add(bi, ir.Constant(bi.type, F_INV_REF))]))
    inv = lanes.pack_quad(builder, inv, inv, inv, inv)
    one = ir.Constant(lanes.QUAD, [1.0] * 4)
    zero = ir.Constant(lanes.QUAD, [0.0] * 4)

    def update(f, v):
        q1, q2, q4, hi, lo, hop = v
        u = builder.fmul(f, inv)
        d = builder.fsub(u, one)
        u2 = builder.fmul(u, u)
        hops = builder.select(builder.fcmp_ordered("<=", f, zero), one, zero)
        return [builder.fadd(q1, d), lanes.fma(builder, d, d, q2),
                lanes.fma(builder, u2, u2, q4), lanes.maxnum(builder, hi, f),
                lanes.minnum(builder, lo, f), builder.fadd(hop, hops)]

    q1, q2, q4, hi, lo, hop = _block_loop(builder, ap, fi, ni,
                                          (0.0, 0.0, 0.0, -math.inf, math.inf, 0.0), update)
    for slot, v in ((F_Q1, q1), (F_Q2, q2), (F_Q4, q4), (F_HOP, hop)):
        _add_to(builder, ap, bi, slot, _lane_sum(builder, v))
    _add_to(builder, ap, bi, F_MAX, _lane_reduce(builder, hi, lanes.maxnum), lanes.maxnum)
    _add_to(builder, ap, bi, F_MIN, _lane_reduce(builder, lo, lanes.minnum), lanes.minnum)


def _emit_patch_quads(builder, ap, bi, fi, ni):
    def update(x, v):
        total, hi, lo = v
        return [builder.fadd(total, x), lanes.maxnum(builder, hi, x),
                lanes.minnum(builder, lo, x)]

    total, hi, lo = _block_loop(builder, ap, fi, ni, (0.0, -math.inf, math.inf), update)
    _add_to(builder, ap, bi, F_QP, _lane_sum(builder, total))
    _add_to(builder, ap, bi, F_PMAX, _lane_reduce(builder, hi, lanes.maxnum), lanes.maxnum)
    _add_to(builder, ap, bi, F_PMIN, _lane_reduce(builder, lo, lanes.minnum), lanes.minnum)


@intrinsic
def _force_quads(typingctx, acc, b, buf, n4):
    """Add the statistics of the ``4 n4`` force samples at ``acc[buf:]`` to the partial sums,
    extremes and hop count of the force block at ``acc[b:]`` (the arithmetic of
    `_force_blocks`' scalar rest on four samples per instruction, the lanes then added in one
    order)."""
    return _block_signature(acc, b, buf, n4, _emit_force_quads)


@intrinsic
def _patch_quads(typingctx, acc, b, buf, n4):
    """Add the ``4 n4`` patch lengths at ``acc[buf:]`` to the patch sum and extremes of the
    force block at ``acc[b:]`` (`_force_quads`' form of the patch sums)."""
    return _block_signature(acc, b, buf, n4, _emit_patch_quads)


@njit(nogil=True, cache=True)
def _force_blocks(acc, lay, n):
    """Sum the first `n` buffered samples (1 .. FOLD_SAMPLES) of every force channel (and its
    patch lengths, if streamed) into its block: four at a time (`_force_quads`), the last
    ``n % 4`` one by one with the same arithmetic."""
    n4 = n // 4
    patch = acc[ACC_PATCH] != 0.0
    for j in range(lay[LAY_N_FORCE]):
        b = lay[LAY_FORCE_BASE] + FORCE_SLOTS * j
        buf = lay[LAY_SAMPLE_BASE] + SAMPLE_SLOTS * j
        _force_quads(acc, b, buf, n4)
        for i in range(buf + 4 * n4, buf + n):
            force = acc[i]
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
        if patch:
            pb = buf + FOLD_SAMPLES
            _patch_quads(acc, b, pb, n4)
            for i in range(pb + 4 * n4, pb + n):
                acc[b + F_QP] += acc[i]
                acc[b + F_PMIN] = min(acc[b + F_PMIN], acc[i])
                acc[b + F_PMAX] = max(acc[b + F_PMAX], acc[i])


@njit(nogil=True, cache=True)
def _fold(acc, lay):
    """Add every partial sum into its compensated total and restart the partial sums."""
    fb = lay[LAY_FORCE_BASE]
    for j in range(lay[LAY_N_FORCE]):
        b = fb + FORCE_SLOTS * j
        for q, t in ((F_Q1, F_S1), (F_Q2, F_S2), (F_Q4, F_S4), (F_QP, F_SP)):
            _kahan_add(acc, b + t, b + t + 1, acc[b + q])
            acc[b + q] = 0.0
    sb = lay[LAY_SIGNAL_BASE]
    for p in range(n_pairs(lay[LAY_N_SIGNAL])):
        for c in range(2):
            b = sb + PAIR_SLOTS * p + c
            for q, t in ((S_QX2, S_X2), (S_QY2, S_Y2), (S_QY4, S_Y4)):
                _kahan_add(acc, b + 2 * t, b + 2 * t + 2, acc[b + 2 * q])
                acc[b + 2 * q] = 0.0


@njit(nogil=True, cache=True, inline="always")
def stream_count(acc, lay, k, k0):
    """End sample `k` of a stream whose metric window starts at sample `k0` (call once per
    sample, after the channels): every `FOLD_SAMPLES` samples of the window the partial sums
    are folded into the totals. The count itself is `stream_close`'s."""
    if k >= k0 and ((k - k0) & (FOLD_SAMPLES - 1)) == FOLD_SAMPLES - 1:
        _force_blocks(acc, lay, FOLD_SAMPLES)
        _fold(acc, lay)


@njit(nogil=True, cache=True, inline="always")
def stream_close(acc, lay, n_samples, k0):
    """Close a stream of `n_samples` samples (0 .. n_samples - 1) whose metric window starts
    at sample `k0`: sum the force samples buffered since the last fold and record the
    window's sample count (the statistics divide by it)."""
    n_window = max(n_samples - k0, 0)
    rest = n_window & (FOLD_SAMPLES - 1)
    if rest > 0:
        _force_blocks(acc, lay, rest)
    acc[ACC_COUNT] = n_window


@njit(nogil=True, cache=True, inline="always")
def _sample_slot(lay, j, k, k0):
    """Index in ``acc`` of sample `k`'s force of channel `j` in its buffer (its patch length
    sits FOLD_SAMPLES further): the window's sample index k - k0 modulo FOLD_SAMPLES."""
    return lay[LAY_SAMPLE_BASE] + SAMPLE_SLOTS * j + ((k - k0) & (FOLD_SAMPLES - 1))


@njit(nogil=True, cache=True, inline="always")
def stream_force(acc, lay, j, force, k, k0):
    """Take sample `k` of force channel `j` (N), in a stream whose metric window starts at
    sample `k0`.

    Statistics of docs/model.md section 7: mean and variance (for DLC), fourth moment (road
    stress factor), maximum, minimum, hop count (force <= 0); its contact-patch length is
    `stream_patch`'s. A sample of the window is buffered, and summed with the buffer's others
    at the fold (`stream_count`) or the close. ``acc`` and ``lay`` are arrays or
    `data_pointer`s of them; no validation.
    """
    if k >= k0:
        acc[_sample_slot(lay, j, k, k0)] = force


@njit(nogil=True, cache=True, inline="always")
def stream_patch(acc, lay, j, patch, k, k0):
    """Take sample `k` of force channel `j`'s contact-patch length (m): mean, minimum,
    maximum (buffered as `stream_force`'s). A stream without patches (point tires: length 0
    at every sample) skips it, its accumulator made with ``patch=False``
    (`StreamLayout.new_accumulator`)."""
    if k >= k0:
        acc[_sample_slot(lay, j, k, k0) + FOLD_SAMPLES] = patch


@njit(nogil=True, cache=True, inline="always")
def pair_entries(lay, p):
    """Where signal pair `p` sits: (index in ``coef`` of its filter coefficients, index in
    ``acc`` of its filter states, its number of filter stages, index in ``acc`` of its block
    of sums), the arguments of `stream_signal_pair_at`. No validation."""
    h = LAY_HEADER + LAY_PER_PAIR * p
    return lay[h], lay[h + 1], lay[h + 2], lay[LAY_SIGNAL_BASE] + PAIR_SLOTS * p


@njit(nogil=True, cache=True, inline="always")
def stream_signal_pair(acc, lay, coef, p, xa, xb, k, k0):
    """Advance signal pair `p` (channels 2 p and 2 p + 1) by sample `k` of each, `xa` and `xb`,
    in a stream whose metric window starts at sample `k0`; return their weighted values of
    sample k - 1 (the filters' outputs come a sample late, `filters.sos_pair_step_at`; after
    the last sample, `stream_flush_pair` gives its values).

    The channels' weighting filters (states in ``acc``) advance at every sample from the
    first, run-in included; the sums of x^2, y^2 and y^4 (rms, weighted rms, VDV) take only
    samples of the metric window. An unweighted channel returns its sample (its lane's
    sections pass it through). The idle partner of an odd last channel is fed 0. No
    validation.
    """
    # Not `stream_signal_pair_at` of `pair_entries`: in this form the specialised kernels
    # compile to the code they had before those two existed (their assembly checked the same;
    # with the general kernel's changes their measures cost had moved from 0.7-1.5 % to
    # 2.0-2.8 % of a step, measured, by the register allocation of the whole loop).
    h = LAY_HEADER + LAY_PER_PAIR * p
    ya, yb = sos_pair_step_at(coef, lay[h], acc, lay[h + 1], lay[h + 2], xa, xb)
    if k > k0:
        _add_squares_pair(acc, lay[LAY_SIGNAL_BASE] + PAIR_SLOTS * p, xa, xb, ya, yb)
    elif k == k0:
        # y is of sample k0 - 1, outside the window; adding 0 leaves a sum as it is
        _add_squares_pair(acc, lay[LAY_SIGNAL_BASE] + PAIR_SLOTS * p, xa, xb, 0.0, 0.0)
    return ya, yb


@njit(nogil=True, cache=True, inline="always")
def stream_signal_pair_at(acc, coef, c0, s0, n_stages, b, xa, xb, k, k0):
    """`stream_signal_pair` of the pair whose `pair_entries` are (c0, s0, n_stages, b): for a
    time loop that reads them once, before its first sample, instead of at every sample
    from the layout."""
    ya, yb = sos_pair_step_at(coef, c0, acc, s0, n_stages, xa, xb)
    if k > k0:
        _add_squares_pair(acc, b, xa, xb, ya, yb)
    elif k == k0:
        # y is of sample k0 - 1, outside the window; adding 0 leaves a sum as it is
        _add_squares_pair(acc, b, xa, xb, 0.0, 0.0)
    return ya, yb


@njit(nogil=True, cache=True, inline="always")
def stream_flush_pair(acc, lay, coef, p, n_samples, k0):
    """After the last of `n_samples` samples (0 .. n_samples - 1) of signal pair `p`, return
    its weighted values of that sample and add them to the window's sums (if it is in the
    window that starts at sample `k0` >= 0). Ends the pair's filters. No validation."""
    h = LAY_HEADER + LAY_PER_PAIR * p
    ya, yb = sos_pair_step_at(coef, lay[h], acc, lay[h + 1], lay[h + 2], 0.0, 0.0)
    if n_samples > k0:
        _add_squares_pair(acc, lay[LAY_SIGNAL_BASE] + PAIR_SLOTS * p, 0.0, 0.0, ya, yb)
    return ya, yb


@njit(nogil=True, cache=True, inline="always")
def put_weighted_pair(out, row, col, p, n_signal, ya, yb):
    """Write signal pair `p`'s weighted values into column `col` of `out`, rows ``row + 2 p``
    and ``row + 2 p + 1`` (the second only if that channel exists: not an idle partner)."""
    i = 2 * p
    out[row + i, col] = ya
    if i + 1 < n_signal:
        out[row + i + 1, col] = yb


@njit(nogil=True, cache=True)
def _replay(acc, lay, coef, forces, patches, signals, window_start, weighted):
    a = data_pointer(acc)
    ly = data_pointer(lay)
    c = data_pointer(coef)
    n_force = lay[LAY_N_FORCE]
    n_signal = lay[LAY_N_SIGNAL]
    n = forces.shape[1] if n_force > 0 else signals.shape[1]
    for k in range(n):
        for p in range(n_pairs(n_signal)):
            i = 2 * p
            xb = signals[i + 1, k] if i + 1 < n_signal else 0.0
            ya, yb = stream_signal_pair(a, ly, c, p, signals[i, k], xb, k, window_start)
            if k > 0:
                put_weighted_pair(weighted, 0, k - 1, p, n_signal, ya, yb)
        for j in range(n_force):
            stream_force(a, ly, j, forces[j, k], k, window_start)
            stream_patch(a, ly, j, patches[j, k], k, window_start)
        stream_count(a, ly, k, window_start)
    for p in range(n_pairs(n_signal)):
        ya, yb = stream_flush_pair(a, ly, c, p, n, window_start)
        if n > 0:
            put_weighted_pair(weighted, 0, n - 1, p, n_signal, ya, yb)
    stream_close(a, ly, n, window_start)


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
        float64 filter coefficients of every signal pair, the two channels' sections laid
        out in stages of four lanes (`filters.pair_coefficients`; read-only).
    size : int
        Length of an accumulator array.
    """

    forces: tuple[str, ...]
    signals: tuple[tuple[str, str | None], ...]
    sample_rate_hz: float
    lay: np.ndarray
    coef: np.ndarray
    size: int

    def new_accumulator(self, force_ref_n=None, patch: bool = True) -> np.ndarray:
        """A fresh accumulator array (filters at rest, sums at zero, extremes at +-inf).

        `force_ref_n` gives each force channel's reference (its static load, N; default 1):
        any positive value works, one near the mean force keeps the variance exact. With
        ``patch=False`` the kernel streams no patch (`stream_patch`): the patch statistics
        start, and stay, at those of a patch of length 0 at every sample (a point tire's).
        """
        acc = np.zeros(self.size)
        acc[ACC_PATCH] = 1.0 if patch else 0.0
        base = int(self.lay[LAY_FORCE_BASE])
        for j in range(len(self.forces)):
            ref = 1.0 if force_ref_n is None else float(force_ref_n[j])
            b = base + FORCE_SLOTS * j
            acc[b + F_REF] = ref
            acc[b + F_INV_REF] = 1.0 / ref
            acc[b + F_MAX] = -math.inf
            acc[b + F_MIN] = math.inf
            acc[b + F_PMAX] = -math.inf if patch else 0.0
            acc[b + F_PMIN] = math.inf if patch else 0.0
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
    filters = [None if weighting is None else weighting_coefficients(
        weighting_parameters(weighting).name, fs, below_minimum_rate=below_minimum_rate)
        for _name, weighting in signals]
    n_pair = n_pairs(len(signals))
    filters.append(None)  # the idle partner of an odd last channel
    pair_coef = [pair_coefficients(filters[2 * p], filters[2 * p + 1]) for p in range(n_pair)]

    force_base = _ACC_HEADER
    signal_base = force_base + FORCE_SLOTS * len(forces)
    # Pairs 16-byte aligned (numpy aligns an array's start so): no load spans two cache lines.
    signal_base += signal_base % 2
    state_base = signal_base + PAIR_SLOTS * n_pair
    state_base += -state_base % _STATE_ALIGN
    lay = np.zeros(LAY_HEADER + LAY_PER_PAIR * n_pair, dtype=np.int64)
    lay[LAY_N_FORCE] = len(forces)
    lay[LAY_N_SIGNAL] = len(signals)
    lay[LAY_FORCE_BASE] = force_base
    lay[LAY_SIGNAL_BASE] = signal_base
    coef_at = 0
    state_at = state_base
    for p, c in enumerate(pair_coef):
        h = LAY_HEADER + LAY_PER_PAIR * p
        n_stages = c.size // PAIR_COEFS
        lay[h], lay[h + 1], lay[h + 2] = coef_at, state_at, n_stages
        coef_at += c.size
        state_at += pair_state_size(n_stages)
        state_at += -state_at % _STATE_ALIGN
    lay[LAY_SAMPLE_BASE] = state_at
    size = state_at + SAMPLE_SLOTS * len(forces)
    coef = np.concatenate(pair_coef) if pair_coef else np.zeros(PAIR_COEFS)
    lay.setflags(write=False)
    coef.setflags(write=False)
    return StreamLayout(forces=tuple(forces), signals=tuple(signals), sample_rate_hz=fs,
                        lay=lay, coef=coef, size=size)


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
    # Python floats: element access without numpy scalars (the sample buffers, at the end,
    # are not read)
    acc = acc[:int(layout.lay[LAY_SAMPLE_BASE])].tolist()
    n = acc[ACC_COUNT]

    def total(b: int, q: int, t: int, stride: int = 1) -> float:
        return (acc[b + stride * t] - acc[b + stride * (t + 1)]) + acc[b + stride * q]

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
        b = sb + PAIR_SLOTS * (i // 2) + i % 2  # its lane's slots: every second float
        if n <= 0.0:
            signals[name] = SignalStats(nan, nan, nan)
            continue
        rms = math.sqrt(total(b, S_QX2, S_X2, 2) / n)
        if weighting is None:
            signals[name] = SignalStats(rms, nan, nan)
        else:
            signals[name] = SignalStats(
                rms, math.sqrt(total(b, S_QY2, S_Y2, 2) / n),
                (total(b, S_QY4, S_Y4, 2) / layout.sample_rate_hz) ** 0.25)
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


# Before any cached function of this folder is loaded (core/jitcache.py says why).
refresh_cache_of(_fold)
