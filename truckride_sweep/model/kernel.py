"""The time-stepping kernel for every vehicle (docs/model.md sections 2-7 and 10): force
elements and tire sets acting through sparse rows, contact search, per-axle self-excitations,
fixed-step RK4, physical bounds and the streamed measures in one numba loop. Everything here
takes only arrays and scalars and never validates; `model.simulate.simulate` validates and
`model.assembly.kernel_tables` packs the tables laid out below.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from numba import njit

from truckride_sweep.core.jitcache import refresh_cache_of
from truckride_sweep.core.pointers import data_pointer, keep_alive, pointer_offset
from truckride_sweep.measures.stream import (
    LAY_N_FORCE,
    LAY_N_SIGNAL,
    n_pairs,
    pair_entries,
    put_weighted_pair,
    stream_close,
    stream_count,
    stream_flush_pair,
    stream_force,
    stream_patch,
    stream_signal_pair,
    stream_signal_pair_at,
)
from truckride_sweep.model.contact import footprint_force, point_force
from truckride_sweep.model.excitations import AX_OMEGA, axle_excitations

#: Element laws (docs/model.md section 10.3): the dynamic force F (static part removed) of the
#: compression d = row . q and its rate d'.
LAW_LINEAR = 0  # F = k d + c d'
LAW_PROGRESSIVE = 1  # F = k d + c d' + k3 d^3
LAW_LEAF = 2  # F = k d + c d' + F_c tanh(d' / v_eps)
LAW_AIR = 3  # F = c d' + A (p - p_a) - F0, p = p0 (mu V0 / (V0 - A d))^n
#: Width of a chunk of a sparse row: rows and B vectors are stored as whole chunks of this many
#: (index, value) pairs, zero-padded, so that the inner loops have a constant trip count and
#: unroll (pitch-plane rows have at most four entries).
CHUNK = 4

#: Columns of the element table ``el_i`` (int64): law, first row chunk, row chunks, first B
#: chunk, B chunks, index of its gas-mass state in y (or -1). ``el_f`` (float64, `EL_WIDTH_F`):
#: k, c, then the law's parameters (k3; F_c, 1/v_eps; A, V0, n, p0, p_a, F0).
EL_LAW, EL_R0, EL_NR, EL_B0, EL_NB, EL_GAS = range(6)
EL_WIDTH_I, EL_WIDTH_F = 6, 8
#: Columns of the tire-set tables: ``ts_i`` first row chunk, row chunks, first B chunk, B
#: chunks, excitation row (of ``ax_f``: the axle in the pitch plane, the wheel in 3-D), road
#: track (row of the stacked road); ``ts_f`` distance ahead of the last axle, R, delta_s, K_r,
#: k, c, P, 1/(2R), 1/(0.6 R).
TS_R0, TS_NR, TS_B0, TS_NB, TS_AXLE, TS_TRACK = range(6)
TS_X, TS_R, TS_DS, TS_KR, TS_K, TS_C, TS_P, TS_INV2R, TS_INV06R = range(9)
TS_WIDTH_I, TS_WIDTH_F = 6, 9

#: The kernel's own records of the elements and tire sets, built once per call by `_records`
#: (not part of the packed tables), so that one index serves everything an element or tire set
#: reads instead of an index table, two chunk tables and a parameter table. A record's row and
#: B vector each have a kind: one entry (`K_ONE`: a wheel's own coordinate), one or two
#: chunks (`K_CHUNK1`, `K_CHUNK2`: every pitch-plane and 3-D row), each with its `REC_N`
#: indices (into y for a row, the slots n_q + index of dy for a B vector) and values in the
#: record, in chunk order; or longer (`K_CHUNKED`), with its first chunk and chunks in the
#: first two index slots, read through the chunk tables.
K_ONE, K_CHUNK1, K_CHUNK2, K_CHUNKED = range(4)
REC_N = 2 * CHUNK
#: Element record ``er_i`` (int64): law, gas state (or -1), row kind, B kind, then the row's
#: and the B vector's `REC_N` indices; ``er_f`` (float64): the `el_f` row, then their values,
#: then (air springs) the `POLY_TERMS` binomial coefficients of `polytropic_power`.
ER_LAW, ER_GAS, ER_RK, ER_BK, ER_ROW = range(5)  # the B kind next to the row's (`_pack_pair`)
ER_DY = ER_ROW + REC_N
ER_WIDTH_I = ER_DY + REC_N
ER_RV = EL_WIDTH_F
ER_BV = ER_RV + REC_N
ER_SERIES = ER_BV + REC_N
#: Terms of the binomial series of `polytropic_power` (powers e .. e^8).
POLY_TERMS = 8
ER_WIDTH_F = ER_SERIES + POLY_TERMS
#: Tire-set record ``tr_i``: row kind, B kind, excitation row, offsets of its road track in
#: the stacked road and road tables, then the indices; ``tr_f``: the `ts_f` row, then values.
TR_RK, TR_BK, TR_AXLE, TR_ROAD, TR_AUX, TR_ROW = range(6)  # as ER_RK, ER_BK
TR_DY = TR_ROW + REC_N
TR_WIDTH_I = TR_DY + REC_N
TR_RV = TS_WIDTH_F
TR_BV = TR_RV + REC_N
TR_WIDTH_F = TR_BV + REC_N

TIRE_FOOTPRINT = 0
TIRE_POINT = 1
#: Tire models by name (the ``tire_model`` of `simulate`), with their kernel codes.
TIRE_MODELS: dict[str, int] = {"footprint": TIRE_FOOTPRINT, "point": TIRE_POINT}

#: Why `integrate` stopped: it ran to the end; the state or a force became non-finite; a tire
#: force passed its bound; an element's deflection passed its bound; a road point within a
#: wheel's shadow rose above the wheel centre (no tire can envelop that: the contact search
#: assumes the road stays below the centre).
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_TIRE_FORCE = 2
STATUS_SUSPENSION = 3
STATUS_ROAD_ABOVE_CENTRE = 4

#: Steps between exact re-evaluations of the wheel-angle rotations (bounds round-off drift).
_RESYNC_STEPS = 4096


def channel_layout(n_q: int, n_y: int, n_sets: int, n_signal: int) -> dict[str, slice]:
    """Rows of the record array `integrate` returns: time, tire-set forces, sines of the
    contact half-angles, accelerations q'', the state y = [q, q', gas] and the weighted
    signals."""
    out = {"t": slice(0, 1), "force": slice(1, 1 + n_sets),
           "sin_alpha": slice(1 + n_sets, 1 + 2 * n_sets)}
    a0 = 1 + 2 * n_sets
    out["acc"] = slice(a0, a0 + n_q)
    out["state"] = slice(a0 + n_q, a0 + n_q + n_y)
    w0 = a0 + n_q + n_y
    out["weighted"] = slice(w0, w0 + n_signal)
    return out


@njit(nogil=True, cache=True, inline="always")
def _row_dots(ci, cv, c0, nc, y, n_q):
    """(row . q, row . q') of a state y = [q, q', ...] for the row in chunks c0 .. c0+nc-1
    (rows of more than two chunks, `_record_dots`; one-entry rows never come here)."""
    # The first chunk (a row has at least one, `assembly.kernel_tables`) in straight-line code
    # and the rest in a loop of unknown trip count that LLVM's loop vectorizer would otherwise
    # turn into masked gathers, slower than scalar loads at these lengths.
    b = CHUNK * c0
    s = 0.0
    sd = 0.0
    for m in range(CHUNK):
        j = ci[b + m]
        s += cv[b + m] * y[j]
        sd += cv[b + m] * y[n_q + j]
    c = c0 + 1
    while c < c0 + nc:
        b = CHUNK * c
        for m in range(CHUNK):
            j = ci[b + m]
            s += cv[b + m] * y[j]
            sd += cv[b + m] * y[n_q + j]
        c += 1
    return s, sd


@njit(nogil=True, cache=True, inline="always")
def _scatter(ci, cv, c0, nc, f, dy, off):
    """dy[off + index] += value * f over the chunks c0 .. c0 + nc - 1."""
    # First chunk straight-line, as in `_row_dots` (no masked scatters).
    b = CHUNK * c0
    for m in range(CHUNK):
        dy[off + ci[b + m]] += cv[b + m] * f
    c = c0 + 1
    while c < c0 + nc:
        b = CHUNK * c
        for m in range(CHUNK):
            dy[off + ci[b + m]] += cv[b + m] * f
        c += 1


@njit(nogil=True, cache=True)
def vector_kind(chunk_v, c0, nc):
    """Kind of the sparse vector in chunks c0 .. c0+nc-1: `K_ONE` (one entry: the padding of
    a chunk follows its entries), `K_CHUNK1`, `K_CHUNK2` or `K_CHUNKED` (more than two
    chunks); `_pack_vector` and `model.specialise` both go by it."""
    if nc == 1 and chunk_v[c0, 1] == 0.0:
        return K_ONE
    if nc > 2:
        return K_CHUNKED
    return K_CHUNK1 if nc == 1 else K_CHUNK2


@njit(nogil=True, cache=True)
def _pack_vector(chunk_i, chunk_v, c0, nc, off, ri, b, rv, bv):
    """Kind of the sparse vector in chunks c0 .. c0+nc-1, its indices (+ off) and values
    written into ``ri[b:]``, ``rv[bv:]`` (for `K_CHUNKED`: c0 and nc in ``ri[b:b+2]``)."""
    kind = vector_kind(chunk_v, c0, nc)
    if kind == K_ONE:
        # Its padding would only add exact zeros, through a chain of three dependent fused
        # multiply-adds on the critical path of the contact search, or into the sinks for a
        # B vector.
        ri[b] = off + chunk_i[c0, 0]
        rv[bv] = chunk_v[c0, 0]
        return K_ONE
    if kind == K_CHUNKED:
        ri[b] = c0
        ri[b + 1] = nc
        return K_CHUNKED
    for c in range(nc):
        for m in range(CHUNK):
            ri[b + CHUNK * c + m] = off + chunk_i[c0 + c, m]
            rv[bv + CHUNK * c + m] = chunk_v[c0 + c, m]
    return kind


@njit(nogil=True, cache=True)
def _pack_pair(chunk_i, chunk_v, r0, nr, b0, nb, n_q, ri, k, row, dy, rv, rv0, bv0):
    """A record's row (chunks r0 ..) and B vector (chunks b0 .., slots n_q + index of dy):
    their kinds in ``ri[k]``, ``ri[k + 1]``, their indices at ``ri[row:]``, ``ri[dy:]`` and
    values at ``rv[rv0:]``, ``rv[bv0:]`` (`_pack_vector`)."""
    ri[k] = _pack_vector(chunk_i, chunk_v, r0, nr, 0, ri, row, rv, rv0)
    ri[k + 1] = _pack_vector(chunk_i, chunk_v, b0, nb, n_q, ri, dy, rv, bv0)


@njit(nogil=True, cache=True)
def _records(el_i, el_f, ts_i, ts_f, chunk_i, chunk_v, n_q, n):
    """``(er_i, er_f, tr_i, tr_f)``, the records of the elements and tire sets (layouts at
    `ER_WIDTH_I`, `TR_WIDTH_I`) from the packed tables; ``n`` samples per road track."""
    n_el = el_i.shape[0]
    n_ts = ts_i.shape[0]
    er_i = np.zeros(max(n_el, 1) * ER_WIDTH_I, dtype=np.int64)
    er_f = np.zeros(max(n_el, 1) * ER_WIDTH_F)
    tr_i = np.zeros(max(n_ts, 1) * TR_WIDTH_I, dtype=np.int64)
    tr_f = np.zeros(max(n_ts, 1) * TR_WIDTH_F)
    for e in range(n_el):
        bi = ER_WIDTH_I * e
        bf = ER_WIDTH_F * e
        for m in range(EL_WIDTH_F):
            er_f[bf + m] = el_f[e, m]
        er_i[bi + ER_LAW] = el_i[e, EL_LAW]
        if el_i[e, EL_LAW] == LAW_AIR:
            # (n choose k), k = 1 .. POLY_TERMS, of the air spring's polytropic index.
            c = 1.0
            for k in range(POLY_TERMS):
                c *= (el_f[e, 4] - k) / (k + 1)
                er_f[bf + ER_SERIES + k] = c
        er_i[bi + ER_GAS] = el_i[e, EL_GAS]
        _pack_pair(chunk_i, chunk_v, el_i[e, EL_R0], el_i[e, EL_NR], el_i[e, EL_B0],
                   el_i[e, EL_NB], n_q, er_i, bi + ER_RK, bi + ER_ROW, bi + ER_DY, er_f,
                   bf + ER_RV, bf + ER_BV)
    for s in range(n_ts):
        bi = TR_WIDTH_I * s
        bf = TR_WIDTH_F * s
        for m in range(TS_WIDTH_F):
            tr_f[bf + m] = ts_f[s, m]
        tr_i[bi + TR_AXLE] = ts_i[s, TS_AXLE]
        tr_i[bi + TR_ROAD] = ts_i[s, TS_TRACK] * n
        tr_i[bi + TR_AUX] = 2 * ts_i[s, TS_TRACK] * n
        _pack_pair(chunk_i, chunk_v, ts_i[s, TS_R0], ts_i[s, TS_NR], ts_i[s, TS_B0],
                   ts_i[s, TS_NB], n_q, tr_i, bi + TR_RK, bi + TR_ROW, bi + TR_DY, tr_f,
                   bf + TR_RV, bf + TR_BV)
    return er_i, er_f, tr_i, tr_f


@njit(nogil=True, cache=True, inline="always")
def _record_dots(ri, rv, kind, ci, cv, y, n_q):
    """(row . q, row . q') of a record's row of kind `kind` (indices ``ri``, values ``rv``):
    the sums of `_row_dots`, in the same order."""
    if kind == K_ONE:
        j = ri[0]
        return rv[0] * y[j], rv[0] * y[n_q + j]
    if kind == K_CHUNKED:
        return _row_dots(ci, cv, ri[0], ri[1], y, n_q)
    s = 0.0
    sd = 0.0
    for m in range(CHUNK):
        j = ri[m]
        s += rv[m] * y[j]
        sd += rv[m] * y[n_q + j]
    if kind == K_CHUNK2:
        for m in range(CHUNK, 2 * CHUNK):
            j = ri[m]
            s += rv[m] * y[j]
            sd += rv[m] * y[n_q + j]
    return s, sd


@njit(nogil=True, cache=True, inline="always")
def _record_scatter(di, bv, kind, ci, cv, f, dy, n_q):
    """dy[slot] += value * f over a record's B vector of kind `kind` (slots ``di``, values
    ``bv``), as `_scatter`."""
    if kind == K_ONE:
        dy[di[0]] += bv[0] * f
    elif kind == K_CHUNKED:
        _scatter(ci, cv, di[0], di[1], f, dy, n_q)
    else:
        for m in range(CHUNK):
            dy[di[m]] += bv[m] * f
        if kind == K_CHUNK2:
            for m in range(CHUNK, 2 * CHUNK):
                dy[di[m]] += bv[m] * f


@njit(nogil=True, cache=True, inline="always")
def _mix_sum(msp, mjp, mvp, dy, n_q, i):
    """Signal `i` of the stream: its mix row's nonzero entries (positions ``msp[i]`` ..
    ``msp[i + 1]`` of the lists ``mjp``, ``mvp``) times the accelerations ``dy[n_q + j]``."""
    x = 0.0
    for m in range(msp[i], msp[i + 1]):
        x += mvp[m] * dy[n_q + mjp[m]]
    return x


@njit(nogil=True, cache=True)
def _mix_head(mix_s, mix_j, mix_v, i, n_signal):
    """Signal `i`'s first mix entry and the rest of its row (`_mix_sum`'s lists): (column,
    weight, first and end position of the rest); (0, 0.0, 0, 0) for a row without entries
    and for the idle partner of an odd last signal (`_mix_head_sum` then gives 0)."""
    if i >= n_signal or mix_s[i + 1] == mix_s[i]:
        return 0, 0.0, 0, 0
    m = mix_s[i]
    return mix_j[m], mix_v[m], m + 1, mix_s[i + 1]


@njit(nogil=True, cache=True, inline="always")
def _mix_head_sum(j, v, m0, m1, mjp, mvp, dy, n_q):
    """`_mix_sum` of a signal from its `_mix_head`: the same sum in the same order (0 + v q''_j
    first, as the loop's first term; 0 x q''_0 = 0 for a row without entries, the
    accelerations being finite where the stream is fed)."""
    x = 0.0 + v * dy[n_q + j]
    for m in range(m0, m1):
        x += mvp[m] * dy[n_q + mjp[m]]
    return x


#: Largest relative change of an air spring's compression ratio from the step's start for
#: which `polytropic_power` uses its series (beyond it, the power function itself).
POLY_SERIES_MAX = 1.0 / 64.0


@njit(nogil=True, cache=True, inline="always")
def polytropic_power(x, n, c, anc, stage):
    """x**n of an air spring's polytropic law (docs/model.md section 10.3), x = mu V0 / V.

    At RK4 stage 0 it is the power function itself, and ``anc`` (a `data_pointer` to three
    slots of this spring) keeps x, x**n and 1/x. At stages 1-3 the state is at most one step
    from there, so x = x0 (1 + e) with e small, and x**n = x0**n (1 + e)**n is taken from
    the binomial series to e**8 (``c``: its coefficients, `ER_SERIES`): for
    |e| < `POLY_SERIES_MAX` and 1 <= n <= 1.4 (the range the vehicle file accepts) its
    remainder is below 1.4e-19 relative, so the value is the power function's to rounding
    (tests/test_kernel.py), at a fraction of its cost: the power function was a sixth of
    the five-axle vehicle's step (three springs, four stages).
    """
    if stage == 0:
        xn = x ** n
        anc[0] = x
        anc[1] = xn
        anc[2] = 1.0 / x
        return xn
    # x - x0 is exact (Sterbenz) for x within a factor 2 of x0, so e carries one rounding.
    e = (x - anc[0]) * anc[2]
    if abs(e) >= POLY_SERIES_MAX:
        return x ** n
    e2 = e * e
    e4 = e2 * e2
    s = (e * ((c[0] + c[1] * e) + (c[2] + c[3] * e) * e2)
         + e4 * e * ((c[4] + c[5] * e) + (c[6] + c[7] * e) * e2))
    return anc[1] + anc[1] * s


@njit(nogil=True, cache=True, inline="always")
def _rhs(y, dy, n_q, n_y, n_el, ei, ef, n_pipe, pi, pf, pres, n_ts, ti, tf, ci, cv,
         road, n, dx, aux, speed_ms, x_last, u_ax, dr_ax, tire_model, force, sin_a, defl,
         centre, stage):
    """Time derivative of the state (docs/model.md section 10.5): dy = [q', q'', mu'].

    Every array is a `data_pointer`; ``ei``, ``ef`` are the element records and ``ti``, ``tf``
    the tire-set records (`ER_WIDTH_I`, `TR_WIDTH_I`). Each element adds B_e F_e (B_e = -M^-1
    row_e) with F_e its law of the compression d = row . q and its rate; each pipe moves gas
    between two air springs; each tire set adds B_t (F_t - P + U) (B_t = M^-1 row_t) with F_t
    the foot-print (docs/model.md section 3) or point-contact force at its wheel centre, U the
    axle's unbalance force (and, in 3-D, its wheel's couple as equal and opposite forces of
    the two sides, `excitations.pack_wheel_excitations`); the set reads its road track (row
    ``ts_i[s, TS_TRACK]`` of the stacked road, n samples each). The tire forces, contact
    half-angle sines, element compressions and wheel-centre heights are left in ``force``,
    ``sin_a``, ``defl`` and ``centre``; ``pres`` holds four slots per element (the air
    spring's pressure, then `polytropic_power`'s), ``stage`` is the RK4 stage (0-3).

    It takes 30 arguments, the most a call can pass one by one: beyond, Python passes them as
    a tuple, and numba cannot inline such a call.
    """
    for i in range(n_q):
        dy[i] = y[n_q + i]
        dy[n_q + i] = 0.0
    for i in range(2 * n_q, n_y):
        dy[i] = 0.0
    for e in range(n_el):
        b = ER_WIDTH_I * e
        p = ER_WIDTH_F * e
        d, dd = _record_dots(pointer_offset(ei, b + ER_ROW), pointer_offset(ef, p + ER_RV),
                             ei[b + ER_RK], ci, cv, y, n_q)
        defl[e] = d
        law = ei[b + ER_LAW]
        f = ef[p] * d + ef[p + 1] * dd
        if law == LAW_LINEAR:
            pass
        elif law == LAW_PROGRESSIVE:
            f += ef[p + 2] * d * d * d
        elif law == LAW_LEAF:
            f += ef[p + 2] * math.tanh(dd * ef[p + 3])
        elif law == LAW_AIR:
            area = ef[p + 2]
            v0 = ef[p + 3]
            g = ei[b + ER_GAS]
            mu = 1.0 if g < 0 else y[g]
            pr = ef[p + 5] * polytropic_power(mu * v0 / (v0 - area * d), ef[p + 4],
                                              pointer_offset(ef, p + ER_SERIES),
                                              pointer_offset(pres, 4 * e + 1), stage)
            pres[4 * e] = pr
            f += area * (pr - ef[p + 6]) - ef[p + 7]
        _record_scatter(pointer_offset(ei, b + ER_DY), pointer_offset(ef, p + ER_BV),
                        ei[b + ER_BK], ci, cv, f, dy, n_q)
    for j in range(n_pipe):
        ea = pi[2 * j]
        eb = pi[2 * j + 1]
        dp = pres[4 * ea] - pres[4 * eb]
        dy[ei[ER_WIDTH_I * ea + ER_GAS]] -= pf[2 * j] * dp
        dy[ei[ER_WIDTH_I * eb + ER_GAS]] += pf[2 * j + 1] * dp
    for s in range(n_ts):
        b = TR_WIDTH_I * s
        p = TR_WIDTH_F * s
        zw, vw = _record_dots(pointer_offset(ti, b + TR_ROW), pointer_offset(tf, p + TR_RV),
                              ti[b + TR_RK], ci, cv, y, n_q)
        axle = ti[b + TR_AXLE]
        rz = pointer_offset(road, ti[b + TR_ROAD])
        ra = pointer_offset(aux, ti[b + TR_AUX])
        r = tf[p + TS_R]
        xc = x_last + tf[p + TS_X]
        # Wheel-centre height over the road datum: the out-of-round tire reaches dr further down.
        zc = r - tf[p + TS_DS] + zw - dr_ax[axle]
        centre[s] = zc
        if tire_model == TIRE_FOOTPRINT:
            ft, sa = footprint_force(rz, n, dx, ra, xc, zc, r, tf[p + TS_INV2R],
                                     tf[p + TS_INV06R], tf[p + TS_KR], tf[p + TS_C], speed_ms,
                                     vw)
        else:
            ft = point_force(rz, dx, xc, zc, r, tf[p + TS_K], tf[p + TS_C], speed_ms, vw)
            sa = 0.0
        force[s] = ft
        sin_a[s] = sa
        fd = ft - tf[p + TS_P] + u_ax[axle]
        _record_scatter(pointer_offset(ti, b + TR_DY), pointer_offset(tf, p + TR_BV),
                        ti[b + TR_BK], ci, cv, fd, dy, n_q)


@njit(nogil=True, cache=True, inline="always")
def _rotate(cw, sw, ch, sh, out_c, out_s, n_ax):
    """(cos, sin) of every axle's wheel angle advanced by its exact half-step rotation."""
    for k in range(n_ax):
        c = cw[k]
        s = sw[k]
        out_c[k] = c * ch[k] - s * sh[k]
        out_s[k] = s * ch[k] + c * sh[k]


