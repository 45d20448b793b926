"""The bounded fuzz run of the normal suite: every reader and loader fed mutated files (25 a
format, about 300 in all, seeded so a failure repeats). The long run is
`ORIENT_FUZZ_CASES=2000 pytest tests/fuzz` or `python -m tests.fuzz 2000 [seed]` (a table)."""

from __future__ import annotations

import os

import pytest

from tests.fuzz.harness import run
from tests.fuzz.seeds import FORMATS

CASES = int(os.environ.get("ORIENT_FUZZ_CASES", "25"))
SEED = int(os.environ.get("ORIENT_FUZZ_SEED", "0"))


@pytest.mark.parametrize("fmt", FORMATS)
def test_mutated_files_give_a_clean_error_or_a_noted_result(tmp_path, fmt):
    counts, crashes = run(fmt, CASES, SEED, tmp_path)
    assert not crashes, "\n".join(crashes[:5])
    assert sum(counts.values()) == CASES
