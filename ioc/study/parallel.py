"""Per-subject work over a process pool (one OpenMP thread per worker) with a progress bar."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed

# Each worker's OpenMP runtime must start with one thread: two processes whose idle OpenMP
# threads spin on 2 cores ran 50x slower (measured: 224 s instead of 4 s for 30 iterations).
_ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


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
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)
    try:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(func, s, **kwargs): s for s in subject_ids}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                progress_bar(len(results), len(subject_ids), futures[future])
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return [results[s] for s in subject_ids]
