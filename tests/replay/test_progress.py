"""The single-log replay's progress bar: drawn on a terminal (a real pty), silent when piped."""

import os
import pty
import subprocess
import sys
from pathlib import Path

from replay import formats, synthetic

ROOT = Path(__file__).resolve().parents[2]


def _log(tmp_path) -> Path:
    rec = synthetic.generate("slow-rotation", seed=0, duration_s=20.0)
    path = tmp_path / "log.csv"
    formats.write(path, rec)
    return path


def _run(args, tty: bool) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="100", TERM="xterm")
    env.pop("NO_COLOR", None)
    cmd = [sys.executable, "-c", "from service.cli import main; raise SystemExit(main())", *args]
    if not tty:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        return out.stdout + out.stderr
    leader, follower = pty.openpty()
    proc = subprocess.Popen(cmd, env=env, stdin=follower, stdout=follower, stderr=follower)
    os.close(follower)
    chunks = []
    while True:
        try:
            data = os.read(leader, 65536)
        except OSError:  # the child closed its end
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(timeout=300) == 0
    os.close(leader)
    return b"".join(chunks).decode("utf-8", "replace")


def test_a_single_log_shows_a_bar_on_a_terminal_and_nothing_when_piped(tmp_path):
    log = str(_log(tmp_path))
    piped = _run(["replay", log], tty=False)
    assert "samples" in piped  # the summary table
    assert "\x1b[?25l" not in piped and "\r" not in piped  # no live bar, no redraws
    shown = _run(["replay", log], tty=True)
    # rich hides the cursor while a live bar is drawn and redraws it in place
    assert "\x1b[?25l" in shown
    assert "replay" in shown.split("samples over")[0]  # the bar's label, before the summary
