"""What the command line does first, so that a replay or the daemon starts sooner."""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path


def blas_without_scipy_linalg() -> None:
    """Let numba find SciPy's BLAS without importing all of `scipy.linalg` (best effort).

    The first kernel a process loads or compiles makes numba check that a BLAS is there with
    `import scipy.linalg.cython_blas`, which runs `scipy.linalg`'s `__init__` (its whole API,
    SciPy's array-API layer, NumPy's f2py and testing): 0.3-0.5 s of a 2 s `orient replay`, for
    a module that takes 7 ms to load alone. Our kernels call no BLAS; numba would find its
    functions through this module (`sys.modules["scipy.linalg.cython_blas"]`) if one did. For
    the command line's processes only: a later `import scipy.linalg` works as ever, but that
    package then has no `cython_blas` attribute (`from scipy.linalg import cython_blas` works)."""
    name = "scipy.linalg.cython_blas"
    if name in sys.modules or "scipy.linalg" in sys.modules:
        return
    try:
        spec = importlib.util.find_spec("scipy")
        if spec is None or not spec.submodule_search_locations:
            return
        folder = Path(next(iter(spec.submodule_search_locations))) / "linalg"
        path = next(
            (folder / f"cython_blas{s}" for s in importlib.machinery.EXTENSION_SUFFIXES
             if (folder / f"cython_blas{s}").is_file()),
            None,
        )  # fmt: skip
        if path is None:
            return
        blas = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(blas)
        blas.loader.exec_module(module)
        sys.modules[name] = module
    except Exception:  # another SciPy layout: numba imports scipy.linalg itself, as before
        sys.modules.pop(name, None)


def numba_messages_plain() -> None:
    """Have numba build its typing messages without terminal colours (before numba is imported).

    While it types a call numba tries each candidate implementation in turn and formats a message
    for every one that does not fit, whether or not it is ever shown; with colorama installed each
    piece of a message sets up and tears down colorama's stream wrappers: ~46,000 times, ~0.4 CPU-s
    of a first start's compile. A user's own setting wins."""
    os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")
