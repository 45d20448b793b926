"""The mutator: seeded (the same seed gives the same files) and each kind does what it says."""

from __future__ import annotations

import random

from tests.fuzz.mutate import KINDS, mutate

DATA = bytes(range(256)) * 40


def test_the_same_seed_gives_the_same_mutations():
    a = [mutate(DATA, random.Random("s:1")) for _ in range(1)]
    b = [mutate(DATA, random.Random("s:1")) for _ in range(1)]
    assert a == b


def test_each_kind_changes_the_file_as_named():
    rng = random.Random(3)
    for kind in KINDS:
        for _ in range(20):
            _, out = mutate(DATA, rng, kind)
            if kind == "cut":
                assert len(out) < len(DATA) and DATA.startswith(out)
            elif kind == "cut_zero_pad":
                assert len(out) == len(DATA) and out.rstrip(b"\0") == DATA[: len(out.rstrip(b"\0"))]
            elif kind in ("insert", "duplicate"):
                assert len(out) > len(DATA)
            elif kind == "zero_run":
                assert len(out) == len(DATA) and out.count(0) >= DATA.count(0)
            else:
                assert len(out) == len(DATA)
