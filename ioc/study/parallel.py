"""Per-subject work over a process pool (one OpenMP thread per worker) with a progress bar."""

from __future__ import annotations

import multiprocessing
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

from forward.solver_pool import one_thread_environment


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
    with one_thread_environment(), ProcessPoolExecutor(workers, multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(func, s, **kwargs): s for s in subject_ids}
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            progress_bar(len(results), len(subject_ids), futures[future])
    return [results[s] for s in subject_ids]
