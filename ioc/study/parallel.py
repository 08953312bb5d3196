"""Per-subject work over a process pool (one OpenMP thread per worker) with a progress bar."""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

from forward.solver_pool import ignore_interrupts, one_thread_environment, stop_now


def progress_bar(done: int, total: int, label: str) -> None:
    """A one-line progress bar on stderr, ended with a newline when done."""
    width = 30
    filled = int(width * done / total) if total else width
    sys.stderr.write(f"\r  [{'#' * filled}{'.' * (width - filled)}] {done}/{total} {label:<24}")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def map_subjects(func: Callable[..., dict], subject_ids: list[str], workers: int = 2, **kwargs) -> list[dict]:
    """func(subject_id, **kwargs) for every subject, `workers` processes at a time, in subject order."""
    results = {}
    progress_bar(0, len(subject_ids), "")
    # Each worker's OpenMP runtime starts with one thread (forward.solver_pool.ONE_THREAD).
    pool = ProcessPoolExecutor(workers, multiprocessing.get_context("spawn"), initializer=ignore_interrupts)
    try:
        with one_thread_environment():  # the workers start at the submissions, reading the environment
            futures = {pool.submit(func, s, **kwargs): s for s in subject_ids}
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            progress_bar(len(results), len(subject_ids), futures[future])
    except BaseException:
        stop_now(pool)  # Ctrl-C or a failed subject: the others' solves would only delay the exit
        raise
    pool.shutdown()
    return [results[s] for s in subject_ids]
