"""`benchmarks/replay.py --ecosystem`'s lengths and runs, as the command line gives them."""

from __future__ import annotations

import pytest

from benchmarks.replay import LONG_MINUTES, ecosystem_lengths


def test_each_length_gets_the_repeat_and_a_long_log_one_run():
    assert ecosystem_lengths("2,10,60", 3) == [(2.0, 3), (10.0, 3), (60.0, 1)]
    assert ecosystem_lengths(f"{LONG_MINUTES:g}", 5) == [(LONG_MINUTES, 1)]


def test_runs_given_with_a_length_win():
    assert ecosystem_lengths("2:5, 60:2,0.5", 3) == [(2.0, 5), (60.0, 2), (0.5, 3)]


@pytest.mark.parametrize("text", ["ten", "2:x", "0", "2:0", "-1:3", ""])
def test_a_bad_length_is_named(text):
    with pytest.raises(ValueError, match=r"--ecosystem: .* (is not|needs)"):
        ecosystem_lengths(text, 3)
