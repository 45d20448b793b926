"""CSV rows written by one compiled pass: floats as short decimals that read back bit for bit.

Python's `repr` round-trips every float64 but costs ~150 ns a cell; an estimates file has ~20
cells a sample, so an hour at 1 kHz took most of a minute. Here a whole chunk of rows is written
into one byte buffer by numba, without the GIL (so it overlaps the filter):

- a float is written with 15 significant digits when those read back to the same float64 (most
  "round" values: 0.1, 1.5, 1e-05; tried from 1e-8 up), else with 17, which always do; trailing
  zeros are dropped, positional for 1e-4 <= |x| < 1e16 and `d.ddde-XX` otherwise, like `repr`.
  The digits come from x * 10^k as a double-double (the product and its rounding error, from an
  FMA), exact for |x| >= 1e-6, so the decimal is the nearest one (ties away from zero); the
  15-digit check is one correctly rounded IEEE division of exact operands. The 17 digits are
  written as one digit and two 8-byte stores, each made from its 8 digits by multiplications
  and shifts (SWAR), not a division a digit. The text may differ from `repr` (which finds the
  shortest of all), the value never does. `nan`, `inf`, `-inf`, `0.0`, `-0.0` as `repr` writes
  them; a magnitude outside [1e-30, 1e14) (no IMU sample or estimate has one) makes the kernel
  report it, and the caller falls back to `repr`.
- an int64 as its decimal digits;
- a row may start with bytes copied verbatim (the input row of a CSV log).

What a cell costs is mostly waiting, not arithmetic, so the kernel avoids three waits (each
change held to the earlier kernel's bytes): a cell with the same bits as the one above it (a
filter's bias and 1σ, which change at its correction rate, ~1 row in 60) is stored again from
three held 8-byte words instead of found again; no branch depends on a sign or on whether 15
digits suffice (both are as good as random: selects instead); and no byte just stored is read
back (the trailing zeros are counted in the digit words with `ctlz`, a load of part of a fresh
8-byte store waits for it). The kernel's helpers read the powers of ten from a global array
rather than an argument, which numba would reference-count (atomically) at every inlined call.
On a 10-minute replay's estimates (12 cells a row, one thread) that is 47 -> 23 ns a cell.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from replay.formats.pools import pool

_POW10 = np.array([10.0**i for i in range(23)])  # exact in float64 up to 1e22
_TENS_BIAS = 40
_TENS = np.array([float(f"1e{i}") for i in range(-_TENS_BIAS, 20)])  # 10^i, nearest float64
_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()
FLOAT_WIDTH = 24  # "-1.2345678901234567e-30" and a comma, the most a float cell takes
INT_WIDTH = 21


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c rounded once (LLVM's fma: the instruction where the CPU has it, else libm's)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        f64 = ir.DoubleType()
        fnty = ir.FunctionType(f64, [f64, f64, f64])
        fn = builder.module.declare_intrinsic("llvm.fma", [f64], fnty)
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _store8(typingctx, arr, at, value):
    """arr[at:at + 8] = the 8 little-endian bytes of `value` (uint64), one unaligned store; the
    caller keeps at + 8 <= arr.size (numba's slices and views cost far more per cell)."""
    sig = types.void(arr, at, value)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        ptr = builder.bitcast(builder.gep(data, [args[1]]), ir.IntType(64).as_pointer())
        builder.store(args[2], ptr).align = 1
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _load8(typingctx, arr, at):
    """The 8 bytes arr[at:at + 8] as a little-endian uint64 (one unaligned load)."""
    sig = types.uint64(arr, at)

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        ptr = builder.bitcast(builder.gep(data, [args[1]]), ir.IntType(64).as_pointer())
        value = builder.load(ptr)
        value.align = 1
        return value

    return sig, codegen


@intrinsic
def _leading_zeros(typingctx, value):
    """The count of leading zero bits of `value` (uint64; 64 for 0): LLVM's ctlz, one instruction."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(i64, [i64, ir.IntType(1)])
        fn = builder.module.declare_intrinsic("llvm.ctlz", [i64], fnty)
        return builder.call(fn, [args[0], ir.Constant(ir.IntType(1), 0)])

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _two_product(a, b):
    """(p, e) with p + e == a * b exactly (an FMA gives the rounding error of the product)."""
    p = a * b
    return p, _fma(a, b, -p)


@njit(cache=True, nogil=True, inline="always")
def _scaled(a, k):
    """round(a * 10^k) as int64, from a double-double product (k >= 0)."""
    hi = a
    lo = 0.0
    while k > 0:
        step = min(k, 22)
        p = _POW10[step]
        h, e = _two_product(hi, p)
        e += lo * p
        hi = h + e  # renormalise (Fast2Sum, |h| >= |e|)
        lo = e - (hi - h)
        k -= step
    f = math.floor(hi)
    frac = (hi - f) + lo
    return np.int64(f) + np.int64(math.floor(frac + 0.5))


@njit(cache=True, nogil=True, inline="always")
def _digits(a, e2, n):
    """(D, e10): a ~ D * 10^(e10 - n + 1) with D of exactly n digits, the nearest such; e2 is
    frexp's exponent of a (a = m 2^e2, m in [0.5, 1)), so log10(a) is within 0.302 below
    e2 log10(2)."""
    e10 = math.floor((e2 - 1) * 0.30102999566398120)
    if a >= _TENS[e10 + 1 + _TENS_BIAS]:
        e10 += 1  # (an estimate: the loop below corrects a miss by one)
    lower = np.int64(100000000000000) if n == 15 else np.int64(10000000000000000)
    upper = lower * 10
    for _ in range(3):  # log10 may be one off next to a power of ten
        d = _scaled(a, n - 1 - e10)
        if d >= upper:
            e10 += 1
        elif d < lower:
            e10 -= 1
        else:
            return d, e10
    return d, e10


_U = np.uint64  # the SWAR arithmetic below stays in uint64 (int64 with uint64 gives floats)
_LANES_7F = _U((0x7F << 32) | 0x7F)
_LANES_F = _U((0xF << 48) | (0xF << 32) | (0xF << 16) | 0xF)
_ASCII_ZEROS = _U(0x3030303030303030)
_ZERO_POINT = _U(int.from_bytes(b"0.000000", "little"))  # "0.000000", as one store


@njit(cache=True, nogil=True, inline="always")
def _eight_digits(x):
    """The 8 decimal digits of x (< 10^8, uint64) as ASCII, first digit in the lowest byte (so
    one little-endian store writes them in reading order): the four 2-digit groups are split in
    16-bit lanes, then each into its digits in 8-bit lanes, by multiplications and shifts that
    stand in for divisions by 100 and 10 (exact in these ranges)."""
    hi = x // _U(10000)
    merged = hi | ((x - hi * _U(10000)) << _U(32))
    top = ((merged * _U(10486)) >> _U(20)) & _LANES_7F
    hundreds = ((merged - _U(100) * top) << _U(16)) + top
    tens = ((hundreds * _U(103)) >> _U(10)) & _LANES_F
    tens += (hundreds - _U(10) * tens) << _U(8)
    return tens + _ASCII_ZEROS


@njit(cache=True, nogil=True, inline="always")
def _digit_words(d):
    """The 17 decimal digits of d (10^16 <= d < 10^17) as (the first, uint64; the next 8 and
    the last 8 as ASCII words, for `_store8`; how many of the 16 after the first are trailing
    zeros). The zeros are counted in the words (a '0' byte is 0 after the xor, and the last
    digits are the top bytes), not by reading the text back: a load of bytes just stored waits
    for the store when it is not the store's own width."""
    hi = np.int64(np.float64(d) * 1e-8)  # d // 10^8, give or take one: fixed below
    lo = d - hi * 100000000
    if lo < 0:
        hi -= 1
        lo += 100000000
    elif lo >= 100000000:
        hi += 1
        lo -= 100000000
    first = hi // 100000000  # 1..9
    high = _eight_digits(_U(hi - first * 100000000))
    low = _eight_digits(_U(lo))
    zeros = _leading_zeros(low ^ _ASCII_ZEROS) >> _U(3)
    if zeros == 8:
        zeros += _leading_zeros(high ^ _ASCII_ZEROS) >> _U(3)
    return _U(48 + first), high, low, np.int64(zeros)


@njit(cache=True, nogil=True, inline="always")
def _digit_text(d, out, at):
    """The 17 decimal digits of d into out[at:at + 17] (`_digit_words`), with two 8-byte stores
    (out must have 8 bytes of room after them; the bytes past at + 17 are scratch); returns
    (the first digit's byte, the count of trailing zeros)."""
    first, high, low, zeros = _digit_words(d)
    out[at] = np.uint8(first)
    _store8(out, at + 1, high)
    _store8(out, at + 9, low)
    return first, zeros


@njit(cache=True, nogil=True)
def _put_int(out, pos, v):
    if v < 0:
        out[pos] = 45  # '-'
        pos += 1
        if v == np.iinfo(np.int64).min:
            text = "9223372036854775808"
            for i in range(len(text)):
                out[pos + i] = ord(text[i])
            return pos + len(text)
        v = -v
    n = 1
    w = v
    while w >= 10:
        w //= 10
        n += 1
    for i in range(n - 1, -1, -1):
        out[pos + i] = 48 + v % 10
        v //= 10
    return pos + n


# What `_decimal` found a float to be (`kind`): _DIGITS, 17 significant digits (the last ones
# maybe zeros); _REPEAT, the same bits as the cell above it (written again from its text).
_NAN, _INF, _ZERO, _WHOLE, _UNSUPPORTED, _DIGITS, _REPEAT = 0, 1, 2, 3, 4, 17, 5


@njit(cache=True, nogil=True, inline="always")
def _decimal(x, bits):
    """(kind, negative, D, e10): x = ±D * 10^(e10 - 16) with D of 17 digits (kind _DIGITS), or a
    special kind. Pure arithmetic, so a loop of these overlaps its iterations."""
    if x != x:
        return _NAN, False, np.int64(0), 0
    neg = bits < 0  # the sign bit (-0.0 too), without a branch: a sign is as good as random
    a = abs(x)
    if a == math.inf:
        return _INF, neg, np.int64(0), 0
    if a == 0:
        return _ZERO, neg, np.int64(0), 0
    if a < 1e-30 or a >= 1e14:
        return _UNSUPPORTED, neg, np.int64(0), 0
    if a == math.floor(a):  # a whole number (a flag, a count): its digits and ".0"
        return _WHOLE, neg, np.int64(a), 0
    e2 = ((bits >> 52) & 0x7FF) - 1022  # frexp's exponent, from the float's own bits
    d, e10 = _digits(a, e2, 17)
    # 15 digits (rounded from the 17) when they read back the same (tried from 1e-8 up), given
    # as those 15 and two zeros (dropped with the other trailing zeros). Chosen by selects, not
    # branches: which one a float needs is as good as random, and a branch the CPU guesses
    # wrong costs more than the division.
    d15 = (d + 50) // 100
    carry = d15 == 1000000000000000  # rounded up to the next power of ten
    e15 = e10 + 1 if carry else e10
    d15 = 100000000000000 if carry else d15
    k = min(max(14 - e15, 0), 22)
    same = (e10 >= -8) & (np.float64(d15) / _POW10[k] == a)
    return _DIGITS, neg, d15 * 100 if same else d, e15 if same else e10


@njit(cache=True, nogil=True, inline="always")
def _put_decimal(out, pos, kind, neg, d, e10):
    """Write what `_decimal` found at out[pos:]; the new position. The 17 digits are written
    where they end up (the first one moved left of the point, or the integer part moved one
    place left to make room for it), then the trailing zeros dropped (counted by `_digit_text`).
    Writes up to 8 bytes of scratch past the cell."""
    if kind == _NAN:
        out[pos], out[pos + 1], out[pos + 2] = 110, 97, 110  # nan
        return pos + 3
    if neg:
        out[pos] = 45
        pos += 1
    if kind == _INF:
        out[pos], out[pos + 1], out[pos + 2] = 105, 110, 102  # inf
        return pos + 3
    if kind == _ZERO:
        out[pos], out[pos + 1], out[pos + 2] = 48, 46, 48  # 0.0
        return pos + 3
    if kind == _WHOLE:
        if d < 10:  # a flag or a small count: one digit
            out[pos] = 48 + d
            pos += 1
        else:
            pos = _put_int(out, pos, d)
        out[pos], out[pos + 1] = 46, 48
        return pos + 2
    if -4 <= e10 < 0:  # 0.000ddd: the digits go straight to their place
        _store8(out, pos, _ZERO_POINT)  # "0.000000", the digits overwrite what is too many
        pos += 1 - e10
        _, zeros = _digit_text(d, out, pos)
        return pos + 17 - zeros  # (the first digit is not a zero)
    first, zeros = _digit_text(d, out, pos + 1)
    end = pos + 18 - zeros
    if 0 <= e10 < 16:  # ddd.ddd (every digit of the integer part is there)
        for i in range(e10 + 1):
            out[pos + i] = out[pos + 1 + i]
        dot = pos + e10 + 1
        out[dot] = 46
        if end <= dot + 1:  # no fraction left: d.0
            out[dot + 1] = 48
            return dot + 2
        return end
    # d.ddde-XX
    out[pos] = first
    out[pos + 1] = 46
    if zeros == 16:  # one digit only: no point
        end = pos + 1
    out[end] = 101  # e
    out[end + 1] = 45 if e10 < 0 else 43
    pos = end + 2
    e = -e10 if e10 < 0 else e10
    if e < 100:
        out[pos], out[pos + 1] = 48 + e // 10, 48 + e % 10
        return pos + 2
    return _put_int(out, pos, np.int64(e))


@njit(cache=True, nogil=True, inline="always")
def _copy(out, pos, src, start, end):
    """out[pos:pos + n] = src[start:end] (n = end - start), 8 bytes a move; writes up to 7 bytes
    of scratch past it (and reads past `end` only within src)."""
    n = end - start
    if start + n + 8 <= src.shape[0]:
        for k in range(0, n, 8):
            _store8(out, pos + k, _load8(src, start + k))
    else:  # the last row of the text: byte by byte
        for k in range(n):
            out[pos + k] = src[start + k]
    return pos + n


_BLOCK = 256  # rows whose digits are found before their text is written


@njit(cache=True, nogil=True)
def _write_rows(out, prefix, starts, ends, floats, ints, order):
    """Rows `prefix[starts[i]:ends[i]]` (if any), then the cells in `order` (k >= 0: floats[i, k],
    k < 0: ints[i, -1 - k]), comma separated, each row ending in a newline. Returns the bytes
    used, or -1 - i for row i holding a float outside the supported range. `out` must have 24
    bytes of room after the text for the 8-byte stores' scratch."""
    n, m = floats.shape
    # A block of rows at a time, first every float's digits (independent iterations, which the
    # CPU overlaps), then their text; the block's digits stay in the cache between the two.
    kinds = np.empty((_BLOCK, m), dtype=np.int8)
    negs = np.empty((_BLOCK, m), dtype=np.bool_)
    ds = np.empty((_BLOCK, m), dtype=np.int64)
    es = np.empty((_BLOCK, m), dtype=np.int16)
    bits = floats.view(np.int64)
    # A cell with the same bits as the one above it (a filter's bias and 1σ change at its
    # correction rate, not every sample) is that cell's text again, not digits found again: the
    # text of a cell the next row repeats is held as three 8-byte words (stored again from
    # there, not loaded from the row just written, whose stores the CPU may not have retired).
    held = np.zeros((m, 3), dtype=np.uint64)
    held_len = np.zeros(m, dtype=np.int64)
    pos = 0
    for b0 in range(0, n, _BLOCK):
        b1 = min(b0 + _BLOCK, n)
        for i in range(b0, b1):
            r = i - b0
            for j in range(m):
                if i and bits[i, j] == bits[i - 1, j]:
                    kinds[r, j] = _REPEAT
                    continue
                kind, neg, d, e10 = _decimal(floats[i, j], bits[i, j])
                if kind == _UNSUPPORTED:
                    return -1 - i
                kinds[r, j], negs[r, j], ds[r, j], es[r, j] = kind, neg, d, e10
        for i in range(b0, b1):
            r = i - b0
            first = True
            if starts.shape[0]:
                pos = _copy(out, pos, prefix, starts[i], ends[i])
                first = False
            for c in range(order.shape[0]):
                k = order[c]
                if not first:
                    out[pos] = 44
                    pos += 1
                first = False
                if k >= 0:
                    if kinds[r, k] == _REPEAT:
                        _store8(out, pos, held[k, 0])
                        _store8(out, pos + 8, held[k, 1])
                        _store8(out, pos + 16, held[k, 2])
                        pos += held_len[k]
                        continue
                    start = pos
                    e10 = es[r, k]
                    if kinds[r, k] == _DIGITS and -4 <= e10 < 0:
                        # 0.000ddd, most of a filter's estimates: `_put_decimal`'s branch, here
                        # so that no array is handed to a function in the loop (numba counts
                        # references to it then, atomically, twice a call)
                        out[pos] = 45  # '-', kept if negative (no branch)
                        pos += np.int64(negs[r, k])
                        _store8(out, pos, _ZERO_POINT)  # the digits overwrite what is too many
                        pos += 1 - e10
                        lead, high, low, zeros = _digit_words(ds[r, k])
                        _store8(out, pos, lead | (high << _U(8)))
                        _store8(out, pos + 8, (high >> _U(56)) | (low << _U(8)))
                        out[pos + 16] = np.uint8(low >> _U(56))
                        pos += 17 - zeros
                    else:
                        pos = _put_decimal(out, pos, kinds[r, k], negs[r, k], ds[r, k], e10)
                    if i + 1 < n and bits[i + 1, k] == bits[i, k]:
                        held[k, 0] = _load8(out, start)
                        held[k, 1] = _load8(out, start + 8)
                        held[k, 2] = _load8(out, start + 16)
                        held_len[k] = pos - start
                else:
                    pos = _put_int(out, pos, ints[i, -1 - k])
            out[pos] = 10
            pos += 1
    return pos


def rows(
    cells: list[np.ndarray],
    prefix: np.ndarray | None = None,
    starts: np.ndarray | None = None,
    ends: np.ndarray | None = None,
    workers: int = 1,
) -> bytes:
    """CSV text of N rows: `prefix[starts[i]:ends[i]]` verbatim (uint8 bytes, optional), then the
    cells, from `cells`: (N,) or (N, k) arrays, float ones as floats, integer or bool ones as
    ints, in that order. `workers` > 1 formats blocks of rows in that many threads."""
    return b"".join(bytes(part) for part in row_parts(cells, prefix, starts, ends, workers=workers))


def row_parts(
    cells: list[np.ndarray],
    prefix: np.ndarray | None = None,
    starts: np.ndarray | None = None,
    ends: np.ndarray | None = None,
    workers: int = 1,
    buffers: list | None = None,
) -> list:
    """`rows` as a list of buffers (uint8 arrays or bytes) to write one after the other, without
    joining them into one object. With `buffers` (a list the caller keeps, empty at first), the
    text goes into the arrays held there, grown when too small, instead of new ones: the parts
    returned are valid until the next call with that list. (A new array of the ~15 MB a chunk
    takes is new pages from the kernel, zeroed and faulted in one by one.)"""
    cells = [np.asarray(c) for c in cells]
    cells = [c[:, None] if c.ndim == 1 else c for c in cells]
    n = cells[0].shape[0] if cells else len(starts)
    float_parts, int_parts, order = [], [], []
    nf = ni = 0
    for c in cells:
        if c.dtype.kind in "iub":
            int_parts.append(c.astype(np.int64))
            order += [-1 - (ni + j) for j in range(c.shape[1])]
            ni += c.shape[1]
        else:
            float_parts.append(c.astype(np.float64))
            order += list(range(nf, nf + c.shape[1]))
            nf += c.shape[1]
    floats = np.hstack(float_parts) if float_parts else np.zeros((n, 0))
    ints = np.hstack(int_parts) if int_parts else np.zeros((n, 0), np.int64)
    order = np.asarray(order, dtype=np.int64)
    if prefix is None:
        prefix = np.zeros(0, np.uint8)
        starts = ends = np.zeros(0, np.int64)
    else:
        starts = np.asarray(starts, np.int64)
        ends = np.asarray(ends, np.int64)
    if workers > 1 and n >= 2 * _MIN_SPLIT:
        # Row blocks formatted side by side (the kernel runs without the GIL), joined in order.
        bounds = np.linspace(0, n, min(workers, n // _MIN_SPLIT) + 1).astype(int)
        parts = [
            (
                floats[a:b],
                ints[a:b],
                starts[a:b] if starts.size else starts,
                ends[a:b] if ends.size else ends,
            )
            for a, b in itertools.pairwise(bounds.tolist())
        ]
        if buffers is not None:
            buffers.extend([None] * (len(parts) - len(buffers)))
        return list(
            pool("numtext", workers).map(
                lambda k: _format(*parts[k][:2], order, prefix, *parts[k][2:], buffers, k),
                range(len(parts)),
            )
        )
    if buffers is not None and not buffers:
        buffers.append(None)
    return [_format(floats, ints, order, prefix, starts, ends, buffers, 0)]


_MIN_SPLIT = 4096
_SCRATCH = 24  # bytes past the text the kernel's 8-byte stores may touch


def _format(floats, ints, order, prefix, starts, ends, buffers=None, k=0):
    """The text of these rows, in buffers[k] if that is large enough (else a new array, kept
    there); with no `buffers`, in a new array."""
    n = floats.shape[0]
    verbatim = int((ends - starts).sum()) if starts.size else 0
    size = verbatim + n * (FLOAT_WIDTH * floats.shape[1] + INT_WIDTH * ints.shape[1] + 1) + _SCRATCH
    out = None if buffers is None else buffers[k]
    if out is None or out.size < size:
        out = np.empty(size, dtype=np.uint8)
        if buffers is not None:
            buffers[k] = out
    used = _write_rows(out, prefix, starts, ends, floats, ints, order)
    if used >= 0:
        return out[:used]
    return _rows_slow(floats, ints, order, prefix, starts, ends)


def _rows_slow(floats, ints, order, prefix, starts, ends) -> bytes:
    """`rows` with `repr` for every float: for a chunk holding a value the kernel does not take."""
    lines = []
    for i in range(floats.shape[0]):
        cells = [] if not starts.shape[0] else [prefix[starts[i] : ends[i]].tobytes().decode()]
        f, n = floats[i].tolist(), ints[i].tolist()
        cells += [repr(f[k]) if k >= 0 else str(n[-1 - k]) for k in order.tolist()]
        lines.append(",".join(cells) + "\n")
    return "".join(lines).encode()
