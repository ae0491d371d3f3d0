"""Drawing a stage's figures side by side in forked processes.

A figure costs matplotlib a few tenths of a second of pure Python (text layout, ticks,
the PNG encoder) and the figures of one stage are independent, so on a machine with a
free core they are drawn by ``workers`` processes: the parent imports matplotlib once and
forks, each process takes the next figure from a shared queue when it is free. Each figure
is drawn by the same code on the same inputs, so the PNG bytes do not depend on the number
of workers (tested). Not for MuJoCo's offscreen frames: a child forked after the parent
made an OpenGL context (Mesa's llvmpipe keeps worker threads) hangs in ``mjr_makeContext``,
so the report renders its still frame in its own process.

``VIL_FIGURE_WORKERS`` sets the number of workers (default: 2 where ``os.fork`` exists
and a CPU is idle when the drawing starts, else 1: a second process costs some CPU of its
own, a few tenths of a second, which buys nothing when every core is busy, e.g. with
``make reproduce`` running another stage beside this one; ``1`` draws in this process).
Only for code that starts no threads of its own (matplotlib with the Agg canvas, numpy): a
child of a process that ran a multi-threaded numba or OpenMP kernel must not run one (numba
kernels without ``parallel=True``, called from Python threads that have ended, are fine).
"""

from __future__ import annotations

import os
import pickle
import sys
import traceback
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

#: Environment variable: how many processes draw the figures of one stage.
WORKERS_ENV = "VIL_FIGURE_WORKERS"


class FigureWorkerError(RuntimeError):
    """A figure failed in a worker process (its message and traceback are carried over)."""


def figure_workers(n_figures: int) -> int:
    """How many processes draw ``n_figures`` figures (see the module docstring)."""
    raw = os.environ.get(WORKERS_ENV, "").strip()
    if raw:
        try:
            wanted = max(1, int(raw))
        except ValueError:
            wanted = 1
    else:
        wanted = 2 if _idle_cpus() >= 1 else 1
    if not hasattr(os, "fork"):
        wanted = 1
    return max(1, min(wanted, n_figures))


def _idle_cpus() -> int:
    """CPUs this process may use that no runnable task holds now (Linux: the running count
    of ``/proc/loadavg``, this process included); elsewhere every usable CPU but one."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cpus = cpus or 1
    try:
        with open("/proc/loadavg", encoding="ascii") as fh:
            running = int(fh.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return cpus - 1
    return cpus - running


def _take(queue: int) -> int | None:
    """The next job index from the shared queue (a pipe of one byte per job), or None."""
    b = os.read(queue, 1)  # one-byte reads from a pipe are atomic between processes
    return b[0] if b else None


def _drain(jobs: Sequence[Callable[[], Path]], queue: int) -> list[tuple[int, Path]]:
    done = []
    while (i := _take(queue)) is not None:
        done.append((i, jobs[i]()))
    return done


def _fork(work: Callable[[], object]) -> tuple[int, int]:
    """Run ``work`` in a forked child; return (pid, the read end of its result pipe). The
    child writes its result, or the exception it raised, pickled; then exits."""
    sys.stdout.flush()  # a child must not write what the parent had buffered
    sys.stderr.flush()
    rd, wr = os.pipe()
    pid = os.fork()
    if pid != 0:
        os.close(wr)
        return pid, rd
    os.close(rd)  # the child from here on: never return
    code = 0
    try:
        out: object = work()
    except BaseException as exc:  # everything goes back to the parent, as raised
        code, out = 1, exc
    try:
        try:
            data = pickle.dumps(out)
        except Exception:  # something that does not pickle: its text
            data = pickle.dumps(FigureWorkerError(f"{out!r}\n{traceback.format_exc()}"))
        with os.fdopen(wr, "wb") as fh:
            fh.write(data)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _collect(pid: int, rd: int) -> object:
    """Wait for the child ``pid``; its result, or the exception it raised (returned)."""
    with os.fdopen(rd, "rb") as fh:
        data = fh.read()
    os.waitpid(pid, 0)
    return pickle.loads(data) if data else FigureWorkerError("a worker process died")


def draw_all(jobs: Sequence[Callable[[], Path]]) -> list[Path]:
    """Run the figure ``jobs`` (each draws one figure, returns its path); return the paths
    in the order of ``jobs``. Each process takes the next job when it is free (put the
    costliest first). A failure in any of them is raised here once all ended."""
    workers = figure_workers(len(jobs))
    if workers <= 1 or len(jobs) > 255:
        return [job() for job in jobs]
    import matplotlib.backends.backend_agg  # imported once, inherited by the workers
    import matplotlib.figure  # noqa: F401

    queue, feed = os.pipe()
    os.write(feed, bytes(range(len(jobs))))
    os.close(feed)  # the queue ends once it is read empty
    children = [_fork(partial(_drain, jobs, queue)) for _ in range(1, workers)]
    results: dict[int, Path] = {}
    failure: BaseException | None = None
    try:
        results.update(_drain(jobs, queue))
    except BaseException as exc:
        failure = exc
    for pid, rd in children:
        got = _collect(pid, rd)
        if isinstance(got, BaseException):
            failure = failure or got
        else:
            results.update(got)  # type: ignore[call-overload]
    os.close(queue)
    if failure is not None:
        raise failure
    return [results[i] for i in range(len(jobs))]
