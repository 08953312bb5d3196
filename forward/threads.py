"""How many OpenMP threads a solve can use without waiting on the other processes of the machine.

Crocoddyl splits each pass over the knots between `problem.nthreads` threads, which then wait for
each other. With the cores taken by other processes, a waiting thread's partner is descheduled for
whole time slices: measured on two cores beside two busy processes, s02's cold solve took 297 s on
two threads against 14 s alone, and 30 s on one thread (17 s alone) once OpenMP's default team was
one thread too (ONE_THREAD_DEFAULT: with the default of one per core, 492 s).
"""

from __future__ import annotations

import os

# For os.environ before the solver libraries load: OpenMP's default team then has one thread, and
# only the knot loops Crocoddyl runs with an explicit thread count are parallel.
ONE_THREAD_DEFAULT = {"OMP_NUM_THREADS": "1"}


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
