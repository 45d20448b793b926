"""The filter at its defaults on real logs recorded by others (../shared/data/real, see its README).

References that are not ours: PX4's EKF2 attitude logged beside the samples; elsewhere the
accelerometer's mean vertical in quiet stretches, and VQF (PyPI `vqf`) run here on the same
samples. The files are read with the small local loaders of `benchmarks/real_logs.py` (numpy,
pyulog, rosbags; the Xsens session's raw counts put into SI by our calibration code's full-scale
fit on the same session), not with the replay readers. Sources and licenses: the data README.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks import real_logs as R

DATA = R.DEFAULT_DIR
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason=f"{DATA} absent (the shared data)")


def _log(name):
    if name == "px4_sample.ulg":
        pytest.importorskip("pyulog")
    if name == "phidgets_imu_upside_down.bag":
        pytest.importorskip("rosbags")
    return R.LOADERS[name](DATA / name)


def test_every_shared_real_file_is_replayed():
    """Issue 12 item 6: each file in the shared folder has a loader here (so the tests below
    replay it), the Xsens gyro file through its accelerometer partner's."""
    read_with = {"xsens_gyro.mat": "xsens_acc.mat"}
    files = {p.name for p in DATA.iterdir() if p.is_file() and p.suffix != ".md"}
    assert files, f"{DATA}: no data files"
    assert {read_with.get(f, f) for f in files} <= set(R.LOADERS), sorted(files)


@pytest.fixture(scope="module", params=sorted(R.LOADERS))
def evaluated(request):
    pytest.importorskip("vqf")
    log = _log(request.param)
    return log, R.evaluate(log)


def test_quiet_vertical_agrees_with_the_accelerometer(evaluated):
    log, res = evaluated
    for name in ("ours", "ours offline"):
        row = res[name]
        assert row["quiet_n"] > 2 * 100, f"{log.name}: too few quiet samples to judge"
        assert row["median"] <= 1.0, (log.name, name, row)
        assert row["p95"] <= 3.0, (log.name, name, row)
    # no worse than VQF by more than a tenth of a degree on the median (offline: at all)
    assert res["ours"]["median"] <= res["VQF"]["median"] + 0.1, (log.name, res)
    assert res["ours offline"]["median"] <= res["VQF"]["median"] + 0.02, (log.name, res)


def test_px4_against_ekf2():
    pytest.importorskip("vqf")
    log = _log("px4_sample.ulg")
    res = R.evaluate(log)
    for name in ("ours", "ours offline"):
        assert res[name]["ekf2_rms"] < 0.5, res
    assert res["ours"]["ekf2_rms"] <= res["VQF"]["ekf2_rms"] + 0.05, res


def test_euroc_large_z_bias_is_found_at_the_defaults():
    """EuRoC's ADIS16448: ~4.5 °/s on z (the data README); found without touching a parameter,
    and never held at the bound."""
    from estimator import OrientationFilter

    log = _log("euroc_mh01_imu0.csv")
    f = OrientationFilter()
    est = f.update(log.t, log.gyr, log.acc)
    assert 4.0 < np.rad2deg(est.gyro_bias[-1, 2]) < 5.0
    assert f.counts["bias_at_bound_s"] == 0
    # the drone sits on the ground at about 24-28 s: the tilt there is the accelerometer's
    on_ground = (log.t > 24.5) & (log.t < 27.5)
    a = log.acc[on_ground].mean(0)
    err = R.vertical_error_deg(est.quat[on_ground], np.broadcast_to(a, (on_ground.sum(), 3)))
    assert np.all(err < 1.0)


def test_upside_down_phidgets_is_upside_down():
    """Mounted upside down: the accelerometer reads -g on z at rest, and so must the estimate."""
    from estimator import OrientationFilter

    log = _log("phidgets_imu_upside_down.bag")
    q = OrientationFilter().update(log.t, log.gyr, log.acc).quat
    x, y = q[-1, 1], q[-1, 2]
    up_z = 1 - 2 * (x * x + y * y)  # body z's world-up component
    assert np.median(log.acc[:, 2]) < -9.0 and up_z < -0.95
