"""An optional part missing is one line naming the extra to install; a SIGTERM while the daemon is
still importing (the first second) is a clean stop, exit 0."""

from __future__ import annotations

import sys
import time

import pytest

from replay import synthetic
from replay.formats.csv import write_csv
from service.cli import main
from tests.service.daemon_helpers import DaemonProcess


def test_calibrate_without_the_calibration_extra_names_it(tmp_path, monkeypatch, capsys):
    log = tmp_path / "still.csv"
    write_csv(log, synthetic.generate("static", seed=1, duration_s=2.0))
    for name in [m for m in sys.modules if m.startswith("estimator.calibration.")]:
        if name.rsplit(".", 1)[1] in ("fit", "posterior"):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "jax", None)  # import jax -> ModuleNotFoundError
    assert main(["calibrate", str(log), "-o", str(tmp_path / "cal.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "orient-imu[calibration]" in err[0] and "jax" in err[0]


def test_replay_plot_without_matplotlib_names_the_plot_extra(tmp_path, monkeypatch, capsys):
    log = tmp_path / "r.csv"
    write_csv(log, synthetic.generate("static", seed=1, duration_s=2.0))
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code = main(["replay", str(log), "--plot", str(tmp_path / "p.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "orient-imu[plot]" in err[0]


@pytest.mark.parametrize("after_s", [0.3, 0.6, 0.9])
def test_sigterm_while_starting_exits_0(tmp_path, after_s):
    # From the first line of ours on (main()); the interpreter's own start before it (~0.1 s)
    # is beyond any handler. systemd counts a SIGTERM death as a clean stop anyway.
    with DaemonProcess(tmp_path) as d:
        time.sleep(after_s)
        code, _ = d.stop()
    assert code == 0, d.log()
