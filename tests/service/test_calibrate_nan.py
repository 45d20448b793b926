"""`orient calibrate` on a log whose magnetometer is NaN in half its samples (imu_tools' Phidgets
bag, CCNYRoboticsLab/imu_tools, BSD): the NaN are counted and left out, not a refusal of the file."""

import pytest

from service.cli import main
from tests.real_data import REAL

BAG = REAL / "phidgets_imu_upside_down.bag"


@pytest.mark.skipif(not BAG.exists(), reason="the shared real logs are beside the repository")
def test_nan_magnetometer_samples_are_counted_not_refused(tmp_path, capsys):
    code = main(["calibrate", str(BAG), "-o", str(tmp_path / "cal.toml")])
    out = capsys.readouterr()
    text = " ".join((out.out + out.err).split())
    assert "magnetometer: 6,990 of 13,964 samples NaN" in text
    assert "non-finite samples; drop them" not in text
    # The bag is not a calibration session (one still pose): that, and only that, stops it.
    assert code != 0 and "distinct still poses" in text
