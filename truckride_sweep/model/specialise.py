"""The kernel specialised to one vehicle structure (docs/model.md section 10.5.1).

`kernel.integrate` serves every vehicle: its right-hand side walks the element and tire-set
records, dispatching on each element's law and each sparse vector's kind, and keeps the
state in memory. For one vehicle structure (the laws, the sparsity of every row and B
vector, the gas states and pipes, the tire model) all of that is known before the run. This
module writes the right-hand side of that structure as straight-line Python (every index a
constant, the state and the accelerations in local variables, exact-zero entries left out),
puts it beside a copy of `kernel.integrate`'s own source whose structural sizes are
constants, and compiles the pair with numba, cached on disk per structure.

The parameters (every stiffness, damping, mass-matrix entry, tire constant) stay data, read
from the same records as in the general kernel: a sweep over any vehicle field reuses one
compiled kernel as long as the structure is the same. The floating-point operations are the
general kernel's, in the same order (a term left out is an exact zero, which adds nothing):
the specialised kernel gives the general kernel's results bit for bit, which
tests/test_specialise.py checks on ten structures that cover every law, group type, tire
model and plane.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import textwrap
from functools import lru_cache
from pathlib import Path

import numba
import numpy as np
from filelock import FileLock

from truckride_sweep.core.atomic import atomic_write
from truckride_sweep.core.errors import InputError
from truckride_sweep.core.jitcache import sources_stamp
from truckride_sweep.model import kernel
from truckride_sweep.model.assembly import kernel_tables_of

#: Environment variable naming the folder of the generated kernels (default: the user's
#: cache folder, ``~/.cache/truckride-sweep/kernels``).
CACHE_ENV = "TRUCKRIDE_KERNEL_CACHE"
#: The kernels `simulate` can run (its ``kernel_variant``).
KERNEL_VARIANTS = ("general", "specialised")
#: Up to this many tire sets the foot-print contact search is inlined once per set (the
#: searches of the sets then overlap: 7-12 % faster per step than calling it, at 13 s of
#: compiling for two sets, 30 s for four, 40 s for five); beyond (a five-axle vehicle in 3-D),
#: each set calls one compiled copy, which bounds the compile time near 7 s.
INLINE_MAX_SETS = 5
#: Bump when the generator's output changes for the same structure.
_GENERATOR_VERSION = 2


def kernel_cache_dir() -> Path:
    """Folder of the generated kernel modules (`CACHE_ENV`, else the user's cache)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "truckride-sweep" / "kernels"


def _vector(chunk_i: np.ndarray, chunk_v: np.ndarray, c0: int, nc: int,
            offset: int) -> tuple:
    """``(one, (index, position of its value), ...)`` of a sparse vector: ``one`` if it is of
    the general kernel's kind `kernel.K_ONE` (its one product is not added to a zero), then
    every entry whose value is not an exact zero, in the order the general kernel sums them;
    a position p < 0 means ``chunk_v.flat[-1 - p]`` (a long vector read through the chunk
    tables), else the slot of the record's value (relative to the vector's first value)."""
    kind = kernel.vector_kind(chunk_v, int(c0), int(nc))
    kind_one = kind == kernel.K_ONE
    out: list = [kind_one]
    for c in range(nc):
        for m in range(kernel.CHUNK):
            if kind_one and m > 0:
                break
            v = chunk_v[c0 + c, m]
            if v == 0.0:
                continue
            pos = (-1 - (kernel.CHUNK * (c0 + c) + m) if kind == kernel.K_CHUNKED
                   else kernel.CHUNK * c + m)
            out.append((offset + int(chunk_i[c0 + c, m]), pos))
    return tuple(out)


def structure_of(arrays: tuple[np.ndarray, ...], n_q: int, n_y: int, n_ax: int,
                 tire_model: int) -> tuple:
    """The structure of a kernel call: everything the generated code fixes (the last entry:
    whether the contact search is inlined per tire set, `INLINE_MAX_SETS`).

    `arrays` are `assembly.KernelTables.arrays` (el_i, el_f, ts_i, ts_f, pipes_i, pipes_f,
    chunk_i, chunk_v). Two calls with the same structure run the same compiled kernel.
    """
    el_i, _, ts_i, _, pipes_i, _, chunk_i, chunk_v = arrays
    elements = tuple(
        (int(r[kernel.EL_LAW]), int(r[kernel.EL_GAS]),
         _vector(chunk_i, chunk_v, r[kernel.EL_R0], r[kernel.EL_NR], 0),
         _vector(chunk_i, chunk_v, r[kernel.EL_B0], r[kernel.EL_NB], n_q))
        for r in el_i)
    sets = tuple(
        (int(r[kernel.TS_AXLE]), int(r[kernel.TS_TRACK]),
         _vector(chunk_i, chunk_v, r[kernel.TS_R0], r[kernel.TS_NR], 0),
         _vector(chunk_i, chunk_v, r[kernel.TS_B0], r[kernel.TS_NB], n_q))
        for r in ts_i)
    pipes = tuple((int(a), int(b)) for a, b in pipes_i)
    inline = len(sets) <= INLINE_MAX_SETS
    return (n_q, n_y, n_ax, int(tire_model), elements, sets, pipes, inline)


@lru_cache(maxsize=1)
def _code_stamp() -> str:
    """Hash of the generator's version and of every numba source of the package
    (`core.jitcache.sources_stamp`: this generator and the jitted functions the kernel
    inlines among them): a change to any of them gives new module names, so a stale compiled
    kernel is never loaded (numba's own cache checks only the generated file's time stamp)."""
    key = f"{_GENERATOR_VERSION}:{sources_stamp()}"
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _value(ref: str, pos: int, base: int) -> str:
    """Source of the value at `pos` of `_vector` for a record whose values start at `base`
    of the float record ``ref``."""
    if pos < 0:
        return f"cv[{-1 - pos}]"
    return f"{ref}[{base + pos}]"


def _dot_source(vector, ref: str, base: int, out: str, outd: str) -> list[str]:
    """Lines computing (row . q, row . q') into `out`, `outd`, summed as `kernel._record_dots`:
    a one-entry row is its product, any other a sum from zero in the same order (with
    floating-point contraction the first product is then rounded alone, and each later one
    fused into the sum, as there)."""
    one, entries = vector[0], vector[1:]
    if one and entries:
        (j, pos), = entries
        v = _value(ref, pos, base)
        return [f"{out} = {v} * q{j}", f"{outd} = {v} * v{j}"]
    lines = [f"{out} = 0.0", f"{outd} = 0.0"]
    for j, pos in entries:
        v = _value(ref, pos, base)
        lines += [f"{out} += {v} * q{j}", f"{outd} += {v} * v{j}"]
    return lines


def _scatter_source(vector, ref: str, base: int, f: str, n_q: int) -> list[str]:
    """Lines adding value * f into the accelerations (a{i}) or gas rates (g{i}) of the
    entries of a B vector (slots n_q + index of dy)."""
    lines = []
    for slot, pos in vector[1:]:
        lines.append(f"{_slot(slot, n_q)} += {_value(ref, pos, base)} * {f}")
    return lines


def _slot(slot: int, n_q: int) -> str:
    """Local variable of derivative slot `slot` (q'' entries a{i}, gas rates g{i})."""
    return f"a{slot - n_q}" if slot < 2 * n_q else f"g{slot}"


def rhs_source(structure: tuple) -> str:
    """Source of ``_rhs_s``, the right-hand side of one structure, with `kernel._rhs`'s
    signature (the structural arguments are ignored: they are constants here)."""
    n_q, n_y, n_ax, tire_model, elements, sets, pipes, inline = structure[:8]
    k = kernel
    search = "footprint_force" if inline else "footprint_force_call"
    used_q: set[int] = set()
    for e in elements:
        used_q.update(j for j, _ in e[2][1:])
    for s in sets:
        used_q.update(j for j, _ in s[2][1:])
    body = []
    for j in sorted(used_q):
        body += [f"q{j} = y[{j}]", f"v{j} = y[{n_q + j}]"]
    for i in range(n_q):
        body.append(f"dy[{i}] = y[{n_q + i}]")
    body += [f"a{i} = 0.0" for i in range(n_q)]
    body += [f"g{i} = 0.0" for i in range(2 * n_q, n_y)]
    for e, (law, gas, row, bvec) in enumerate(elements):
        p = k.ER_WIDTH_F * e
        body.append(f"# element {e}: law {law}")
        body += _dot_source(row, "ef", p + k.ER_RV, "d", "dd")
        body.append(f"defl[{e}] = d")
        body.append(f"f = ef[{p}] * d + ef[{p + 1}] * dd")
        if law == k.LAW_PROGRESSIVE:
            body.append(f"f += ef[{p + 2}] * d * d * d")
        elif law == k.LAW_LEAF:
            body.append(f"f += ef[{p + 2}] * math.tanh(dd * ef[{p + 3}])")
        elif law == k.LAW_AIR:
            mu = "1.0" if gas < 0 else f"y[{gas}]"
            body += [f"area = ef[{p + 2}]", f"vol = ef[{p + 3}]", f"mu = {mu}",
                     f"pr{e} = ef[{p + 5}] * polytropic_power(mu * vol / (vol - area * d), "
                     f"ef[{p + 4}], pointer_offset(ef, {p + k.ER_SERIES}), "
                     f"pointer_offset(pres, {4 * e + 1}), stage)",
                     f"f += area * (pr{e} - ef[{p + 6}]) - ef[{p + 7}]"]
        body += _scatter_source(bvec, "ef", p + k.ER_BV, "f", n_q)
    for j, (ea, eb) in enumerate(pipes):
        ga = elements[ea][1]
        gb = elements[eb][1]
        body += [f"dp = pr{ea} - pr{eb}", f"g{ga} -= pf[{2 * j}] * dp",
                 f"g{gb} += pf[{2 * j + 1}] * dp"]
    for s, (axle, track, row, bvec) in enumerate(sets):
        p = k.TR_WIDTH_F * s
        body.append(f"# tire set {s}: axle {axle}, track {track}")
        body += _dot_source(row, "tf", p + k.TR_RV, "zw", "vw")
        body += [f"rz = pointer_offset(road, {track} * n)",
                 f"r = tf[{p + k.TS_R}]",
                 f"xc = x_last + tf[{p + k.TS_X}]",
                 f"zc = r - tf[{p + k.TS_DS}] + zw - dr_ax[{axle}]",
                 f"centre[{s}] = zc"]
        if tire_model == k.TIRE_FOOTPRINT:
            body += [f"ra = pointer_offset(aux, {2 * track} * n)",
                     f"ft, sa = {search}(rz, n, dx, ra, xc, zc, r, tf[{p + k.TS_INV2R}], "
                     f"tf[{p + k.TS_INV06R}], tf[{p + k.TS_KR}], tf[{p + k.TS_C}], speed_ms, "
                     "vw)"]
        else:
            body += [f"ft = point_force(rz, dx, xc, zc, r, tf[{p + k.TS_K}], "
                     f"tf[{p + k.TS_C}], speed_ms, vw)", "sa = 0.0"]
        body += [f"force[{s}] = ft", f"sin_a[{s}] = sa",
                 f"fd = ft - tf[{p + k.TS_P}] + u_ax[{axle}]"]
        body += _scatter_source(bvec, "tf", p + k.TR_BV, "fd", n_q)
    body += [f"dy[{n_q + i}] = a{i}" for i in range(n_q)]
    body += [f"dy[{i}] = g{i}" for i in range(2 * n_q, n_y)]
    sig = inspect.signature(kernel._rhs.py_func)
    head = f"def _rhs_s{sig}:"
    return "\n".join([head] + ["    " + line for line in body]) + "\n"


def stream_structure(args: tuple) -> tuple:
    """The stream part of a call's structure: the stream layout ``lay`` (channel counts,
    offsets and filter sections), the non-zero pattern of each signal's ``mix`` row and the
    force groups (`kernel.integrate`'s ``lay``, ``mix``, ``groups``)."""
    return _stream_of(kernel.named_args(args))


def _stream_of(a: dict) -> tuple:
    """`stream_structure` of a call's arguments by name (`kernel.named_args`)."""
    lay, mix, groups = a["lay"], a["mix"], a["groups"]
    # A sweep's jobs of one vehicle share their stream: the pattern is found once.
    return _stream_pattern(int(a["n_q"]), np.asarray(lay, dtype=np.int64).tobytes(),
                           np.asarray(mix, dtype=np.float64).tobytes(),
                           np.asarray(groups, dtype=np.int64).tobytes())


@lru_cache(maxsize=256)
def _stream_pattern(n_q: int, lay_b: bytes, mix_b: bytes, groups_b: bytes) -> tuple:
    """`stream_structure` of the arrays' contents."""
    lay = np.frombuffer(lay_b, dtype=np.int64)
    rows = np.frombuffer(mix_b, dtype=np.float64).reshape(int(lay[kernel.LAY_N_SIGNAL]), n_q)
    pattern = tuple(tuple(int(j) for j in np.flatnonzero(r)) for r in rows)
    return (tuple(int(v) for v in lay), pattern,
            tuple((int(a), int(b)) for a, b in np.frombuffer(groups_b, dtype=np.int64)
                  .reshape(-1, 2)))


#: The streaming block of `kernel.integrate` (its loops over the signal and force channels),
#: which the specialised kernel replaces by the same sums and calls per channel with constant
#: indices and the layout as a constant (`_stream_source`).
_STREAM_BLOCK_START = ("        # Signals two by two (`stream_signal_pair`); an odd last one's "
                       "partner gets 0.\n")
_STREAM_BLOCK_END = "        stream_count(sa, sl, step, window_start)\n"
#: What the general kernel reads of signal pair 0 before its time loop, for its streaming
#: block alone: left out of the specialised kernels, whose code is then their own as before.
_PAIR0_BLOCK_START = "    # Signal pair 0, the body's bounce and pitch"
_PAIR0_BLOCK_END = "    jb, vb, tb0, tb1 = _mix_head(mix_s, mix_j, mix_v, 1, n_signal)\n"


def _stream_source(structure: tuple) -> str:
    """The streaming block of one structure: `kernel.integrate`'s, channel by channel, the
    stream functions reading the layout ``LAY`` (a module constant) instead of ``lay``."""
    n_q, _, _, tire_model, _, sets, _, _, (lay, pattern, groups) = structure
    n_ts = len(sets)
    k = kernel
    n_signal = len(pattern)
    rows = [*pattern, ()]  # the idle partner of an odd last signal sums nothing
    first = np.cumsum([0, *(len(cols) for cols in rows)])  # row starts in the list ``mvp``
    out = []
    for p in range(k.n_pairs(n_signal)):
        for lane, i in (("xa", 2 * p), ("xb", 2 * p + 1)):
            out.append(f"{lane} = 0.0")
            out += [f"{lane} += mvp[{first[i] + m}] * dy[{n_q + j}]"
                    for m, j in enumerate(rows[i])]
        out += [f"wa, wb = stream_signal_pair(sa, LAY, sc, {p}, xa, xb, step, window_start)",
                "if recorded_last:",
                f"    put_weighted_pair(rec, w0, i_rec - 1, {p}, {n_signal}, wa, wb)"]
    patch = tire_model == k.TIRE_FOOTPRINT
    if lay[k.LAY_N_FORCE] > 0:
        for t in range(n_ts):
            out.append(f"stream_force(sa, LAY, {t}, force[{t}], step, window_start)")
            if patch:
                out.append(f"stream_patch(sa, LAY, {t}, 2.0 * trfp[{k.TR_WIDTH_F * t + k.TS_R}]"
                           f" * sin_a[{t}], step, window_start)")
        for g, (first_set, count) in enumerate(groups):
            out += ["fg = 0.0", "pg = 0.0"] if patch else ["fg = 0.0"]
            for t in range(first_set, first_set + count):
                out.append(f"fg += force[{t}]")
                if patch:
                    out.append(f"pg += trfp[{k.TR_WIDTH_F * t + k.TS_R}] * sin_a[{t}]")
            out.append(f"stream_force(sa, LAY, {n_ts + g}, fg, step, window_start)")
            if patch:
                out.append(f"stream_patch(sa, LAY, {n_ts + g}, 2.0 * pg / {count}, step, "
                           "window_start)")
    out.append("stream_count(sa, LAY, step, window_start)")
    return "".join(f"        {line}\n" for line in out)


def integrate_source(structure: tuple) -> str:
    """Source of ``integrate``: `kernel.integrate`'s own, calling ``_rhs_s`` and with the
    structural sizes as constants."""
    n_q, n_y, n_ax, _, elements, sets, pipes, _, _ = structure
    src = textwrap.dedent(inspect.getsource(kernel.integrate.py_func))
    src = src[src.index("def integrate("):]
    fixed = {
        "    n_y = y_init.shape[0]\n": f"    n_y = {n_y}\n    n_q = {n_q}\n",
        "    n_el = el_i.shape[0]\n": f"    n_el = {len(elements)}\n",
        "    n_ts = ts_i.shape[0]\n": f"    n_ts = {len(sets)}\n",
        "    n_pipe = pipes_i.shape[0]\n": f"    n_pipe = {len(pipes)}\n",
        "    n_ax = ax_f.shape[0]\n": f"    n_ax = {n_ax}\n",
        "        _rhs(src, ": "        _rhs_s(src, ",
        # read only by the streaming block, which is replaced
        "    n_force = lay[LAY_N_FORCE]\n": "",
        "    # A point tire has no patch (its length is 0): its stream skips it.\n"
        "    patch = tire_model == TIRE_FOOTPRINT\n": "",
    }
    blocks = ((_STREAM_BLOCK_START, _STREAM_BLOCK_END, _stream_source(structure)),
              (_PAIR0_BLOCK_START, _PAIR0_BLOCK_END, ""))
    for old in (*fixed, *(m for block in blocks for m in block[:2])):
        if src.count(old) != 1:
            raise RuntimeError(f"kernel.integrate's source changed: {old.strip()!r} is not "
                               "found once; update model/specialise.py")
    for old, new in fixed.items():
        src = src.replace(old, new)
    for start, end, new in blocks:
        a = src.index(start)
        b = src.index(end) + len(end)
        src = src[:a] + new + src[b:]
    return src


def module_source(structure: tuple) -> str:
    """The whole generated module of one structure."""
    names = sorted(n for n in kernel.integrate.py_func.__code__.co_names
                   if n in vars(kernel) and n != "_rhs")
    jit = 'njit(nogil=True, cache=True, fastmath={"contract"}, error_model="numpy")'
    return "\n".join([
        '"""Generated by truckride_sweep.model.specialise for one vehicle structure; do not',
        'edit (it is rewritten from the package sources)."""',
        "import math",
        "from numba import njit",
        "from truckride_sweep.model.contact import footprint_force, footprint_force_call, "
        "point_force",
        "from truckride_sweep.core.pointers import pointer_offset",
        f"from truckride_sweep.model.kernel import {', '.join(names + ['polytropic_power'])}",
        "",
        f"LAY = {structure[8][0]!r}",
        "",
        '@njit(nogil=True, cache=True, inline="always")',
        rhs_source(structure),
        "",
        f"@{jit}",
        integrate_source(structure),
    ])


def module_path(structure: tuple) -> Path:
    """Path of the generated module of a structure: named by a hash of the structure, of the
    sources it is made of and of numba's version, so that a stale module is never loaded."""
    key = _code_stamp() + numba.__version__ + repr(structure)
    name = f"truckride_kernel_{hashlib.sha256(key.encode()).hexdigest()[:20]}"
    return kernel_cache_dir() / f"{name}.py"


def _marker(vehicle_structure: tuple) -> Path:
    return module_path(vehicle_structure).with_suffix(".compiled")


def is_compiled(vehicle_structure: tuple) -> bool:
    """Whether a kernel of this vehicle structure (`structure_for`) was compiled on this
    machine before (`mark_compiled`): loading it from numba's cache then takes a fraction of
    a second (a run whose stream layout differs, a driver channel added, compiles its own)."""
    return _marker(vehicle_structure).is_file()


def mark_compiled(vehicle_structure: tuple) -> None:
    """Record that a kernel of this vehicle structure has been compiled and run here."""
    marker = _marker(vehicle_structure)
    if not marker.is_file():
        atomic_write(marker, lambda tmp: Path(tmp).write_text(f"{numba.__version__}\n"))


@lru_cache(maxsize=32)
def _load(structure: tuple):
    """Write (once) and import the generated module of a structure; its kernel."""
    src = module_source(structure)
    path = module_path(structure)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Rewriting an unchanged module would change its time stamp and make numba compile
        # it again: write it only when missing, one process at a time.
        with FileLock(str(path) + ".lock"):
            if not path.is_file() or path.read_text() != src:
                atomic_write(path, lambda tmp: Path(tmp).write_text(src))
    except OSError as exc:
        raise InputError(
            f"cannot write the specialised kernel into {path.parent} "
            f"({exc.strerror or exc}); set {CACHE_ENV} to a writable folder, or run the "
            "general kernel.") from None
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = mod
    spec.loader.exec_module(mod)
    return mod.integrate


def structure_of_call(args: tuple) -> tuple:
    """The whole structure of a `kernel.integrate` call: `structure_of` its vehicle tables
    and tire model, then its `stream_structure`."""
    a = kernel.named_args(args)
    tables = tuple(a[n] for n in ("el_i", "el_f", "ts_i", "ts_f", "pipes_i", "pipes_f",
                                  "chunk_i", "chunk_v"))
    return structure_of(tables, int(a["n_q"]), int(a["y_init"].shape[0]),
                        int(a["ax_f"].shape[0]), int(a["tire_model"])) + (_stream_of(a),)


def specialised_integrate(structure: tuple):
    """The compiled kernel of a whole structure (`structure_of_call`): a function with
    `kernel.integrate`'s signature and results, compiled on its first call, then loaded from
    the disk cache (`kernel_cache_dir`)."""
    return _load(structure)


@lru_cache(maxsize=64)
def structure_for(vehicle, tire_model: str) -> tuple:
    """The vehicle part of the structure of a vehicle's kernel calls with a tire model
    (``"footprint"`` or ``"point"``; `structure_of`), cached per vehicle: what a sweep groups
    its jobs by (`sweep.execute.assign_kernels`)."""
    tables = kernel_tables_of(vehicle)
    n_ax = tables.ts_i.shape[0] if vehicle.plane == "3d" else vehicle.n_axles
    return structure_of(tables.arrays(), tables.n_dof, tables.n_states, n_ax,
                        kernel.TIRE_MODELS[tire_model])


def integrate_of(vehicle, tire_model: str, variant: str, args: tuple):
    """The kernel for the `kernel.integrate` arguments `args` of a vehicle's run:
    `kernel.integrate` itself (``"general"``) or the one specialised to the call's structure
    (``"specialised"``). The structure is `structure_of_call(args)`, built here from the
    vehicle's cached part (`structure_for`) and the call's cached stream part
    (`stream_structure`), so that a sweep's jobs do not build it again each."""
    if variant == "general":
        return kernel.integrate
    return _load(structure_for(vehicle, tire_model) + (stream_structure(args),))
