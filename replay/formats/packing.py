"""Byte-level stores for the numba kernels that lay out message records (CDR payloads, MCAP
record heads): an integer written little endian at any byte offset of a uint8 array, and a whole
uint8 array copied in at an offset, each one machine store or one memcpy.

numba lowers a byte loop (`out[at + b] = (value >> 8 * b) & 0xFF`) or a slice assignment of
uint8 arrays to byte-by-byte code it cannot merge: ~6 ns a float64 field and ~0.5 ns a byte of a
template, which made a compiled encoder slower than NumPy's strided copies. These two are what C
would write (`memcpy(out + at, &value, 8)`): the CDR encoder with them is ~2x NumPy's speed.

Neither checks bounds: the caller's kernel is given buffers sized for what it writes, and checks
that in Python before the call. The stores are in the machine's byte order, so little endian
(x86-64, AArch64, RISC-V): importing this module on a big-endian machine raises.
"""

from __future__ import annotations

import sys
from pathlib import Path

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from estimator import refresh_kernel_cache

if sys.byteorder != "little":  # pragma: no cover - every platform we run on is little endian
    raise ImportError("the MCAP and CDR writers need a little-endian machine")

# numba checks a cached kernel against its own file only, and these stores are compiled into the
# kernels of the modules below: a change here (an update) must drop theirs, as the estimator's.
refresh_kernel_cache(Path(__file__).resolve().parent, ("packing.py", "ros_cdr.py", "mcap_bulk.py"))


def _bytes(ty) -> bool:
    """A contiguous flat uint8 array (the stores ignore strides)."""
    return (
        isinstance(ty, types.Array) and ty.dtype == types.uint8 and ty.ndim == 1
        and ty.layout == "C"
    )  # fmt: skip


def _into(ty) -> bool:
    """Such an array that may be written (numba types a read-only one apart)."""
    return _bytes(ty) and ty.mutable


def _index(ty) -> bool:
    return isinstance(ty, types.Integer)


@intrinsic
def store_le(typingctx, out, at, value):
    """`value` (an integer or float type: as many bytes as it has) at byte `at` of the uint8
    array `out`."""
    if not (isinstance(value, (types.Integer, types.Float)) and _into(out) and _index(at)):
        return None

    def codegen(context, builder, sig, args):
        array = context.make_array(sig.args[0])(context, builder, args[0])
        # the offset as a signed machine integer: gep sign-extends a narrower one (a uint8
        # offset of 200 would be -56)
        at = context.cast(builder, args[1], sig.args[1], types.intp)
        place = builder.gep(array.data, [at])
        kind = context.get_value_type(sig.args[2]).as_pointer()
        builder.store(args[2], builder.bitcast(place, kind), align=1)
        return context.get_dummy_value()

    return types.void(out, at, value), codegen


@intrinsic
def copy_in(typingctx, out, at, src):
    """The contiguous uint8 array `src` into `out` from byte `at` (a memcpy)."""
    if not (_into(out) and _index(at) and _bytes(src)):
        return None

    def codegen(context, builder, sig, args):
        dst = context.make_array(sig.args[0])(context, builder, args[0])
        source = context.make_array(sig.args[2])(context, builder, args[2])
        count = builder.extract_value(source.shape, 0)
        at = context.cast(builder, args[1], sig.args[1], types.intp)
        cgutils.raw_memcpy(builder, builder.gep(dst.data, [at]), source.data, count, 1, 1)
        return context.get_dummy_value()

    return types.void(out, at, src), codegen
