"""Per-subject work as Dask distributed tasks: on a cluster given by its address, or a local one.

One task per subject (and trial); the scheduler reruns a task whose worker dies (on another
worker, from its start: a task is a pure function of its inputs, so the result is the same), and
reports one whose workers all die (`map_tasks`'s on_killed) instead of losing the others' results.
Results are returned in subject order whatever the order they finish in. Each task caches its own
result as it finishes (`ioc.storage.cache`), so a rerun after an interruption computes only what
is missing.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from forward.threads import worker_start
from ioc.errors import IocError
from ioc.progress import terminal_bar

SCHEDULER_ENV = "DASK_SCHEDULER_ADDRESS"
CONNECT_TIMEOUT_S = 10
WAIT_S = 0.5  # how often the collecting loop looks for a Ctrl-C


class TaskProgress:
    """A cohort's finished tasks: a tqdm bar with ETA on a terminal, a line per task in a log."""

    def __init__(self, total: int) -> None:
        self.total, self.finished, self.started = total, 0, time.perf_counter()
        self.bar = terminal_bar(total, "tasks", unit="task")
        if self.bar is None:
            print(f"  0/{total} done", file=sys.stderr, flush=True)

    def done(self, label: str) -> None:
        """One more task finished (label names it)."""
        self.finished += 1
        if self.bar is not None:
            self.bar.set_postfix_str(label, refresh=False)
            self.bar.update(1)
        else:
            print(f"  {self.finished}/{self.total} done: {label}, {time.perf_counter() - self.started:.0f} s",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        """Take the bar off the terminal."""
        if self.bar is not None:
            self.bar.close()


@contextmanager
def dask_client(workers: int = 2, scheduler: str | None = None) -> Iterator[object]:
    """A distributed.Client: of the scheduler at `scheduler` (or $DASK_SCHEDULER_ADDRESS), else of a
    LocalCluster of `workers` single-thread processes that lives as long as the block."""
    from distributed import Client, LocalCluster

    address = scheduler or os.environ.get(SCHEDULER_ENV)
    if address:
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT_S)
        except OSError as exc:
            raise IocError(f"no Dask scheduler answers at {address} ({exc}): start one (`dask scheduler`) "
                           f"or leave out --scheduler and ${SCHEDULER_ENV} to run on this machine") from None
        with client:
            print(f"  Dask dashboard: {client.dashboard_link}", file=sys.stderr)
            yield client
        return
    with worker_start():
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        yield client


def map_tasks(func: Callable[..., dict], tasks: list[tuple[str, ...]], workers: int = 2,
              scheduler: str | None = None, on_killed: Callable[[tuple[str, ...], str], dict] | None = None,
              label: Callable[[tuple[str, ...]], str] = " ".join, **kwargs) -> list[dict]:
    """func(*task, **kwargs) for every task (e.g. (subject,) or (subject, trial)) on Dask, in task order;
    the progress bar names each task finished by label(task).

    A task whose workers all died while running it (Dask's KilledWorker: out of memory, or a crash)
    is on_killed(task, why)'s row, the others going on; without on_killed, an IocError that names it.
    """
    # Ctrl-C is caught from before the first progress bar: a user (or a test) answering the bar
    # may not land in a window where Python's own KeyboardInterrupt can be swallowed.
    with dask_client(workers, scheduler) as client, interrupt_flag() as stop:
        progress = TaskProgress(len(tasks))
        interrupted = False
        try:
            results = _gather(client, func, tasks, kwargs, stop, progress, on_killed, label)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            progress.close()
        # Raised outside the handler, so that no traceback keeps _gather's futures alive: freed after
        # the client closes, a Future prints "Exception ignored ... Traceback" at the exit (measured).
        if interrupted:
            raise KeyboardInterrupt
    return [results[task] for task in tasks]


@contextmanager
def interrupt_flag() -> Iterator[threading.Event]:
    """An Event that Ctrl-C sets while the block runs, instead of raising (off the main thread, one nothing sets).

    Python's own KeyboardInterrupt can land inside a finalizer or Dask's waiting code, which
    swallow it (a cohort then ran to its end, exit 0, measured in CI).
    """
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def _gather(client, func: Callable[..., dict], tasks: list[tuple[str, ...]], kwargs: dict,
            stop: threading.Event, progress: TaskProgress, on_killed: Callable[[tuple[str, ...], str], dict] | None = None,
            label: Callable[[tuple[str, ...]], str] = " ".join) -> dict:
    """Submit every task and collect the results as they finish, with a progress bar; `stop` (Ctrl-C) cancels the rest.

    The loop reads `stop` between short waits.
    """
    from distributed import wait
    from distributed.scheduler import KilledWorker

    results: dict[tuple[str, ...], dict] = {}
    futures: dict = {}
    try:
        for task in tasks:
            if stop.is_set():
                raise KeyboardInterrupt
            # pure=False: a task reads the data and cache folders, which its arguments do not name.
            futures[client.submit(func, *task, pure=False, **kwargs)] = task
        pending = set(futures)
        while pending:
            try:
                done, pending = wait(pending, timeout=WAIT_S, return_when="FIRST_COMPLETED")
            except TimeoutError:  # none finished within WAIT_S
                done = set()
            if stop.is_set():
                raise KeyboardInterrupt
            for future in done:
                task = futures[future]
                try:
                    results[task] = future.result()
                except KilledWorker:
                    why = (f"{' '.join(task)}: every Dask worker that ran it died (a worker dies when it outgrows "
                           "its memory limit or its process crashes); run it alone to see why")
                    if on_killed is None:
                        raise IocError(why) from None
                    results[task] = on_killed(task, why)
                progress.done(label(task))
    except BaseException:
        client.cancel(list(futures))  # Ctrl-C or a failed task: the rest would only delay the exit
        raise
    return results


def map_subjects(func: Callable[..., dict], subject_ids: list[str], workers: int = 2,
                 scheduler: str | None = None, on_killed: Callable[[tuple[str, ...], str], dict] | None = None,
                 **kwargs) -> list[dict]:
    """func(subject_id, **kwargs) for every subject (map_tasks of one-subject tasks), in subject order."""
    return map_tasks(func, [(s,) for s in subject_ids], workers, scheduler, on_killed, **kwargs)