@njit(nogil=True, cache=True, fastmath={"contract"}, error_model="numpy")
def integrate(road_z, dx, aux, n_q, el_i, el_f, ts_i, ts_f, pipes_i, pipes_f, chunk_i,
              chunk_v, ax_f, speed_ms, x0, dt, n_steps, record_every, tire_model, y_init,
              lim_force, lim_defl, groups, acc, lay, coef, mix, window_start):
    """Fixed-step classical RK4 of any vehicle on its tires (docs/model.md sections 2-7, 10;
    in 3-D, with roll and a road track per tire set, section 11).

    Implements q'' = sum_e B_e F_e + sum_t B_t (F_t - P_t + U_t) (the dynamic forces of every
    element and tire set; thesis (2.25)-(2.28) for the two-axle truck), the adaptive foot-print
    tire (2.1)-(2.24) or the point-contact tire (2.2.1), the unbalance force (2.29)-(2.31) and
    the elliptical run-out (2.32)-(2.39) of every axle at its own wheel rate omega_k = V / R_k,
    integrated with classical RK4 (docs/model.md section 6), and streams the measures of
    section 7 at every step.

    Each axle's (cos, sin)(omega_k t) advance by exact half-step rotations (re-evaluated every
    `_RESYNC_STEPS` steps), stages 2 and 3 share the mid-step excitations, and the end-of-step
    excitations are the next step's start; floating-point contraction is the only fast-math
    licence, so results are deterministic on a given machine. Divisions follow numpy's error
    model (no zero-divisor test on the critical path): a zero divisor gives inf or NaN, which
    the finiteness bound stops on.

    At every step k (t = k dt) the first-stage evaluation gives the forces and accelerations.
    They are checked against the physical bounds, fed to the stream (`measures.stream`: force
    channel j < n_sets is tire set j, then one channel per axle group with the summed force of
    its sets ``groups[g] = (first set, number of sets)``; signal channel i is
    sum_j mix[i, j] q''_j) and, every `record_every` steps, recorded.

    Parameters
    ----------
    road_z, dx, aux
        Prepared road, spacing and `contact.road_tables` for the largest wheel radius: one
        track (n,) and (n, 2), or the tracks stacked, (n_tracks, n) and (n_tracks, n, 2), C
        order, tire set s on row ``ts_i[s, TS_TRACK]`` (docs/model.md section 11).
    n_q : int
        Number of generalised coordinates.
    el_i ... chunk_v
        `assembly.KernelTables.arrays` (column layouts above).
    ax_f : ndarray
        `excitations.pack_axle_excitations` (n_axles, 8), or in 3-D
        `excitations.pack_wheel_excitations` (n_sets, 8).
    speed_ms, x0, dt, n_steps
        Speed, last axle's wheel-centre position at t = 0, step, number of steps.
    record_every : int
        Record every this many steps; 0: record nothing.
    tire_model : int
        `TIRE_FOOTPRINT` or `TIRE_POINT`.
    y_init : ndarray
        Initial state [q, q', gas-mass ratios], relative to static equilibrium (gas ratios 1).
    lim_force, lim_defl : ndarray
        Largest tire-set force (N) and largest element compression from static equilibrium
        (m) before the run stops.
    groups : ndarray
        int64 (n_groups, 2), see above.
    acc, lay, coef : ndarray
        Fresh stream accumulator and the stream layout's ``lay`` and ``coef``.
    mix : ndarray
        (n_signal, n_q) weights of the accelerations in each signal channel.
    window_start : int
        First step of the metric window.

    Returns
    -------
    rec : ndarray
        (channels, n_records), rows as `channel_layout` (records after a stop are NaN).
    status : int
        `STATUS_OK` or the reason the run stopped.
    step : int
        The step at which it stopped (n_steps when it ran to the end).
    index : int
        The tire set (force, road) or element (deflection) of a bound that was passed, else -1.
    value : float
        The value that passed the bound, else 0.
    """
    n_y = y_init.shape[0]
    n_el = el_i.shape[0]
    n_ts = ts_i.shape[0]
    n_pipe = pipes_i.shape[0]
    n_ax = ax_f.shape[0]
    n_grp = groups.shape[0]
    n_signal = lay[LAY_N_SIGNAL]
    n_force = lay[LAY_N_FORCE]
    # A point tire has no patch (its length is 0): its stream skips it.
    patch = tire_model == TIRE_FOOTPRINT
    n_rec = n_steps // record_every + 1 if record_every > 0 else 0
    a0 = 1 + 2 * n_ts
    s0 = a0 + n_q
    w0 = s0 + n_y
    # Channel-major, so that each channel is a contiguous array for the caller without a copy.
    rec = np.empty((w0 + n_signal, n_rec))
    y = y_init.copy()
    yt = np.empty(n_y)
    # Past the state, the sinks of the B vectors' padding entries (`assembly.kernel_tables`).
    dy = np.zeros(n_y + chunk_i.size)
    ysum = np.empty(n_y)
    force = np.empty(max(n_ts, 1))
    centre = np.empty(max(n_ts, 1))
    sin_a = np.empty(max(n_ts, 1))
    defl = np.zeros(max(n_el, 1))
    # Per element: the air spring's pressure, then `polytropic_power`'s three slots.
    pres = np.zeros(4 * max(n_el, 1))
    cw = np.ones(n_ax)
    sw = np.zeros(n_ax)
    cwm = np.ones(n_ax)
    swm = np.zeros(n_ax)
    ch = np.empty(n_ax)
    sh = np.empty(n_ax)
    u0 = np.zeros(n_ax)
    dr0 = np.zeros(n_ax)
    um = np.zeros(n_ax)
    drm = np.zeros(n_ax)
    for k in range(n_ax):
        om = ax_f[k, AX_OMEGA]
        ch[k] = math.cos(0.5 * om * dt)
        sh[k] = math.sin(0.5 * om * dt)

    er_i, er_f, tr_i, tr_f = _records(el_i, el_f, ts_i, ts_f, chunk_i, chunk_v, n_q,
                                      road_z.shape[-1])

    zp = data_pointer(road_z)
    ap = data_pointer(aux)
    erip = data_pointer(er_i)
    erfp = data_pointer(er_f)
    trip = data_pointer(tr_i)
    trfp = data_pointer(tr_f)
    pip = data_pointer(pipes_i)
    pfp = data_pointer(pipes_f)
    cip = data_pointer(chunk_i)
    cvp = data_pointer(chunk_v)
    axp = data_pointer(ax_f)
    yp = data_pointer(y)
    ytp = data_pointer(yt)
    dyp = data_pointer(dy)
    fp = data_pointer(force)
    zcp = data_pointer(centre)
    sp = data_pointer(sin_a)
    dfp = data_pointer(defl)
    prp = data_pointer(pres)
    cwp = data_pointer(cw)
    swp = data_pointer(sw)
    cwmp = data_pointer(cwm)
    swmp = data_pointer(swm)
    chp = data_pointer(ch)
    shp = data_pointer(sh)
    u0p = data_pointer(u0)
    dr0p = data_pointer(dr0)
    ump = data_pointer(um)
    drmp = data_pointer(drm)
    sa = data_pointer(acc)
    sl = data_pointer(lay)
    sc = data_pointer(coef)
    sm = data_pointer(mix)
    # The nonzero entries of each signal's mix row (most have one or two), in column order:
    # the sums skip exact zeros (which add nothing), and the specialised kernels read the
    # same list (`model.specialise`).
    mix_j = np.empty(max(n_signal * n_q, 1), dtype=np.int64)
    mix_v = np.empty(max(n_signal * n_q, 1))
    mix_s = np.zeros(n_signal + 1, dtype=np.int64)
    n_mix = 0
    for i in range(n_signal):
        mix_s[i] = n_mix
        for j in range(n_q):
            if sm[n_q * i + j] != 0.0:
                mix_j[n_mix] = j
                mix_v[n_mix] = sm[n_q * i + j]
                n_mix += 1
    mix_s[n_signal] = n_mix
    # Signal pair 0, the body's bounce and pitch of every vehicle (`simulate.stream_setup`):
    # its layout entries and its rows' first mix entries, read once here. Read at every step
    # through ``lay`` and the lists, they cost the stream half of its 4 % of a step (foot-print
    # tires); the specialised kernels have them as constants. Further pairs are read in the
    # loop.
    c0_pair, s0_pair, stages_pair, b_pair = (pair_entries(lay, 0) if n_signal > 0
                                             else (0, 0, 0, 0))
    ja, va, ta0, ta1 = _mix_head(mix_s, mix_j, mix_v, 0, n_signal)
    jb, vb, tb0, tb1 = _mix_head(mix_s, mix_j, mix_v, 1, n_signal)
    mjp = data_pointer(mix_j)
    mvp = data_pointer(mix_v)
    msp = data_pointer(mix_s)
    lfp = data_pointer(lim_force)
    ldp = data_pointer(lim_defl)
    gp = data_pointer(groups)
    n = road_z.shape[-1]
    inv_dx = 1.0 / dx
    half = 0.5 * dt
    sixth = dt / 6.0

    status = STATUS_OK
    index = -1
    value = 0.0
    step = 0
    i_rec = 0
    to_record = 0
    recorded_last = False
    to_resync = 0
    # The four RK4 stages share one call site of `_rhs` (stage = 0 .. 3), so that the
    # right-hand side is compiled once, not four times: a quarter of the code (it then fits
    # the instruction cache) and of the compile time.
    stage = 0
    src = yp
    u_s = u0p
    dr_s = dr0p
    t = 0.0
    x_r = x0
    x_s = x0
    while True:
        if stage == 0:
            t = step * dt
            x_r = x0 + speed_ms * t
            x_s = x_r
            src = yp
            u_s = u0p
            dr_s = dr0p
            if to_resync == 0:
                to_resync = _RESYNC_STEPS
                for k in range(n_ax):
                    cw[k] = math.cos(ax_f[k, AX_OMEGA] * t)
                    sw[k] = math.sin(ax_f[k, AX_OMEGA] * t)
                axle_excitations(cwp, swp, axp, n_ax, u0p, dr0p)
                _rotate(cwp, swp, chp, shp, cwmp, swmp, n_ax)
                axle_excitations(cwmp, swmp, axp, n_ax, ump, drmp)
            to_resync -= 1
        _rhs(src, dyp, n_q, n_y, n_el, erip, erfp, n_pipe, pip, pfp, prp, n_ts, trip, trfp,
             cip, cvp, zp, n, dx, ap, speed_ms, x_s, u_s, dr_s, tire_model, fp, sp, dfp, zcp,
             stage)
        if stage == 1:
            for i in range(n_y):
                ysum[i] += 2.0 * dy[i]
                yt[i] = y[i] + half * dy[i]
            stage = 2
            continue
        if stage == 2:
            for i in range(n_y):
                ysum[i] += 2.0 * dy[i]
                yt[i] = y[i] + dt * dy[i]
            # The next step's mid-step excitations (stages 2 and 3 of this step are done
            # with these): computed a step ahead, so that their square roots and divisions
            # are off the critical path.
            _rotate(cwp, swp, chp, shp, cwmp, swmp, n_ax)
            axle_excitations(cwmp, swmp, axp, n_ax, ump, drmp)
            x_s = x0 + speed_ms * (step + 1) * dt
            u_s = u0p
            dr_s = dr0p
            stage = 3
            continue
        if stage == 3:
            for i in range(n_y):
                y[i] += sixth * (ysum[i] + dy[i])
            step += 1
            stage = 0
            continue

        # Stage 0: the forces and accelerations at t = step dt.
        # Physical bounds, once per step (docs/model.md section 6). The sum is non-finite if
        # any term is; deflections are measured from static equilibrium.
        total = 0.0
        for i in range(n_y):
            total += y[i] + dy[i]
        for s in range(n_ts):
            total += force[s]
        if not math.isfinite(total):
            status = STATUS_NONFINITE
        if status == STATUS_OK:
            for s in range(n_ts):
                if force[s] > lfp[s]:
                    status = STATUS_TIRE_FORCE
                    index = s
                    value = force[s]
                    break
        if status == STATUS_OK:
            for e in range(n_el):
                if abs(defl[e]) > ldp[e]:
                    status = STATUS_SUSPENSION
                    index = e
                    value = defl[e]
                    break
        if status == STATUS_OK:
            # Wheel centre against the highest road point of a window one sample wider than
            # its shadow (`contact.road_tables`), so that a road point that will rise above the
            # centre is seen at least a step before the contact search meets it (while the
            # wheel moves less than a road spacing per step).
            # The wheel-centre heights are stage 0's, left by `_rhs`.
            for s in range(n_ts):
                h = (zcp[s] - ap[trip[TR_WIDTH_I * s + TR_AUX]
                                 + 2 * int((x_r + trfp[TR_WIDTH_F * s + TS_X]) * inv_dx)])
                if h < 0.0:
                    status = STATUS_ROAD_ABOVE_CENTRE
                    index = s
                    value = -h
                    break
        if status != STATUS_OK:
            if n_rec > 0:
                rec[:, i_rec:] = np.nan
            break

        recording = False
        if n_rec > 0:
            if to_record == 0:
                recording = True
                to_record = record_every
            to_record -= 1
        # Signals two by two (`stream_signal_pair`); an odd last one's partner gets 0.
        # The weighted values are the previous step's; pair 0 is read before the loop.
        if n_signal > 0:
            xa = _mix_head_sum(ja, va, ta0, ta1, mjp, mvp, dy, n_q)
            xb = _mix_head_sum(jb, vb, tb0, tb1, mjp, mvp, dy, n_q)
            if stages_pair == 2:
                # A weighted pair's stages (the ISO 2631-1 filters have three or four sections
                # at any rate): the count as a constant, the filter's loop unrolled.
                wa, wb = stream_signal_pair_at(sa, sc, c0_pair, s0_pair, 2, b_pair, xa, xb,
                                               step, window_start)
            else:
                wa, wb = stream_signal_pair_at(sa, sc, c0_pair, s0_pair, stages_pair, b_pair,
                                               xa, xb, step, window_start)
            if recorded_last:
                put_weighted_pair(rec, w0, i_rec - 1, 0, n_signal, wa, wb)
        for p in range(1, n_pairs(n_signal)):
            i = 2 * p
            xa = _mix_sum(msp, mjp, mvp, dy, n_q, i)
            xb = _mix_sum(msp, mjp, mvp, dy, n_q, i + 1) if i + 1 < n_signal else 0.0
            wa, wb = stream_signal_pair(sa, sl, sc, p, xa, xb, step, window_start)
            if recorded_last:
                put_weighted_pair(rec, w0, i_rec - 1, p, n_signal, wa, wb)
        if n_force > 0:
            for s in range(n_ts):
                stream_force(sa, sl, s, force[s], step, window_start)
                if patch:
                    stream_patch(sa, sl, s, 2.0 * trfp[TR_WIDTH_F * s + TS_R] * sin_a[s],
                                 step, window_start)
            for g in range(n_grp):
                fg = 0.0
                for s in range(gp[2 * g], gp[2 * g] + gp[2 * g + 1]):
                    fg += force[s]
                stream_force(sa, sl, n_ts + g, fg, step, window_start)
                if patch:
                    # The patch of a summed channel: the mean of its sets' (2 R sin(alpha)).
                    pg = 0.0
                    for s in range(gp[2 * g], gp[2 * g] + gp[2 * g + 1]):
                        pg += trfp[TR_WIDTH_F * s + TS_R] * sin_a[s]
                    stream_patch(sa, sl, n_ts + g, 2.0 * pg / gp[2 * g + 1], step,
                                 window_start)
        stream_count(sa, sl, step, window_start)
        if recording:
            rec[0, i_rec] = t
            for s in range(n_ts):
                rec[1 + s, i_rec] = force[s]
                rec[1 + n_ts + s, i_rec] = sin_a[s]
            for i in range(n_q):
                rec[a0 + i, i_rec] = dy[n_q + i]
            for i in range(n_y):
                rec[s0 + i, i_rec] = y[i]
            i_rec += 1
        recorded_last = recording
        if step == n_steps:
            break

        # The mid-step excitations (shared by stages 2 and 3) are ready: computed at the
        # previous step's third stage or at a resync. The end-of-step ones (stage 4, and the
        # next step's start) are computed now, three stages before they are needed.
        _rotate(cwmp, swmp, chp, shp, cwp, swp, n_ax)
        axle_excitations(cwp, swp, axp, n_ax, u0p, dr0p)
        x_s = x_r + speed_ms * half
        src = ytp
        u_s = ump
        dr_s = drmp
        for i in range(n_y):
            ysum[i] = dy[i]
            yt[i] = y[i] + half * dy[i]
        stage = 1
    # The scratch arrays are used only through their pointers in the loop; without this numba
    # would free them right after taking the pointers (`keep_alive`).
    keep_alive((y, yt, dy, ysum, force, centre, sin_a, defl, pres, cw, sw, cwm, swm, ch, sh,
                u0, dr0, um, drm, er_i, er_f, tr_i, tr_f, mix_j, mix_v, mix_s))
    # A finished run streamed steps 0 .. n_steps; a stopped one those before its last step.
    n_streamed = step + 1 if status == STATUS_OK else step
    for p in range(n_pairs(n_signal)):
        wa, wb = stream_flush_pair(sa, sl, sc, p, n_streamed, window_start)
        if recorded_last:
            put_weighted_pair(rec, w0, i_rec - 1, p, n_signal, wa, wb)
    stream_close(sa, sl, n_streamed, window_start)
    return rec, status, step, index, value


#: `integrate`'s arguments by name, in their order: ``ARGS.index("acc")`` is where a built
#: call (`simulate.KernelCall.args`) holds its accumulator, for the callers that read or
#: replace one argument of it (`model.specialise`, benchmarks, tests) without counting.
ARGS = tuple(inspect.signature(integrate.py_func).parameters)


def named_args(args: tuple) -> dict:
    """A built call's arguments (`simulate.KernelCall.args`) by their names in `ARGS`."""
    return dict(zip(ARGS, args, strict=True))

# Before any cached function of this folder is loaded (core/jitcache.py says why).
refresh_cache_of(integrate)
