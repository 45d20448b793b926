"""The start-up compile's helper processes never outlive the command that started them."""

import dataclasses
import subprocess
import sys

import pytest

from service.kernels import Helpers


def _sleeper() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])


def test_closing_kills_the_helpers_still_running_and_one_started_after_it_at_once():
    helpers = Helpers()
    early = _sleeper()
    helpers.append(early)
    helpers.close()
    assert early.poll() is not None  # killed and reaped
    late = _sleeper()  # its start raced the close (a Ctrl-C as the compiling thread spawns it)
    helpers.append(late)
    assert late.wait(timeout=10) != 0  # killed, not left to sleep its minute


def test_a_helper_that_ended_by_itself_is_reaped_not_killed():
    helpers = Helpers()
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait(timeout=30)
    helpers.append(done)
    helpers.close()
    assert done.returncode == 0


def _log(path, scenario: str, mag: bool):
    from replay import formats
    from replay.synthetic import generate

    rec = generate(scenario, seed=3, duration_s=3.0, rate_hz=200.0)
    formats.write(path, rec if mag else dataclasses.replace(rec, mag=None))
    return path


def test_a_log_s_first_samples_say_whether_it_has_a_magnetometer(tmp_path):
    from replay.batch import ReplayOptions, starts_with_mag

    with_mag = _log(tmp_path / "9d.csv", "slow-rotation", mag=True)
    without = _log(tmp_path / "6d.csv", "slow-rotation", mag=False)
    options = ReplayOptions()
    assert starts_with_mag(str(with_mag), options)
    assert not starts_with_mag(str(without), options)
    mcap = _log(tmp_path / "9d.mcap", "slow-rotation", mag=True)
    assert starts_with_mag(str(mcap), options)
    # read with the replay's own options: a magnetometer topic the log lacks is refused here
    with pytest.raises(ValueError, match="/nope"):
        starts_with_mag(str(mcap), ReplayOptions(mag_topic="/nope"))


def test_a_first_replay_of_a_log_without_magnetometer_skips_the_hard_iron_compile(monkeypatch):
    from estimator import hard_iron, lanes
    from service import kernels

    monkeypatch.setattr(lanes, "run_is_cached", lambda: True)
    monkeypatch.setattr(hard_iron, "kernel_is_cached", lambda: False)  # a first run
    loads = []
    monkeypatch.setattr(kernels, "load", lambda *a, **k: loads.append(a) or 1.0)
    asked = []

    def has(answer):
        return lambda: asked.append(answer) or answer

    assert kernels.before_estimating("orient replay", {}, True, has(False)) is None
    assert loads == [] and asked == [False]
    assert kernels.before_estimating("orient replay", {}, True, has(True)) == 1.0
    assert len(loads) == 1
    # --no-mag, or the estimate switched off: not asked
    assert kernels.before_estimating("orient replay", {}, False, has(True)) is None
    assert kernels.before_estimating("orient replay", {"hard_iron": False}, True, has(True)) is None
    assert asked == [False, True]
    # the hard-iron kernel cached: the log is not read ahead
    monkeypatch.setattr(hard_iron, "kernel_is_cached", lambda: True)
    assert kernels.before_estimating("orient replay", {}, True, has(True)) is None
    assert asked == [False, True]


def test_a_first_replay_says_what_is_wrong_with_the_log_before_compiling(tmp_path):
    import os

    bad = tmp_path / "bad.csv"
    bad.write_text("t,gyr_x,gyr_y\n0.0,1,2\n")  # no accelerometer columns
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache")}
    out = subprocess.run(
        [sys.executable, "-m", "service.cli", "replay", str(bad)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert out.returncode == 2, out.stderr
    assert "compiling" not in out.stderr
    assert str(bad) in out.stderr and len(out.stderr.strip().splitlines()) == 1
