"""Independent FDDP solves of one gait problem, in this process or on worker processes.

FDDP's time per iteration on the 42-DoF human is mostly its serial backward pass and line search
(s07, 137 knots: calc + calcDiff 52 ms on two OpenMP threads, 89 ms on one, out of 182 and 198 ms
per iteration), so a second thread buys 8 % while a second process solving another weight set
buys nearly 2x. Crocoddyl holds the GIL during a solve (two Python threads take as long as one
after the other) and a forked child of a process that has run OpenMP hangs in its first solve, so
the workers are spawned, each with one OpenMP thread, and rebuild the problem from its pickle
(`GaitProblem.__reduce__`). Every solve starts from what its task gives, never from another
solve, so the results do not depend on the number of workers or on which one ran a task.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from forward.gait_problem import GaitProblem
from forward.gait_solver import TH_STOP, WARM_TH_STOP, GaitSolver
from forward.solution import Solution
from forward.threads import worker_start
from forward.weights import Weights

Trajectory = tuple[list[np.ndarray], list[np.ndarray]]


@dataclass(frozen=True)
class SolveTask:
    """One solve: its weights, what it starts from (None: cold, from the standard guess) and its budget."""

    weights: Weights
    initial: Trajectory | None = None
    max_iterations: int | None = None  # None: the pool's


class SolverPool:
    """Solves of one GaitProblem: in this process (workers=1, nthreads OpenMP threads), or spread
    over `workers` spawned processes of one thread each, started at the first batch of two or
    more tasks and stopped by close() (or the with block)."""

    def __init__(self, problem: GaitProblem, workers: int = 1, max_iterations: int = 400,
                 th_stop: float = TH_STOP, warm_th_stop: float = WARM_TH_STOP, nthreads: int = 2) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.problem = problem
        self.workers = workers
        self.max_iterations = max_iterations
        self.local = GaitSolver(problem, max_iterations, th_stop, warm_th_stop, nthreads)
        self._executor: ProcessPoolExecutor | None = None

    def solve(self, task: SolveTask) -> Solution:
        """One solve, in this process; the problem keeps the weights it had."""
        given = self.problem.weights
        try:
            return _run(self.local, task, self.max_iterations)
        finally:
            self.problem.set_weights(given)

    def map(self, tasks: Sequence[SolveTask]) -> list[Solution]:
        """Every task's solution, in task order (on the workers when there are two tasks or more)."""
        if self.workers == 1 or len(tasks) < 2:
            return [self.solve(t) for t in tasks]
        return list(self._started().map(_solve_in_worker, tasks))

    def submit(self, task: SolveTask) -> Future:
        """One solve on a worker, not waited for (workers > 1): its future solution."""
        if self.workers == 1:
            raise ValueError("submit needs worker processes: a pool of one solves in this process (use solve)")
        return self._started().submit(_solve_in_worker, task)

    def _started(self) -> ProcessPoolExecutor:
        if self._executor is None:
            with worker_start():
                self._executor = ProcessPoolExecutor(self.workers, multiprocessing.get_context("spawn"),
                                                     initializer=_start_worker,
                                                     initargs=(self.problem, self.max_iterations, self.local.th_stop,
                                                               self.local.warm_th_stop))
                # Spawned workers read the environment when they start: start them all inside the block.
                list(self._executor.map(_ready, range(self.workers)))
        return self._executor

    def close(self, wait: bool = True) -> None:
        """Stop the worker processes, after their running solves or (wait=False) at once; the pool can still solve in this process."""
        if self._executor is not None:
            if wait:
                self._executor.shutdown(cancel_futures=True)
            else:
                stop_now(self._executor)
            self._executor = None

    def __enter__(self) -> SolverPool:
        return self

    def __exit__(self, kind: type | None, *exc: object) -> None:
        # Leaving on an error or Ctrl-C, the workers' solves are of no use: stop them now.
        self.close(wait=kind is None)


def stop_now(executor: ProcessPoolExecutor) -> None:
    """Cancel an executor's pending tasks and terminate its worker processes (their running tasks are lost)."""
    processes = list((executor._processes or {}).values())  # the executor has no public way to stop a running task
    manager = executor._executor_manager_thread
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(5)
        if process.is_alive():
            process.kill()
            process.join()
    # The executor's manager thread joins the same processes: when it reaps one first, our waitpid
    # gets ECHILD and the process reads as alive until that thread records its exit code.
    if manager is not None:
        manager.join()


def _run(solver: GaitSolver, task: SolveTask, default_iterations: int) -> Solution:
    solver.max_iterations = task.max_iterations or default_iterations
    return solver.solve(task.weights, initial=task.initial)


_WORKER: dict = {}


def _start_worker(problem: GaitProblem, max_iterations: int, th_stop: float, warm_th_stop: float) -> None:
    _WORKER["solver"] = GaitSolver(problem, max_iterations, th_stop, warm_th_stop, nthreads=1)
    _WORKER["max_iterations"] = max_iterations


def _ready(_: int) -> bool:
    return "solver" in _WORKER


def _solve_in_worker(task: SolveTask) -> Solution:
    return _run(_WORKER["solver"], task, _WORKER["max_iterations"])
