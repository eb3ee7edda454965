"""Two- and four-lane float64 vectors for numba intrinsics: the LLVM pieces (load, store,
pack, unpack, fused multiply-add, maximum and minimum of ``<2 x double>`` and
``<4 x double>``) with which `measures.filters` and `measures.stream` advance two channels
with one instruction each (four lanes: two filter sections of each of the two channels) and
sum a force channel's buffered samples four at a time.

Why: numba's LLVM does not vectorise two channels advanced in lock step (they sit behind raw
pointers it cannot prove apart), so the time loop ran the ISO 2631 filters and the signal sums
one scalar at a time. Two lanes are SSE2 on x86-64 (NEON on arm64), present on every machine
numba supports; four lanes are one AVX instruction where the processor has AVX, and LLVM
splits them into two-lane halves where it has not (the same arithmetic, lane by lane). Used
only inside ``codegen`` functions of `numba.extending.intrinsic`.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types

__all__ = ["F64", "PAIR", "QUAD", "accepts", "data_address", "fma", "index_i64", "lane",
           "load_pair", "load_quad", "maxnum", "minnum", "pack", "pack_quad", "store_pair",
           "store_quad"]

F64 = ir.DoubleType()
#: The LLVM type of two float64 lanes.
PAIR = ir.VectorType(F64, 2)
#: The LLVM type of four float64 lanes.
QUAD = ir.VectorType(F64, 4)
_I32 = ir.IntType(32)
_I64 = ir.IntType(64)


def data_address(context, builder, ty, value):
    """The float64* of an intrinsic argument of numba type `ty`: a C-contiguous float64 array
    or a `core.pointers.data_pointer` of one; None for any other type (the intrinsic then
    refuses its arguments)."""
    if isinstance(ty, types.CPointer) and ty.dtype == types.float64:
        return value
    if isinstance(ty, types.Array) and ty.dtype == types.float64:
        return context.make_array(ty)(context, builder, value).data
    return None


def accepts(ty) -> bool:
    """Whether `data_address` takes an argument of numba type `ty`."""
    return (isinstance(ty, (types.CPointer, types.Array)) and ty.dtype == types.float64
            and (not isinstance(ty, types.Array) or ty.layout == "C"))


def _address(builder, base, index, k: int, vector=PAIR):
    at = builder.add(index, ir.Constant(_I64, k)) if k else index
    return builder.bitcast(builder.gep(base, [at]), vector.as_pointer())


def load_pair(builder, base, index, k: int = 0):
    """The two float64 at ``base[index + k]`` and ``base[index + k + 1]`` (index: i64)."""
    return builder.load(_address(builder, base, index, k), align=8)


def store_pair(builder, value, base, index, k: int = 0):
    """Store two lanes at ``base[index + k]``, ``base[index + k + 1]``."""
    builder.store(value, _address(builder, base, index, k), align=8)


def load_quad(builder, base, index, k: int = 0):
    """The four float64 at ``base[index + k]`` .. ``base[index + k + 3]`` (index: i64)."""
    return builder.load(_address(builder, base, index, k, QUAD), align=8)


def store_quad(builder, value, base, index, k: int = 0):
    """Store four lanes at ``base[index + k]`` .. ``base[index + k + 3]``."""
    builder.store(value, _address(builder, base, index, k, QUAD), align=8)


def _packed(builder, vector, scalars):
    v = ir.Constant(vector, ir.Undefined)
    for k, x in enumerate(scalars):
        v = builder.insert_element(v, x, ir.Constant(_I32, k))
    return v


def pack(builder, a, b):
    """The pair (a, b) of two float64 scalars."""
    return _packed(builder, PAIR, (a, b))


def pack_quad(builder, a, b, c, d):
    """The four lanes (a, b, c, d) of four float64 scalars."""
    return _packed(builder, QUAD, (a, b, c, d))


def lane(builder, v, k: int):
    """Lane `k` of a vector, a float64 scalar."""
    return builder.extract_element(v, ir.Constant(_I32, k))


def fma(builder, a, b, c):
    """a * b + c per lane of two or four lanes, rounded once (``llvm.fma``): the same on every
    machine, whatever the compiler's contraction of the surrounding code."""
    return builder.call(_intrinsic_of(builder, "fma", a.type, 3), [a, b, c])


def _intrinsic_of(builder, name: str, ty, n_args: int):
    suffix = f"v{ty.count}f64" if isinstance(ty, ir.VectorType) else "f64"
    return cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(ty, [ty] * n_args), f"llvm.{name}.{suffix}")


def maxnum(builder, a, b):
    """The larger of a and b per lane (``llvm.maxnum``; scalars too): one instruction on
    four lanes, where numba's ``max`` of two floats is a compare and a select per scalar."""
    return builder.call(_intrinsic_of(builder, "maxnum", a.type, 2), [a, b])


def minnum(builder, a, b):
    """The smaller of a and b per lane (``llvm.minnum``; scalars too)."""
    return builder.call(_intrinsic_of(builder, "minnum", a.type, 2), [a, b])


def index_i64(context, builder, value, ty):
    """An integer intrinsic argument as the i64 an address takes."""
    return context.cast(builder, value, ty, types.intp)
