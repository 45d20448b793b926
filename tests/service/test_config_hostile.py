"""Config values that used to pass `--check` and then fail at start (or exhaust memory) are refused
by the check, naming the key; a config file built to crash the parser is one line too."""

from __future__ import annotations

import subprocess
import sys

import pytest

from service.config import ConfigError, load_config
from tests.service.daemon_helpers import REPO

SIM = '[sensor]\ntype = "simulated"\n'


@pytest.mark.parametrize(
    "text, words",
    [
        ("[publish]\nsend_hwm = 9223372036854775807\n", r"\[publish\] send_hwm: must be <="),
        (SIM + "poll_hz = 1e-300\n", r"\[sensor\] poll_hz: must be >= 1"),
        (SIM + "duration_s = 1e300\n", r"\[sensor\] duration_s: must be <="),
        ("[publish]\nhistory_s = 1e300\n", r"history_s: must be <= 600"),
        ("[service]\nstall_s = 1e300\n", r"stall_s: must be <="),
        ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply"),
    ],
)
def test_values_that_would_fail_at_start_are_refused_by_the_check(tmp_path, text, words):
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=words) as err:
        load_config(path)
    assert "\n" not in str(err.value)


def test_the_check_command_says_it_in_one_line(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text(SIM + "poll_hz = 1e-300\n")
    cmd = [sys.executable, "-m", "service.cli", "daemon", "--config", str(path), "--check"]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode != 0
    assert "poll_hz" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_a_huge_or_endless_file_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as f:
        f.truncate(1 << 34)  # sparse: 16 GiB that take no disk
    with pytest.raises(ConfigError, match="over"):
        load_config(path)
    with pytest.raises(ConfigError, match="over"):
        load_config("/dev/zero")
