"""A seeded byte mutator: the damage storage, transfers and power cuts do to a file.

Each mutation is one of: bit flips, a cut (the file ends early), a cut padded with zeros to the
old length (a power cut on a preallocated file), a zeroed run, random bytes inserted, a region
duplicated, random bytes overwritten. Same seed, same mutations.
"""

from __future__ import annotations

import random

KINDS = ("flip", "cut", "cut_zero_pad", "zero_run", "insert", "duplicate", "overwrite")


def mutate(data: bytes, rng: random.Random, kind: str | None = None) -> tuple[str, bytes]:
    """(kind, mutated bytes) of `data` (never empty input)."""
    kind = kind or rng.choice(KINDS)
    n = len(data)
    b = bytearray(data)
    at = rng.randrange(n)
    run = min(n - at, rng.choice((1, 4, 16, 64, 512, 4096)))
    if kind == "flip":
        for _ in range(rng.choice((1, 1, 2, 8))):
            i = rng.randrange(n)
            b[i] ^= 1 << rng.randrange(8)
    elif kind == "cut":
        del b[at:]
    elif kind == "cut_zero_pad":
        b[at:] = bytes(n - at)
    elif kind == "zero_run":
        b[at : at + run] = bytes(run)
    elif kind == "insert":
        b[at:at] = rng.randbytes(run)
    elif kind == "duplicate":
        b[at:at] = data[at : at + run]
    elif kind == "overwrite":
        b[at : at + run] = rng.randbytes(run)
    else:
        raise ValueError(f"unknown mutation {kind!r}; known: {', '.join(KINDS)}")
    return kind, bytes(b)
