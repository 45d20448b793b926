"""Keep numba's on-disk kernel cache honest.

numba decides whether a cached kernel is still valid from the stamp of the kernel's own source file
only. Ours inline helpers from `_scalar.py` and freeze the index constants of `_layout.py`, so an
update touching only those (a `git pull` on an editable install) would keep running the old
machine code, reading the wrong state slots without an error. Before any kernel is loaded, this
compares a hash of every file the kernels are built from with the one stored beside the cache and,
when they differ, removes those modules' cache files so numba compiles afresh.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_SOURCES = (
    "_scalar.py",
    "_layout.py",
    "params.py",
    "_kernel.py",
    "_backward_pass.py",
    "_rotation_kernels.py",
    "hard_iron.py",
    "_jit_cache.py",  # the options the kernels are built with
)
_STAMP = "orient-kernels.stamp"


def _digest(folder: Path, sources: tuple[str, ...]) -> str:
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for name in sources:
        h.update((folder / name).read_bytes())
    return h.hexdigest()


def _cache_dirs(folder: Path) -> list[Path]:
    """Where numba keeps `folder`'s modules' cache: under NUMBA_CACHE_DIR if set, else beside
    them."""
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root:
        return [folder / "__pycache__"]
    try:  # numba names the folder after the sources' folder and a hash of its path
        from numba.core.caching import _CacheLocator

        return [Path(root) / _CacheLocator.get_suitable_cache_subpath(str(folder / "x.py"))]
    except (ImportError, AttributeError):  # older numba: the path itself
        return [Path(root) / str(folder).lstrip(os.sep)]


def refresh(folder: Path = _HERE, sources: tuple[str, ...] = _SOURCES) -> None:
    """Drop the cached kernels of `sources` (files in `folder`; the estimator's by default) when
    any of those files changed since they were compiled (best effort: never raises). Another
    package whose kernels inline code from a second file calls it for its own folder.

    A cache folder that does not exist yet is created with the stamp: otherwise the next process
    would find the kernels a first one compiled there without a stamp, and drop them (a first
    daemon start's second process dropped the first's)."""
    try:
        digest = _digest(folder, sources)
        for d in _cache_dirs(folder):
            stamp = d / _STAMP
            if stamp.is_file() and stamp.read_text() == digest:
                continue
            if d.is_dir():
                for name in sources:
                    for f in d.glob(f"{name[:-3]}.*.nb[ic]"):
                        f.unlink(missing_ok=True)
            else:
                d.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest)
    except OSError:
        pass  # a read-only install: its cache was built with its own sources


# numba's own options for its internal functions: no CPython wrapper, no C-callable wrapper
_INTERNAL = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}


@functools.cache
def _dispatcher_classes():
    """numba's CPU dispatcher, with calls from other kernels typed by argument type, not value;
    and the same for a kernel built without a Python entry point, where a call from Python
    raises instead of jumping into code that has none (a crash)."""
    from numba.core import types
    from numba.core.registry import CPUDispatcher

    class OneTypePerArgument(CPUDispatcher):
        # numba types a constant argument (0, X_V, True) by its value and compiles the callee
        # once per value, with everything the callee calls: `_horizontal_rows` was compiled 4
        # times, `_update_1`, `_prior_pair` and `_rows_transition` twice. Typed by argument type,
        # each kernel is compiled once.
        def get_call_template(self, args, kws):
            args = tuple(types.unliteral(a) for a in args)
            kws = {k: types.unliteral(v) for k, v in kws.items()}
            return super().get_call_template(args, kws)

    class InternalKernel(OneTypePerArgument):
        def __call__(self, *args, **kws):
            raise TypeError(
                f"{self.py_func.__qualname__} is called only from other kernels "
                "(built without a Python entry point); `@kernel(python=True)` gives it one"
            )

    class InlinedByLLVM(InternalKernel):
        # compiled once, as a kernel of its own, and marked for LLVM to inline wherever it is
        # linked in: the caller's machine code is as with numba's inlining, but numba types and
        # lowers the body once, not inside each caller (where its IR is copied, typed and
        # lowered again). The mark goes into the code callers link, so into the cache too.
        def add_overload(self, cres):
            name = cres.fndesc.mangled_name
            for fn in cres.library._get_module_for_linking().functions:
                if fn.name == name and not fn.is_declaration:
                    fn.add_function_attribute("alwaysinline")
            super().add_overload(cres)

    return OneTypePerArgument, InternalKernel, InlinedByLLVM


def kernel(fn=None, *, python=None, **options):
    """`numba.njit(cache=True, **options)`, compiled once per argument types, not values.

    Use as `@kernel` or `@kernel(inline="always")`. A kernel named `_private` is called only from
    other kernels, so it is built without the two entry points numba adds for calls from Python
    and C (each compiled, optimised and cached with it: ~1.7 of a first start's ~18 CPU-s over the
    filter's ~40 kernels); `python=True` keeps them for a private kernel Python calls, and a call
    from Python to one without them raises TypeError.

    `inline="llvm"` (a private kernel only): compiled once, as its own kernel (so it can compile
    beside its caller, in another process: `estimator.lanes`), and inlined by LLVM into every
    kernel that calls it, as `inline="always"` inlines it in numba's IR."""
    from numba import njit

    def wrap(f):
        from_python = not f.__name__.startswith("_") if python is None else python
        by_llvm = options.get("inline") == "llvm"
        if by_llvm and from_python:
            raise ValueError(f'{f.__qualname__}: inline="llvm" is for a private kernel only')
        opts = {**options, "inline": "never"} if by_llvm else options
        opts = opts if from_python else {**opts, **_INTERNAL}
        d = njit(cache=True, **opts)(f)
        # the same dispatcher and cache; only call typing (and, internal, calls from Python) differ
        d.__class__ = _dispatcher_classes()[2 if by_llvm else int(not from_python)]
        return d

    return wrap if fn is None else wrap(fn)
