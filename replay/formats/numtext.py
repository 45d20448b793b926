"""CSV rows written by one compiled pass: floats as short decimals that read back bit for bit.

Python's `repr` round-trips every float64 but costs ~150 ns a cell; an estimates file has ~20
cells a sample, so an hour at 1 kHz took most of a minute. Here a whole chunk of rows is written
into one byte buffer by numba, without the GIL (so it overlaps the filter):

- a float is written with 15 significant digits when those read back to the same float64 (most
  "round" values: 0.1, 1.5, 1e-05), else with 17, which always do; trailing zeros are dropped,
  positional for 1e-4 <= |x| < 1e16 and `d.ddde-XX` otherwise, like `repr`. The digits come from
  x * 10^k computed exactly as a double-double (Dekker's product), so the decimal is the nearest
  one; the 15-digit check is one correctly rounded IEEE division of exact operands. The text may
  differ from `repr` (which finds the shortest of all), the value never does. `nan`, `inf`,
  `-inf`, `0.0`, `-0.0` as `repr` writes them; a magnitude outside [1e-30, 1e14) (no IMU sample
  or estimate has one) makes the kernel report it, and the caller falls back to `repr`.
- an int64 as its decimal digits;
- a row may start with bytes copied verbatim (the input row of a CSV log).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit

from replay.formats.pools import pool

_POW10 = np.array([10.0**i for i in range(23)])  # exact in float64 up to 1e22
_TENS_BIAS = 40
_TENS = np.array([float(f"1e{i}") for i in range(-_TENS_BIAS, 20)])  # 10^i, nearest float64
_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()
_SPLIT = 134217729.0  # 2^27 + 1, Dekker's splitter
FLOAT_WIDTH = 24  # "-1.2345678901234567e-30" and a comma, the most a float cell takes
INT_WIDTH = 21


@njit(cache=True, nogil=True, inline="always")
def _two_product(a, b):
    """(p, e) with p + e == a * b exactly (no FMA needed)."""
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@njit(cache=True, nogil=True, inline="always")
def _scaled(a, k, pow10):
    """round(a * 10^k) as int64, from a double-double product (k >= 0)."""
    hi = a
    lo = 0.0
    while k > 0:
        step = min(k, 22)
        p = pow10[step]
        h, e = _two_product(hi, p)
        e += lo * p
        hi = h + e  # renormalise (Fast2Sum, |h| >= |e|)
        lo = e - (hi - h)
        k -= step
    f = math.floor(hi)
    frac = (hi - f) + lo
    return np.int64(f) + np.int64(math.floor(frac + 0.5))


@njit(cache=True, nogil=True, inline="always")
def _digits(a, e2, n, pow10):
    """(D, e10): a ~ D * 10^(e10 - n + 1) with D of exactly n digits, the nearest such; e2 is
    frexp's exponent of a (a = m 2^e2, m in [0.5, 1)), so log10(a) is within 0.302 below
    e2 log10(2)."""
    e10 = math.floor((e2 - 1) * 0.30102999566398120)
    if a >= _TENS[e10 + 1 + _TENS_BIAS]:
        e10 += 1  # (an estimate: the loop below corrects a miss by one)
    lower = np.int64(100000000000000) if n == 15 else np.int64(10000000000000000)
    upper = lower * 10
    for _ in range(3):  # log10 may be one off next to a power of ten
        d = _scaled(a, n - 1 - e10, pow10)
        if d >= upper:
            e10 += 1
        elif d < lower:
            e10 -= 1
        else:
            return d, e10
    return d, e10


@njit(cache=True, nogil=True, inline="always")
def _div100(x):
    """x // 100 for 0 <= x < 2^32 (uint64), by a multiply and a shift: no division instruction."""
    return (x * np.uint64(1374389535)) >> np.uint64(37)


@njit(cache=True, nogil=True, inline="always")
def _pairs(x, digits, end, count):
    """The last `count` (even) digits of x (< 2^32, uint64) into digits[end - count:end]; x // 10^count."""
    for j in range(count // 2):
        q = _div100(x)
        r = x - q * np.uint64(100)
        digits[end - 2 * j - 1] = _PAIRS[2 * r + 1]
        digits[end - 2 * j - 2] = _PAIRS[2 * r]
        x = q
    return x


@njit(cache=True, nogil=True, inline="always")
def _digit_text(d, n, out, at):
    """The n (15 or 17) decimal digits of d into out[at:at + n], two at a time, without
    divisions (and without a slice: a view costs a reference count in the inner loop)."""
    hi = np.int64(np.float64(d) / 1e8)  # d // 10^8, give or take one: fixed below
    lo = d - hi * 100000000
    if lo < 0:
        hi -= 1
        lo += 100000000
    elif lo >= 100000000:
        hi += 1
        lo -= 100000000
    _pairs(np.uint64(lo), out, at + n, 8)
    rest = _pairs(np.uint64(hi), out, at + n - 8, n - 9)  # 6 or 8 digits, then the first
    out[at] = np.uint8(48 + rest)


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


# What `_decimal` found a float to be (`kind`); 15 and 17 are digit counts.
_NAN, _INF, _ZERO, _WHOLE, _UNSUPPORTED = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True, inline="always")
def _decimal(x, bits, pow10):
    """(kind, negative, D, e10): x = ±D * 10^(e10 - n + 1) with n = kind digits (15 or 17), or a
    special kind. Pure arithmetic, so a loop of these overlaps its iterations."""
    if x != x:
        return _NAN, False, np.int64(0), 0
    neg = x < 0 or (x == 0 and math.copysign(1.0, x) < 0)
    a = -x if neg else x
    if a == math.inf:
        return _INF, neg, np.int64(0), 0
    if a == 0:
        return _ZERO, neg, np.int64(0), 0
    if a < 1e-30 or a >= 1e14:
        return _UNSUPPORTED, neg, np.int64(0), 0
    if a == math.floor(a):  # a whole number (a flag, a count): its digits and ".0"
        return _WHOLE, neg, np.int64(a), 0
    e2 = ((bits >> 52) & 0x7FF) - 1022  # frexp's exponent, from the float's own bits
    d, e10 = _digits(a, e2, 17, pow10)
    k = 14 - e10
    if 0 <= k <= 22:  # 15 digits (rounded from the 17) when they read back the same
        d15 = (d + 50) // 100
        e15 = e10
        if d15 == 1000000000000000:
            d15 = 100000000000000
            e15 += 1
        if np.float64(d15) / pow10[14 - e15] == a:
            return 15, neg, d15, e15
    return 17, neg, d, e10


