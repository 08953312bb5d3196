"""How many OpenMP threads a solve can use without waiting on the other processes of the machine,
and what worker processes start with (one thread, Ctrl-C left to their parent).

Crocoddyl splits each pass over the knots between `problem.nthreads` threads, which then wait for
each other. With the cores taken by other processes, a waiting thread's partner is descheduled for
whole time slices: measured on two cores beside two busy processes, s02's cold solve took 297 s on
two threads against 14 s alone, and 30 s on one thread (17 s alone) once OpenMP's default team was
one thread too (OPENMP_ONE_THREAD: with the default of one per core, 492 s).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

# For os.environ before the solver libraries load: OpenMP's default team then has one thread, and
# only the knot loops Crocoddyl runs with an explicit thread count are parallel.
OPENMP_ONE_THREAD = {"OMP_NUM_THREADS": "1"}
# A worker process's libraries all start with one thread: two processes whose idle OpenMP threads
# spin on 2 cores ran 50x slower (measured: 224 s instead of 4 s for 30 iterations).
ONE_THREAD = {**OPENMP_ONE_THREAD, "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def busy_elsewhere() -> int:
    """Processes running or runnable right now besides this one (Linux's /proc/loadavg), 0 if unknown."""
    try:
        with open("/proc/loadavg") as fh:
            running = int(fh.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return 0
    return max(running - 1, 0)


def usable_threads(requested: int) -> int:
    """requested threads, or fewer (at least one) when other processes keep the cores busy."""
    return max(1, min(requested, cores() - busy_elsewhere()))


@contextmanager
def worker_start() -> Iterator[None]:
    """Processes started in the block get ONE_THREAD in their environment and an ignored SIGINT.

    Spawned workers read both when they start. Ctrl-C reaches a terminal's whole process group: a
    worker would print a traceback, and its parent stops it anyway.
    """
    saved = {k: os.environ.get(k) for k in ONE_THREAD}
    os.environ.update(ONE_THREAD)
    main = threading.current_thread() is threading.main_thread()  # signal handlers are the main thread's
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
