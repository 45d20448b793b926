"""The compiled kernels at a command's start: loaded from numba's cache in ~1 s, or, on a first
start (an empty cache, or sources changed by an update), compiled in two or three processes at
once while this one shows what it is doing and answers Ctrl-C at any moment.

What a first start compiles, CPU-s on a 2-core AMD EPYC: the filter's kernel `run` and its ~45
callees ~36 (split in lanes over two processes, `estimator.lanes`), the hard-iron estimate's
kernel ~16 (a process of its own when a command will need it), the rotation kernels ~2.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections.abc import Callable

# What every helper process does first, as the command line's own process does
# (`service.fast_start`): ~0.4 CPU-s less of numba's typing messages, scipy.linalg not imported.
_PRELUDE = (
    "import sys; from service import fast_start as s; s.numba_messages_plain(); "
    "s.blas_without_scipy_linalg(); "
)


def helper(code: str, *args: str, talk: bool = False) -> subprocess.Popen | None:
    """A Python process running `code` (after `_PRELUDE`) with `args` as sys.argv[1:]; with
    `talk`, its stdin and stdout are pipes (text). None if it cannot start."""
    pipe = subprocess.PIPE if talk else subprocess.DEVNULL
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _PRELUDE + code, *args],
            stdin=pipe, stdout=pipe, stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
    except OSError:
        return None


def compile_in_lanes(helpers: list, then: str = "", args: tuple[str, ...] = ()) -> None:
    """When the filter's kernel is not in numba's cache: compile its callees in two processes at
    once (`estimator.lanes`). A second one (appended to `helpers`) compiles lane "beside", waits
    for this one's word that lane "main" is cached, compiles lane "block" (which needs both),
    says so, then runs `then` (Python, with `args` as sys.argv[1:]). This one compiles "main",
    gives the word, compiles "direct", then waits for "block": compiling `run` after this loads
    every lane from the cache. Nothing when cached. If the second process cannot start or fails,
    `run` compiles what is missing itself (one lane, as before)."""
    from estimator import lanes

    if lanes.run_is_cached():
        return
    code = (
        "from estimator.lanes import compile_lane; compile_lane('beside'); "
        "sys.stdin.readline(); compile_lane('block'); "
        "print('lane done', flush=True); " + then
    )
    second = helper(code, *args, talk=True)
    if second is not None:
        helpers.append(second)
    lanes.compile_lane("main")
    if second is not None:
        try:  # "main" is in the cache: the other process may compile "block"
            second.stdin.write("main done\n")
            second.stdin.close()
        except OSError:  # it has ended: `run` compiles what it left
            pass
    lanes.compile_lane("direct")
    if second is not None:
        second.stdout.readline()  # its lanes are in the cache ('' if it ended without: no matter)


def compile_hard_iron(helpers: list) -> subprocess.Popen | None:
    """When the hard-iron estimate's kernel is not in numba's cache: a process (appended to
    `helpers`) that compiles it into the cache (~16 CPU-s), beside this one's work; else None.
    Wait for it (`wait`) before the first update that uses it, which then loads it (~0.5 s)."""
    from estimator import hard_iron

    if hard_iron.kernel_is_cached():
        return None
    process = helper("from estimator.hard_iron import warm; warm()")
    if process is not None:
        helpers.append(process)
    return process


class Helpers(list):
    """The helper processes of one `load`: `close` kills those still running, and one appended
    after that (its start raced a Ctrl-C) is killed at once, so none outlives the command."""

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()
        self._closed = False

    def append(self, process: subprocess.Popen) -> None:
        with self._lock:
            super().append(process)
            if self._closed:
                process.kill()

    def close(self) -> None:
        with self._lock:
            self._closed = True
        for process in self:
            if process.poll() is None:
                process.kill()  # stopped, or slower than this process: its work is not needed
            process.wait()


class CompileCounter:
    """Counts the functions numba starts (`started`) and finishes (`count`) compiling in this
    process while it is entered."""

    def __enter__(self):
        from numba.core import event

        self.count = self.started = 0
        outer = self

        class Listener(event.Listener):
            def on_start(self, ev) -> None:
                outer.started += 1

            def on_end(self, ev) -> None:
                outer.count += 1

        self._listener = Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc) -> None:
        from numba.core import event

        event.unregister("numba:compile", self._listener)


def write_progress(line: str, tty: bool, end: bool = False) -> None:
    """A start-up progress line on stderr: rewritten in place on a terminal."""
    try:
        if tty:
            sys.stderr.write("\r" + line + "\x1b[K" + ("\n" if end else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (BlockingIOError, BrokenPipeError):
        pass


def load(
    work: Callable[[list], None],
    command: str,
    show: bool,
    expect: str,
    stopped: Callable[[], bool] = lambda: False,
) -> float | None:
    """Run `work(helpers)` (compiling or loading kernels; it appends the processes it starts to
    `helpers`) in a thread, while this one shows progress on stderr after 0.3 s (if `show`:
    "`command`: compiling ... (`expect`)") and answers signals: a KeyboardInterrupt here, or
    `stopped()` turning true (a signal handler's flag), ends the wait at once. Every helper still
    running then is killed. Returns the seconds taken, or None if stopped; re-raises what `work`
    raised."""
    tty = sys.stderr.isatty()
    done: list[BaseException | None] = []
    helpers = Helpers()

    def run() -> None:
        try:
            work(helpers)
            done.append(None)
        except BaseException as exc:  # re-raised in the calling thread
            done.append(exc)

    t0 = time.monotonic()
    worker = threading.Thread(target=run, name="orient-kernels", daemon=True)
    shown = False
    try:
        with CompileCounter() as compiled:
            worker.start()
            worker.join(0.3)  # a warm cache loads in about this: no progress line then
            next_line = time.monotonic()
            while worker.is_alive() and not stopped():
                if show and time.monotonic() >= next_line:
                    write_progress(
                        f"{command}: compiling the estimator's kernels ({expect})  "
                        f"{compiled.count} functions, {time.monotonic() - t0:.0f} s",
                        tty,
                    )
                    shown = True
                    next_line = time.monotonic() + (0.5 if tty else 5.0)
                worker.join(0.1)
        elapsed = time.monotonic() - t0
        if show and (shown or stopped()):
            write_progress(
                f"{command}: kernels ready in {elapsed:.1f} s"
                if not stopped()
                else f"{command}: stopped while compiling",
                tty,
                end=True,
            )
    except KeyboardInterrupt:
        if show:
            write_progress(f"{command}: stopped while compiling", tty, end=True)
        raise
    finally:
        helpers.close()
    if stopped():
        return None  # the compiling thread is a daemon thread: it ends with the process
    if done and done[0] is not None:
        raise done[0]
    return elapsed


def wait(process: subprocess.Popen | None) -> None:
    """Wait for a helper process (None: nothing to wait for)."""
    if process is not None:
        process.wait()


def warm_scoring() -> None:
    """Load (or compile) the rotation kernels a replay's scores and gyro-delay fit use; none of
    them is the filter's (run by the second lane process, off the first start's longest path)."""
    from replay import metrics, synthetic
    from replay.delay import fit_gyro_delay

    rec = synthetic.generate("slow-rotation", seed=0, duration_s=4.0)
    metrics.RmseAccumulator().add(rec.quat, rec.quat, rec.movement)
    try:
        fit_gyro_delay(rec.t, rec.gyr, rec.quat, rec.movement)
    except ValueError:  # too little motion to fit: the kernels are compiled by then
        pass


def before_estimating(
    command: str, params: dict, use_mag: bool = True, has_mag=None
) -> float | None:
    """Before `orient replay` or `orient demo` (`command`): on a first run (the filter's kernel,
    or the hard-iron estimate's when a magnetometer may be fused, not in numba's cache), compile
    them in lanes and a process of their own, with progress (`load`); returns its seconds, or
    None when all was cached (the command then loads them itself, ~1 s; a replay while its
    parser reads ahead). `has_mag()`, asked only when the hard-iron kernel is not cached: whether
    the log has a magnetometer (None: it may; a log without one then skips that ~16 CPU-s)."""
    from estimator import hard_iron, lanes
    from estimator.filter import HARD_IRON_DEFAULT
    from replay.runner import warm_up

    chosen = params.get("hard_iron", HARD_IRON_DEFAULT)
    with_hard_iron = use_mag and chosen is not False and chosen is not None
    hard_iron_missing = with_hard_iron and not hard_iron.kernel_is_cached()
    if hard_iron_missing and has_mag is not None:
        hard_iron_missing = has_mag()
    if lanes.run_is_cached() and not hard_iron_missing:
        return None

    def work(helpers: list) -> None:
        beside = compile_hard_iron(helpers) if hard_iron_missing else None
        compile_in_lanes(helpers, then="from service.kernels import warm_scoring; warm_scoring()")
        warm_up(params)  # `run`, every lane loaded from the cache
        wait(beside)

    return load(
        work, command, True,
        "first run only: ~20 s on 2 free cores, ~30 with a magnetometer; later runs ~1 s",
    )  # fmt: skip
