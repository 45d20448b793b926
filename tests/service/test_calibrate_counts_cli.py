"""`orient calibrate --gyro` on bad imu_tk-style files: one line naming the file and the line."""

import numpy as np

from service.cli import main


def _table(path, rows):
    np.savetxt(path, rows, fmt="%.7e")


def _error(capsys) -> str:
    out = capsys.readouterr()
    return " ".join((out.out + out.err).split())


def test_missing_gyro_file(tmp_path, capsys):
    acc = tmp_path / "acc.mat"
    _table(acc, np.column_stack([np.arange(20) / 100, np.full((20, 3), 32768.0)]))
    assert (
        main(
            [
                "calibrate",
                str(acc),
                "--gyro",
                str(tmp_path / "gyro.mat"),
                "-o",
                str(tmp_path / "c.toml"),
            ]
        )
        != 0
    )
    assert "gyro.mat: no such file" in _error(capsys)


def test_a_bad_cell_is_named_by_file_line_and_column(tmp_path, capsys):
    acc, gyr = tmp_path / "acc.mat", tmp_path / "gyro.mat"
    rows = np.column_stack([np.arange(20) / 100, np.full((20, 3), 32768.0)])
    _table(acc, rows)
    _table(gyr, rows)
    lines = gyr.read_text().splitlines()
    lines[6] = lines[6].replace("3.2768000e+04", "nope", 1)
    gyr.write_text("\n".join(lines) + "\n")
    assert main(["calibrate", str(acc), "--gyro", str(gyr), "-o", str(tmp_path / "c.toml")]) != 0
    assert "gyro.mat, line 7, column 2 (gyro x): 'nope' is not a number" in _error(capsys)


def test_gyro_stamps_that_do_not_overlap(tmp_path, capsys):
    acc, gyr = tmp_path / "acc.mat", tmp_path / "gyro.mat"
    _table(acc, np.column_stack([np.arange(20) / 100, np.full((20, 3), 32768.0)]))
    _table(gyr, np.column_stack([100 + np.arange(20) / 100, np.full((20, 3), 32768.0)]))
    assert main(["calibrate", str(acc), "--gyro", str(gyr), "-o", str(tmp_path / "c.toml")]) != 0
    assert "gyro.mat: its stamps do not overlap" in _error(capsys)
