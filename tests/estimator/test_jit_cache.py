"""A change to a helper module the kernels inline is never hidden by numba's disk cache."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.compiles import run_counting_compiles

ESTIMATOR = Path(__file__).resolve().parents[2] / "estimator"


def run(root: Path, env: dict) -> str:
    """x ⊗ y as the kernels compute it, and how many kernels the process compiled."""
    return run_counting_compiles(
        root, env, "from estimator import rotation as r", "r.multiply([0, 1, 0, 0], [0, 0, 1, 0])"
    )


@pytest.mark.parametrize("where", ["beside the sources", "NUMBA_CACHE_DIR"])
def test_editing_scalar_helpers_recompiles_the_kernels(tmp_path, where):
    shutil.copytree(ESTIMATOR, tmp_path / "estimator", ignore=shutil.ignore_patterns("__pycache__"))
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    if where == "NUMBA_CACHE_DIR":
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    first = run(tmp_path, env)  # x ⊗ y = z, and now cached on disk
    assert first.startswith("[0. 0. 0. 1.] ") and first != "[0. 0. 0. 1.] 0"
    # the cache folder did not exist when the first run checked it: it was created with the
    # stamp, so the second run loads the cached kernels (and the edit below could be hidden)
    assert run(tmp_path, env) == "[0. 0. 0. 1.] 0"
    stamps = list(tmp_path.glob("**/orient-kernels.stamp"))
    assert len(stamps) == 1
    assert (stamps[0].parent.parent == tmp_path / "estimator") == (where != "NUMBA_CACHE_DIR")
    scalar = tmp_path / "estimator" / "_scalar.py"
    text = scalar.read_text()
    wrong = text.replace(
        "aw * bz + ax * by - ay * bx + az * bw", "aw * bz - ax * by + ay * bx + az * bw"
    )
    assert wrong != text
    scalar.write_text(wrong)  # only the inlined helper changes, not _rotation_kernels.py
    assert run(tmp_path, env).startswith("[ 0.  0.  0. -1.] ")


def test_a_kernel_built_for_other_kernels_refuses_a_call_from_python():
    # built without a Python entry point: a call from Python must raise, not jump into nothing
    from estimator import _kernel
    from estimator._layout import FILTER_DTYPE

    f = np.zeros(1, FILTER_DTYPE)
    with pytest.raises(TypeError, match="called only from other kernels"):
        _kernel._reset_block(f[0]["block"])


_MODULE = """
import numpy as np
from estimator._jit_cache import kernel

@kernel(inline="llvm")
def _fma_step(s, x):
    return 0.5 * s + x * x

@kernel
def outer(a):
    s = 0.0
    for i in range(a.shape[0]):
        s = _fma_step(s, a[i])
    return s
"""

_PROBE = """
import re, sys
import numpy as np
from numba import types
import llvm_inline_mod as m
if sys.argv[1] == "callee":  # as a lane: only the callee, into the cache
    m._fma_step.compile((types.float64, types.float64))
    print("cached")
else:
    print(m.outer(np.array([1.0, -2.0, 3.0])))
    ir = m.outer.inspect_llvm(m.outer.signatures[0])
    body = re.search(r"define [^\\n]*5outer[^\\n]*\\{(.*?)\\n\\}", ir, re.S).group(1)
    print("calls", len(re.findall(r"call [^@]*@\\"?[\\w.$]*_fma_step", body)))
    cres = next(iter(m._fma_step.overloads.values()))
    fn = [f for f in cres.library._get_module_for_linking().functions
          if f.name == cres.fndesc.mangled_name][0]
    print(any(b"alwaysinline" in a for a in fn.attributes))
"""


@pytest.mark.parametrize("callee", ["compiled here", "loaded from the cache"])
def test_a_kernel_inlined_by_llvm_is_compiled_once_and_leaves_no_call(tmp_path, callee):
    # inline="llvm": the kernel is its own (cached) kernel, and LLVM inlines it into a caller,
    # also when the caller links it from the cache (a first start's lanes)
    (tmp_path / "llvm_inline_mod.py").write_text(_MODULE)
    root = ESTIMATOR.parent
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(root)])

    def probe(what):
        return subprocess.run(
            [sys.executable, "-c", _PROBE, what], cwd=tmp_path, env=env,
            capture_output=True, text=True, check=True, timeout=300,
        ).stdout.split("\n")  # fmt: skip

    if callee == "loaded from the cache":
        assert probe("callee")[0] == "cached"
    value, calls, marked = probe("outer")[:3]
    s = 0.0
    for x in (1.0, -2.0, 3.0):
        s = 0.5 * s + x * x
    assert float(value) == s
    assert calls == "calls 0"
    assert marked == "True"  # LLVM inlines a function this small anyway: the mark is the feature


def test_inline_by_llvm_is_refused_for_a_kernel_python_calls():
    from estimator._jit_cache import kernel

    with pytest.raises(ValueError, match="private kernel only"):
        kernel(inline="llvm")(lambda x: x)


def test_each_filter_kernel_is_compiled_for_one_signature(tmp_path):
    # A kernel called with other argument types from two places is compiled (and on a first
    # start, optimised and built) twice: `_update_1` was, once with its last argument given and
    # once left to its default (numba types an omitted argument as a type of its own). The
    # causal filter 6D and 9D in chunks, from an empty cache (a kernel loaded from the cache
    # shows none of its callees' compiles), in a fresh process.
    code = (
        "from numba.core.registry import CPUDispatcher\n"
        "from estimator import OrientationFilter, _kernel\n"
        "from replay.synthetic import generate\n"
        "rec = generate('slow-rotation', seed=1, duration_s=4.0, rate_hz=200.0)\n"
        "for mag in (None, rec.mag):\n"
        "    f = OrientationFilter(hard_iron=False)\n"
        "    for s in (slice(0, 300), slice(300, None)):\n"
        "        f.update(rec.t[s], rec.gyr[s], rec.acc[s], None if mag is None else mag[s])\n"
        "compiled = [d for d in vars(_kernel).values() if isinstance(d, CPUDispatcher)]\n"
        "print(sum(1 for d in compiled if d.overloads))\n"
        "for d in compiled:\n"
        "    if len(d.overloads) > 1:\n"
        "        print(d.py_func.__name__, len(d.overloads))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ESTIMATOR.parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    kernels, *twice = out.stdout.strip().splitlines()
    assert int(kernels) > 30  # the callees were compiled here, not loaded with `run`
    assert twice == [], f"compiled more than once: {twice}"
