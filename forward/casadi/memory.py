"""How much memory the CasADi NLP of a gait needs, how much this process may use, and the refusal."""

from __future__ import annotations

import os
import sys

# Peak memory of building and solving the NLP: the paper's costs, measured on s02 (60 knots of
# 20 ms: 3.1 GB) and on s01's first two phases (20 knots: 1.0 GB over the process before).
MEMORY_BASE_GB = 0.5
MEMORY_PER_KNOT_GB = 0.045
# What a library criterion adds a knot (s01's two phases, each criterion alone): the angular
# momentum's exact Hessian, through the whole kinematic tree in q and v, doubles the NLP (+1.1 GB on
# 20 knots); the others add under 1 MB a knot.
CRITERION_PER_KNOT_GB = {"angular_momentum": 0.055}


class NlpTooLarge(MemoryError):
    """An NLP that would not fit in this machine's memory."""


def nlp_memory_gb(n_knots: int, criteria: tuple[str, ...] = ()) -> float:
    """The estimated peak memory (GB) of an NLP of n_knots knots with these library criteria."""
    per_knot = MEMORY_PER_KNOT_GB + sum(CRITERION_PER_KNOT_GB.get(name, 0.0) for name in criteria)
    return MEMORY_BASE_GB + per_knot * n_knots


def check_memory(n_knots: int, criteria: tuple[str, ...] = ()) -> None:
    """Refuse, with the estimate, a knot count whose NLP would need more memory than is available."""
    need_gb = nlp_memory_gb(n_knots, criteria)
    available_gb = available_memory_gb()
    if need_gb > available_gb:
        extra = f" with {', '.join(c for c in criteria if c in CRITERION_PER_KNOT_GB)}" if any(
            c in CRITERION_PER_KNOT_GB for c in criteria) else ""
        raise NlpTooLarge(f"the CasADi NLP of {n_knots} knots{extra} needs about {need_gb:.1f} GB "
                          f"({(need_gb - MEMORY_BASE_GB) / n_knots * 1000:.0f} MB per knot) and "
                          f"{available_gb:.1f} GB are available: use a longer --dt or fewer phases")


def available_memory_gb() -> float:
    """What this process may still use: MemAvailable from /proc/meminfo (physical memory where that file
    does not exist), and in a Dask worker no more than its nanny lets it grow to before restarting it."""
    available = _machine_available_gb()
    worker_room = _dask_worker_room_gb()
    return available if worker_room is None else min(available, worker_room)


def _machine_available_gb() -> float:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**30


def _dask_worker_room_gb() -> float | None:
    """The room under a Dask worker's restart threshold (its memory limit times the `terminate` fraction);
    None outside a worker or where the worker has no limit. A worker's task has distributed imported."""
    if "distributed" not in sys.modules:
        return None
    import dask
    import psutil
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:
        return None
    limit = getattr(getattr(worker, "memory_manager", None), "memory_limit", None)
    terminate = dask.config.get("distributed.worker.memory.terminate")
    if not limit or not terminate:
        return None
    return (terminate * limit - psutil.Process().memory_info().rss) / 2**30
