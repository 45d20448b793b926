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
    import estimator.calibration as package

    for name in ("fit", "posterior"):  # imported by an earlier test: make `import` run again
        monkeypatch.delitem(sys.modules, f"estimator.calibration.{name}", raising=False)
        monkeypatch.delattr(package, name, raising=False)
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


def _wait_until_mapped(pid: int, name: str, timeout: float = 30.0) -> None:
    """Until the process has `name` (a shared library) mapped: it is importing by then."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/maps") as f:
                if name in f.read():
                    return
        except OSError:
            return
        time.sleep(0.005)
    raise AssertionError(f"{name} never loaded")


@pytest.mark.parametrize("library", ["_multiarray_umath", "llvmlite", "libzmq"])
def test_sigterm_while_importing_exits_0(tmp_path, library):
    # Signalled when numpy, numba's LLVM or ZeroMQ is being loaded (all of them in main(), before
    # the daemon's own handler): a machine's load moves these moments, not the order.
    with DaemonProcess(tmp_path) as d:
        _wait_until_mapped(d.proc.pid, library)
        code, _ = d.stop()
    assert code == 0, d.log()