@njit(cache=True, nogil=True, inline="always")
def _put_decimal(out, pos, kind, neg, d, e10):
    """Write what `_decimal` found at out[pos:]; the new position. The digits are written where
    they end up, the integer part (or the first digit) moved one place left to make room for
    the point, then the trailing zeros dropped."""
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
    n = kind
    if -4 <= e10 < 0:  # 0.000ddd: the digits go straight to their place
        out[pos], out[pos + 1], out[pos + 2], out[pos + 3], out[pos + 4] = 48, 46, 48, 48, 48
        pos += 1 - e10
        _digit_text(d, n, out, pos)
        pos += n
        while out[pos - 1] == 48:  # drop trailing zeros (the first digit is not one)
            pos -= 1
        return pos
    _digit_text(d, n, out, pos + 1)
    end = pos + 1 + n
    if 0 <= e10 < n - 1:  # ddd.ddd (n > e10 + 1: every digit of the integer part is there)
        for i in range(e10 + 1):
            out[pos + i] = out[pos + 1 + i]
        dot = pos + e10 + 1
        out[dot] = 46
        while end - 1 > dot and out[end - 1] == 48:  # drop trailing zeros
            end -= 1
        if end - 1 == dot:  # no fraction left: d.0
            out[end] = 48
            end += 1
        return end
    # d.ddde-XX
    out[pos] = out[pos + 1]
    out[pos + 1] = 46
    while end - 1 > pos + 1 and out[end - 1] == 48:  # drop trailing zeros
        end -= 1
    if end - 1 == pos + 1:  # one digit only: no point
        end = pos + 1
    out[end] = 101  # e
    out[end + 1] = 45 if e10 < 0 else 43
    pos = end + 2
    e = -e10 if e10 < 0 else e10
    if e < 100:
        out[pos], out[pos + 1] = 48 + e // 10, 48 + e % 10
        return pos + 2
    return _put_int(out, pos, np.int64(e))


@njit(cache=True, nogil=True)
def _write_rows(out, prefix, starts, ends, floats, ints, order, pow10):
    """Rows `prefix[starts[i]:ends[i]]` (if any), then the cells in `order` (k >= 0: floats[i, k],
    k < 0: ints[i, -1 - k]), comma separated, each row ending in a newline. Returns the bytes
    used, or -1 - i for row i holding a float outside the supported range."""
    n, m = floats.shape
    # First every float's digits (independent iterations, which the CPU overlaps), then the text.
    kinds = np.empty((n, m), dtype=np.int8)
    negs = np.empty((n, m), dtype=np.bool_)
    ds = np.empty((n, m), dtype=np.int64)
    es = np.empty((n, m), dtype=np.int16)
    bits = floats.view(np.int64)
    for i in range(n):
        for j in range(m):
            kind, neg, d, e10 = _decimal(floats[i, j], bits[i, j], pow10)
            if kind == _UNSUPPORTED:
                return -1 - i
            kinds[i, j], negs[i, j], ds[i, j], es[i, j] = kind, neg, d, e10
    pos = 0
    for i in range(n):
        first = True
        if starts.shape[0]:
            for j in range(starts[i], ends[i]):
                out[pos] = prefix[j]
                pos += 1
            first = False
        for k in order:
            if not first:
                out[pos] = 44
                pos += 1
            first = False
            if k >= 0:
                pos = _put_decimal(out, pos, kinds[i, k], negs[i, k], ds[i, k], es[i, k])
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
) -> list:
    """`rows` as a list of buffers (uint8 arrays or bytes) to write one after the other, without
    joining them into one object."""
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
        return list(
            pool("numtext", workers).map(
                lambda part: _format(*part[:2], order, prefix, *part[2:]), parts
            )
        )
    return [_format(floats, ints, order, prefix, starts, ends)]


_MIN_SPLIT = 4096


def _format(floats, ints, order, prefix, starts, ends):
    n = floats.shape[0]
    verbatim = int((ends - starts).sum()) if starts.size else 0
    size = verbatim + n * (FLOAT_WIDTH * floats.shape[1] + INT_WIDTH * ints.shape[1] + 1)
    out = np.empty(size, dtype=np.uint8)
    used = _write_rows(out, prefix, starts, ends, floats, ints, order, _POW10)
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
