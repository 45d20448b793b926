"""Code run in a fresh Python process that counts the kernels numba compiles there: whether a
kernel came from numba's disk cache or was compiled again."""

import subprocess
import sys
from pathlib import Path

_COUNTING = (
    "from numba.core import event\n"
    "n = []\n"
    "class L(event.Listener):\n"
    "    def on_start(self, ev): n.append(1)\n"
    "    def on_end(self, ev): pass\n"
    "event.register('numba:compile', L())\n"
)


def run_counting_compiles(root: Path, env: dict, code: str, result: str) -> str:
    """Run `code` in `root` with `env`, then print `result` (a Python expression) and how many
    kernels the process compiled: "<result> <count>"."""
    return subprocess.run(
        [sys.executable, "-c", f"{_COUNTING}{code}\nprint({result}, len(n))"],
        cwd=root, env=env, capture_output=True, text=True, check=True, timeout=300,
    ).stdout.strip()  # fmt: skip
