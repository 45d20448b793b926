"""A first start's kernel compile, split into parts that two processes run at the same time.

Compiling `_kernel.run` from an empty cache is ~20 CPU-s of numba's own work (typing, lowering to
LLVM, optimising), spread over the ~45 kernels it calls and its own ~3.5: numba compiles each
kernel `run` calls, with what that one calls, while it types `run`, one after the other on one
core. numba caches each kernel in its own file and loads a callee from there when another process
has compiled it first, so the callees can be compiled in two processes at once (`LANES`): lane
"beside" then "block" in a second process, "main" then "direct" in this one; then `run` compiles
here and loads the rest from the cache. "block" (`_block_update`, whose compile links and
optimises the code of every callee it has) needs "beside" and "main" cached first.

Each lane kernel is compiled for the argument types `run` calls it with, built from its
parameters' names (`_arg_types`; any other name is a float64). Best effort: a kernel whose
signature changed is compiled again when `run` is typed, never wrongly (numba types each call by
its own arguments), and `tests/service/test_fast_start.py` says which lane kernel `run` compiled
again.
"""

from __future__ import annotations

import inspect

# The work in four parts, CPU-s, each with what it calls (`benchmarks/startup.py --compile`
# measures them, each alone; on a 2-core AMD EPYC host: beside 11.4 / block 3.9 / main 8.7 /
# direct 7.1, then `run` 3.6; another host gave 5.9 / 3.5 / 5.2 / 3.9 / 2.8: read them as
# shares). A second process compiles "beside" then, once this
# one has cached "main" (which holds the block update's other callees), "block"; this one
# compiles "main", then "direct" (the rest of what `run` calls), then `run` with every part
# cached. The second process also imports numba and the estimator (~1 s) before it starts.
LANES = {
    "beside": (
        "_gravity_update",  # 2.5 (with _prior_pair, _update_1, _horizontal_rows, _rows_to_front)
        "_advance_kinematics",  # 1.7 (_rows_transition)
        "_propagate",  # 1.6 (process_noise, _tilt_consider_lowpass)
        "_rest_update",  # 0.5
        "_steady_gravity",  # 0.4
    ),
    "main": (  # the block update's other callees
        "_tilt_consistency",  # 1.6 (_tilt_disagreement, _lp_vertical, _report_disagreement)
        "_inject",  # 1.0
        "_mag_update",  # 1.0 (a "beside" kernel, here for the balance)
        "_store_std",  # 0.6
        "_relevel",  # 0.6 (_level_onto, _restart_horizontal)
        "_rec_end",  # 0.4
        "_condition_covariance",  # 0.2
        "_rec_begin",  # 0.2
        "_reset_block",  # 0.3 (_start_rw)
        "nx_used",  # 0.1
    ),
    "block": (  # after "beside" and "main"
        "_block_update",  # 1.6: linking, optimising and building its callees' code, mostly
        "_detect_rest",  # 0.7
    ),
    "direct": (  # what else `run` calls
        "_before_start",  # 1.2 (_rec_start, _store_packed, _output, _output_none)
        "_start",  # 1.2 (_init_covariance, _heading_from_mag)
        "_integrate_gyro",  # 0.5
        "_integrate_force",  # 0.3
        "_heading_start",  # 0.3
        "rest_params",  # 0.3
        "_check",  # 0.2
        "_gap",  # 0.1
        "_hold_attitude",  # 0.2
        "_accumulate_mag",  # 0.1
        "tilt_consider_var",
        "heading_consider_var",
    ),
}


def _arg_types() -> dict:
    """numba types by parameter name, as `run` passes them (`f` is `_layout.FILTER_DTYPE`'s
    1-element array: st, blk and cache are its records, x and h its work arrays)."""
    import numpy as np
    from numba import typeof, types

    run_args = run_args_types()
    rec = run_args[1].dtype
    out = run_args[7]
    work = rec.typeof("work")
    f8, i8, b1 = types.float64, types.int64, types.boolean
    return {
        "f": run_args[1],
        "rp": typeof(_kernel_rest_params()),
        "has_mag": b1,
        "st": rec.typeof("state"),
        "blk": rec.typeof("block"),
        "cache": rec.typeof("cache"),
        "x": work.typeof("x"),
        "h": work.typeof("h"),
        "p": typeof(np.zeros(1)),
        "rec": typeof(np.zeros((1, 1))),
        "rec_n": typeof(np.zeros(1, np.int64)),
        "r": types.UniTuple(f8, 9),
        "i": i8,
        "nx": i8,
        "want_rec": b1,
        "out": out,
        "flags": i8,
        "a_ok": b1,
        "m_ok": b1,
        "steady": b1,
    }


def _kernel_rest_params():
    """A `_kernel.RestParams` of float64 (`rest_params`' return type), without compiling it."""
    from ._kernel import RestParams

    return RestParams(*[0.0] * len(RestParams._fields))


def signature(name: str, arg_types: dict | None = None) -> tuple:
    """The argument types `run` calls kernel `name` (in `_kernel`) with."""
    from numba import types

    from . import _kernel

    arg_types = _arg_types() if arg_types is None else arg_types
    params = inspect.signature(getattr(_kernel, name).py_func).parameters
    return tuple(arg_types.get(a, types.float64) for a in params)


def compile_lane(name: str) -> list[str]:
    """Compile (or load from the cache) the kernels of lane `name`; the names that failed (a
    signature that no longer holds: `run` compiles those itself)."""
    from . import _kernel

    arg_types = _arg_types()
    failed = []
    for kernel in LANES[name]:
        try:
            getattr(_kernel, kernel).compile(signature(kernel, arg_types))
        except Exception:  # numba's typing errors have no common base worth naming here
            failed.append(kernel)
    return failed


def run_args_types() -> tuple:
    """The argument types `OrientationFilter` calls `_kernel.run` with."""
    import numpy as np
    from numba import typeof

    from ._layout import FILTER_DTYPE

    f8 = np.zeros(1)
    m3 = np.zeros((1, 3))
    out = (m3, m3, m3, np.zeros((1, 6)), np.zeros(1, bool), np.zeros(1, np.uint8))
    args = (f8, np.zeros(1, FILTER_DTYPE), f8, m3, m3, m3, True, out, np.zeros((1, 1)))
    return tuple(typeof(a) for a in (*args, np.zeros(3, np.int64), False))


def is_cached(dispatcher, arg_types: tuple) -> bool:
    """Whether numba's cache holds `dispatcher` compiled for `arg_types`, without loading it.
    False when it cannot tell."""
    try:
        cache = dispatcher._cache
        key = cache._index_key(arg_types, dispatcher.targetctx.codegen())
        return cache._cache_file._load_index().get(key) is not None
    except Exception:  # numba's private cache API moved: compile in one lane, as before
        return False


def run_is_cached() -> bool:
    """Whether numba's cache holds `_kernel.run` (for `run_args_types`), without loading it."""
    from ._kernel import run

    return is_cached(run, run_args_types())
