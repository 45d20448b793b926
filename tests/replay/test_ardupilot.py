"""ArduPilot DataFlash logs through `replay.formats`. No public sample log is at hand, so the tests
write small `.bin` logs of a synthetic flight with pymavlink's own message packer
(`DFReader.DFMessage.get_msgbuf`, what its mavlogdump and mavextract write logs with) and check
the reader against the synthetic truth, with scipy for the frames."""

import struct

import numpy as np
import pytest
from pymavlink import DFReader
from scipy.spatial.transform import Rotation

from replay import formats, runner, synthetic

FMT = DFReader.DFFormat(0x80, "FMT", 89, "BBnNZ", "Type,Length,Name,Format,Columns")
# Current ArduPilot's layouts of the messages read (instance in field I; degrees; milligauss).
LAYOUTS = {
    "IMU": (129, "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
    "MAG": (130, "QBhhh", "TimeUS,I,MagX,MagY,MagZ"),
    "ATT": (131, "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw"),
    "IMU2": (132, "Qffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),  # older logs' spelling
}
ENU_FROM_NED = Rotation.from_matrix([[0, 1, 0], [1, 0, 0], [0, 0, -1]])


def _packed(fmt: DFReader.DFFormat, *values) -> bytes:
    return DFReader.DFMessage(fmt, list(values), False, None).get_msgbuf()


def write_log(path, rec, att_every=4, second_imu=False, only_old=False):
    """rec as a DataFlash log: IMU (and IMU2) every sample, MAG every 2nd, ATT every att_every-th."""
    fmts = {}
    out = [_packed(FMT, 0x80, 89, b"FMT", b"BBnNZ", b"Type,Length,Name,Format,Columns")]
    for name, (kind, fmt, cols) in LAYOUTS.items():
        length = 3 + struct.calcsize("<" + "".join(DFReader.FORMAT_TO_STRUCT[c][0] for c in fmt))
        fmts[name] = DFReader.DFFormat(kind, name, length, fmt, cols)
        out.append(_packed(FMT, kind, length, name.encode(), fmt.encode(), cols.encode()))
    t_us = 5_000_000 + np.rint(rec.t * 1e6).astype(np.int64)
    # The truth is body (FRD here: the recording's own) to ENU; ATT holds it to NED, ZYX degrees.
    ypr = (ENU_FROM_NED.inv() * Rotation.from_quat(rec.quat[:, [1, 2, 3, 0]])).as_euler(
        "ZYX", degrees=True
    )
    for k in range(len(rec)):
        out.append(_packed(fmts["IMU"], int(t_us[k]), 0, *rec.gyr[k], *rec.acc[k]))
        if second_imu and not only_old:
            out.append(_packed(fmts["IMU"], int(t_us[k]), 1, *(rec.gyr[k] + 0.1), *rec.acc[k]))
        if second_imu:
            out.append(_packed(fmts["IMU2"], int(t_us[k]), *(rec.gyr[k] + 0.2), *rec.acc[k]))
        if k % 2 == 0:
            out.append(
                _packed(
                    fmts["MAG"], int(t_us[k]), 0, *np.rint(rec.mag[k] * 10).astype(int).tolist()
                )
            )
        if k % att_every == 0:
            y, p, r = ypr[k]
            out.append(_packed(fmts["ATT"], int(t_us[k]), 0.0, r, 0.0, p, 0.0, y))
    path.write_bytes(b"".join(out))
    return t_us


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    rec = synthetic.generate("slow-rotation", seed=2, duration_s=20.0)
    path = tmp_path_factory.mktemp("ardupilot") / "flight.bin"
    t_us = write_log(path, rec, second_imu=True)
    return rec, path, t_us


def test_reads_imu_mag_and_att_against_the_truth(flight):
    rec, path, t_us = flight
    assert formats.detect(path) == "ardupilot"
    got = formats.read(path)
    np.testing.assert_array_equal(got.meta["t_ns"], t_us * 1000)
    f32 = np.float32  # the log stores float32: exactly what pymavlink packed
    np.testing.assert_array_equal(got.gyr, rec.gyr.astype(f32))
    np.testing.assert_array_equal(got.acc, rec.acc.astype(f32))
    # MAG every 2nd sample, in whole milligauss, held: each odd sample holds the one before.
    np.testing.assert_allclose(got.mag[::2], np.rint(rec.mag[::2] * 10) / 10, atol=1e-9)
    np.testing.assert_array_equal(got.mag[1::2], got.mag[::2][: len(got.mag[1::2])])
    # The reference equals the truth where ATT was logged (every 4th sample), slerped between,
    # and is NaN after the last ATT.
    ok = np.isfinite(got.quat[:, 0])
    assert ok.sum() == len(rec) - 3 and not ok[-3:].any()
    q_got = Rotation.from_quat(got.quat[ok][:, [1, 2, 3, 0]])
    err = (q_got.inv() * Rotation.from_quat(rec.quat[ok][:, [1, 2, 3, 0]])).magnitude()
    assert np.max(err[::4]) < 1e-5 and np.max(err) < np.deg2rad(0.1)


def test_instances_both_spellings_and_a_missing_one(flight, tmp_path):
    rec, path, _ = flight
    old = tmp_path / "old.bin"  # an older log: the second IMU is message IMU2
    write_log(
        old, synthetic.generate("static", seed=0, duration_s=2.0), second_imu=True, only_old=True
    )
    static = synthetic.generate("static", seed=0, duration_s=2.0)
    np.testing.assert_array_equal(
        formats.read(old, instance=1).gyr, (static.gyr + 0.2).astype(np.float32)
    )
    # Where IMU carries its instance in field I, that is the one read (IMU2 is not mixed in).
    np.testing.assert_array_equal(
        formats.read(path, instance=1).gyr, (rec.gyr + 0.1).astype(np.float32)
    )
    with pytest.raises(
        ValueError,
        match=r"flight\.bin: no IMU instance 2 .*it has: ATT, IMU2, IMU\[0\], IMU\[1\], MAG\[0\]\)",
    ):
        formats.read(path, instance=2)


def test_replay_scores_against_att(flight):
    _, path, _ = flight
    result = runner.replay_log(str(path), progress=False)
    assert result.errors_deg is not None and result.errors_deg["inclination"] < 2.0


def test_bad_log_is_one_line(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\x00" * 64)
    with pytest.raises(
        ValueError, match=r"bad\.bin: no IMU instance 0 .*it has: no IMU, MAG or ATT"
    ):
        formats.read(bad)
