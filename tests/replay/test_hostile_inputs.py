"""Inputs that used to end in a traceback: one line instead, naming the file or argument."""

from __future__ import annotations

import pytest

from replay import synthetic
from replay.delay import gyro_delay
from service.cli import main


@pytest.mark.parametrize("max_delay_s, scale", [(1e300, 1.0), (0.05, 1e-300), (float("inf"), 1.0)])
def test_gyro_delay_with_an_absurd_range_or_spacing_is_one_line(max_delay_s, scale):
    rec = synthetic.generate("slow-rotation", seed=2, duration_s=4.0)
    with pytest.raises(ValueError, match=r"sample intervals|max_delay_s"):
        gyro_delay(rec.t * scale, rec.gyr, rec.quat, max_delay_s=max_delay_s)


@pytest.mark.parametrize("name", ["empty", "x.csv"])
def test_replay_of_a_folder_with_no_log_is_one_line(tmp_path, capsys, name):
    (tmp_path / name).mkdir()
    assert main(["replay", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no log" in err and str(tmp_path / name) in err and len(err.splitlines()) == 1
