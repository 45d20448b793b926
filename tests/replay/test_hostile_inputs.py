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


@pytest.mark.parametrize(
    "factor, unit", [(1e3, "milliseconds"), (1e6, "microseconds"), (1e9, "nanoseconds")]
)
def test_timestamps_in_another_unit_than_seconds_are_refused(tmp_path, capsys, factor, unit):
    rec = synthetic.generate("slow-rotation", seed=2, duration_s=4.0)  # 200 Hz
    path = tmp_path / "ms.csv"
    with open(path, "w") as f:
        f.write("t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n")
        for k in range(len(rec)):
            f.write(",".join(repr(float(v)) for v in (rec.t[k] * factor, *rec.gyr[k], *rec.acc[k])))
            f.write("\n")
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert unit in err and f"divide by {factor:g}" in err and len(err.splitlines()) == 1


def test_a_slow_but_real_imu_rate_is_not_mistaken_for_milliseconds():
    from replay.checks import check

    rec = synthetic.generate("slow-rotation", seed=2, duration_s=30.0, rate_hz=2.0)
    check(rec, "slow")  # 0.5 s spacing: slow, but seconds
