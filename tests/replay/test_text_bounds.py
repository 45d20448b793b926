"""Text logs that would make a reader's memory grow without bound are refused early, in one line,
with a bounded read: a zero-filled tail (sparse, 2 GiB), /dev/zero linked as a log, a binary file,
a cell over csv's field limit. Memory is measured in a child process (ru_maxrss)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest

from replay import formats
from tests.service.daemon_helpers import REPO

HEADER = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n"


def _peak_mb_of_reading(path) -> tuple[float, str]:
    code = (
        "import resource, sys\n"
        "from replay import formats\n"
        "try:\n"
        f"    formats.read({str(path)!r})\n"
        "except ValueError as exc:\n"
        "    print(exc)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    *said, peak = out.stdout.strip().splitlines()
    return float(peak), " ".join(said)


def test_a_zero_filled_tail_is_refused_with_a_bounded_read(tmp_path):
    rows = HEADER + "".join(f"{k / 100},0,0,0,0,0,9.8\n" for k in range(300))
    (tmp_path / "whole.csv").write_text(rows)
    path = tmp_path / "cut.csv"
    path.write_text(rows)
    text_end = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(2 << 30)  # 2 GiB, sparse: the tail a preallocating recorder leaves
    baseline, _ = _peak_mb_of_reading(tmp_path / "whole.csv")
    peak, said = _peak_mb_of_reading(path)
    assert f"from byte {text_end}" in said and "truncate" in said
    assert peak < baseline + 64, (peak, baseline)  # was 4.4 GB


@pytest.mark.parametrize("kind", ["device", "binary", "long cell"])
def test_what_is_not_a_text_log_is_one_line(tmp_path, kind):
    path = tmp_path / "x.csv"
    if kind == "device":
        os.symlink("/dev/zero", path)
        words = "not a regular file"
    elif kind == "binary":
        path.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR" + bytes(range(256)) * 10)
        words = "NUL byte at byte 8"
    else:
        path.write_text(HEADER + '0,"' + "x" * 200_000 + '",0,0,0,0,9.8\n')
        words = "field larger than field limit"
    with pytest.raises(ValueError, match=words) as err:
        formats.read(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_resource_module_counts_in_kib():  # the unit ru_maxrss is read in above (Linux)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss > 1024
