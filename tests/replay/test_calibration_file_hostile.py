"""Calibration files that must be refused with one line naming the file and the key: values no
sensor has, wrong types that would otherwise be converted silently, and TOML built to crash a
parser. The base file is written by `save_calibration` and loads; each case changes one line."""

from __future__ import annotations

import pytest

from replay.calibration_file import load_calibration, save_calibration
from tests.fuzz.seeds import sample_calibration


@pytest.fixture
def base(tmp_path):
    cal = sample_calibration()
    path = tmp_path / "cal.toml"
    save_calibration(path, cal)
    assert load_calibration(path).sensor_id == "imu-7"
    return path


def _line(path, key, value):
    """Set `key` ("sigma.name" for the [sigma] table) to the TOML text `value`."""
    lines = path.read_text().splitlines()
    table = lines.index("[sigma]")
    section, _, name = key.rpartition(".")
    span = range(table + 1, len(lines)) if section else range(table)
    hits = [i for i in span if lines[i].startswith(f"{name} = ")]
    assert len(hits) == 1, key
    lines[hits[0]] = f"{name} = {value}"
    path.write_text("\n".join(lines) + "\n")


CASES = {
    "NaN sigma": ("sigma.gyro_bias_rad_s", "[nan, 1e-4, 1e-4]", "sigma.gyro_bias_rad_s"),
    "negative sigma": ("sigma.gyro_bias_rad_s", "[-1e-4, 1e-4, 1e-4]", "sigma.gyro_bias_rad_s"),
    "soft iron that mirrors": (
        "mag_soft_iron",
        "[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]",
        "determinant",
    ),
    "sensor_id a list": ("sensor_id", '["a"]', "sensor_id must be a string"),
    "gyro bias 1e300": ("gyro_bias_rad_s", "[1e300, 0, 0]", "gyro_bias_rad_s"),
    "hard iron in nT": ("mag_hard_iron_ut", "[12000.0, -3000.0, 40000.0]", "mag_hard_iron_ut"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_values_no_sensor_has_are_refused_naming_the_key(base, name):
    key, value, words = CASES[name]
    _line(base, key, value)
    with pytest.raises(ValueError, match=words) as err:
        load_calibration(base)
    assert str(base) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "text, words",
    [
        ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
        ("x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply"),
        (
            'format = "orient-imu calibration"\nversion = 1\nsigma = 3\n',
            r"\[sigma\] must be a table",
        ),
    ],
)
def test_hostile_toml_is_one_line(tmp_path, text, words):
    path = tmp_path / "evil.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=words):
        load_calibration(path)


def test_a_huge_file_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "big.toml"
    with open(path, "wb") as f:
        f.truncate(1 << 34)  # sparse: 16 GiB that take no disk
    with pytest.raises(ValueError, match="over"):
        load_calibration(path)


def test_a_calibration_of_counts_is_judged_in_its_units(tmp_path):
    """A counts calibration keeps biases in counts: 30,000 counts at 4,800 counts per rad/s is
    6 rad/s and loads; the same bias at 100 counts per rad/s is 300 rad/s, beyond any gyro."""
    import dataclasses

    cal = sample_calibration()
    path = tmp_path / "counts.toml"
    fit = dict(units="counts", full_scale_gyro_counts_per_rad_s=4800.0,
               full_scale_acc_counts_per_m_s2=[414.0, 412.0, 414.0])  # fmt: skip
    counts = dataclasses.replace(cal, gyro_bias_rad_s=cal.gyro_bias_rad_s * 0 + 30000.0, fit=fit)
    save_calibration(path, counts)
    assert load_calibration(path).gyro_bias_rad_s[0] == 30000.0
    fit["full_scale_gyro_counts_per_rad_s"] = 100.0
    save_calibration(path, dataclasses.replace(counts, fit=fit))
    with pytest.raises(ValueError, match="gyro_bias_rad_s 300 rad/s is beyond") as err:
        load_calibration(path)
    assert str(path) in str(err.value)
    fit["full_scale_gyro_counts_per_rad_s"] = -1.0
    save_calibration(path, dataclasses.replace(counts, fit=fit))
    with pytest.raises(ValueError, match="full_scale_gyro_counts_per_rad_s must be"):
        load_calibration(path)
