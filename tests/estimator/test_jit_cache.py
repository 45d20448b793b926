"""A change to a helper module the kernels inline is never hidden by numba's disk cache."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ESTIMATOR = Path(__file__).resolve().parents[2] / "estimator"


def run(root: Path, cache_dir: Path | None) -> str:
    code = "from estimator import rotation as r; print(r.multiply([0, 1, 0, 0], [0, 0, 1, 0]))"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    ).stdout.strip()


@pytest.mark.parametrize("cache", ["beside the sources", "under NUMBA_CACHE_DIR"])
def test_editing_scalar_helpers_recompiles_the_kernels(tmp_path, cache):
    # numba keeps its cache beside the sources unless NUMBA_CACHE_DIR names another root (a
    # read-only install, a container): the stamp must follow the cache to either place.
    cache_dir = tmp_path / "numba-cache" if cache == "under NUMBA_CACHE_DIR" else None
    shutil.copytree(ESTIMATOR, tmp_path / "estimator", ignore=shutil.ignore_patterns("__pycache__"))
    assert run(tmp_path, cache_dir) == "[0. 0. 0. 1.]"  # x ⊗ y = z, and now cached on disk
    # Where Python writes no bytecode (PYTHONDONTWRITEBYTECODE), __pycache__ did not exist when the
    # first run checked the cache, so no stamp was written and the second run recompiles anyway.
    # Run once more so that the stamp is there and the next run would load the cached kernels:
    # only then can the edit below be hidden by the cache, which is what this test is about.
    assert run(tmp_path, cache_dir) == "[0. 0. 0. 1.]"
    # The stamp sits beside the cache files, wherever numba put them.
    where = tmp_path / "estimator" / "__pycache__" if cache_dir is None else cache_dir
    stamps = list(where.rglob("orient-kernels.stamp"))
    assert len(stamps) == 1 and list(stamps[0].parent.glob("_rotation_kernels.*.nbi"))
    scalar = tmp_path / "estimator" / "_scalar.py"
    text = scalar.read_text()
    wrong = text.replace(
        "aw * bz + ax * by - ay * bx + az * bw", "aw * bz - ax * by + ay * bx + az * bw"
    )
    assert wrong != text
    scalar.write_text(wrong)  # only the inlined helper changes, not _rotation_kernels.py
    assert run(tmp_path, cache_dir) == "[ 0.  0.  0. -1.]"
