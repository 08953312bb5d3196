"""Bilevel inverse optimal control: search the weights whose forward gait best matches a demonstration.

The outer loop works on log10 of the free weights with Nelder-Mead (scipy): derivative-free,
because the loss (an angle RMSE of the FDDP solution) is only piecewise smooth in the weights:
FDDP can land in another local optimum when a weight moves, and finite-difference gradients
over 5 weights would cost 6 solves per step against Nelder-Mead's 1-2. Every inner solve
re-weights the one built problem. The starts are solved from the same cold guess, and every later
solve is warm-started from the best start's solution, never from the best so far: the inner solves
stop on their budget before FDDP converges, so a chain of warm starts would keep improving the gait
whatever the weights, and the search would follow the order of its evaluations (it did: 6 of the 9
paper9 fits returned the same weights).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass

import numpy as np

from forward.solution import Solution
from forward.weights import COST_NAMES, CostWeights
from ioc.demonstration import Demonstration
from ioc.kkt import FitError, check_free_weights

LOSSES = ("rmse", "rmse+com")


@dataclass
class Evaluation:
    """One inner solve of the outer loop."""

    weights: dict[str, float]
    loss: float
    rmse_deg: float
    converged: bool
    iterations: int
    solve_time_s: float


def gait_loss(solution: Solution, demonstration: Demonstration, kind: str = "rmse") -> tuple[float, float]:
    """(loss, angle RMSE in degrees) of a forward solution against the demonstration."""
    from ioc.evaluation import phase_end_com_errors_m, rmse_deg, simulated_angles

    sim = demonstration.simulation
    rmse = rmse_deg(simulated_angles(solution, sim.model), demonstration.angles_deg)
    if kind == "rmse":
        return rmse, rmse
    # 1 cm of CoM error at the phase ends counts as 1 degree of RMSE.
    com = float(np.sqrt(np.mean(np.square(phase_end_com_errors_m(solution, sim.model, sim.plan)))))
    return rmse + 100.0 * com, rmse


class BilevelIOC:
    """Weights whose forward FDDP gait minimises a loss against the demonstration.

    free: the weights searched (the others stay at their start value; the torque weight is
    held by default, the scale the loss cannot fix). start: the first weights (e.g. the KKT
    fit's); extra_starts are evaluated too and the search begins from the best of all.
    max_solves: the budget of inner forward solves; max_iterations: FDDP iterations per solve.
    With assess_identifiability, each free weight is then halved and doubled (2 more solves per
    weight, outside the budget): a weight is identifiable when that moves the loss by more than
    min_loss_change of its value.
    """

    def __init__(self, free: tuple[str, ...] = tuple(n for n in COST_NAMES if n != "a5_torque"),
                 start: CostWeights | None = None, extra_starts: tuple[CostWeights, ...] = (),
                 max_solves: int = 20, max_iterations: int = 60, step_decades: float = 0.5,
                 loss: str = "rmse", assess_identifiability: bool = True, min_loss_change: float = 0.01,
                 progress: bool = True) -> None:
        self.free = tuple(free)
        self.start = start
        self.extra_starts = tuple(extra_starts)
        self.max_solves = max_solves
        self.max_iterations = max_iterations
        self.step_decades = step_decades
        self.loss = loss
        self.assess_identifiability = assess_identifiability
        self.min_loss_change = min_loss_change
        self.progress = progress

    def _check(self) -> None:
        check_free_weights(self.free)
        if self.loss not in LOSSES:
            raise FitError(f"unknown loss {self.loss!r}: use one of {', '.join(LOSSES)}")
        if self.max_solves < len(self.extra_starts) + 2:
            raise FitError(f"max_solves={self.max_solves} leaves no room to search: it needs at least "
                           f"{len(self.extra_starts) + 2}")

    def fit(self, demonstration: Demonstration) -> BilevelIOC:
        """Search the weights; results in weights_, loss_, history_, n_solves_, solution_."""
        from scipy.optimize import minimize

        from ioc.weights import load_weights

        self._check()
        started = time.perf_counter()
        sim = demonstration.simulation
        saved_budget = sim.solver.max_iterations
        sim.solver.max_iterations = self.max_iterations
        self.history_: list[Evaluation] = []
        self._best: tuple[float, Solution | None, CostWeights | None] = (np.inf, None, None)
        self.demonstration_ = demonstration
        try:
            first = self.start or load_weights("paper")
            for candidate in (first, *self.extra_starts):
                self._evaluate(candidate, warm=None)
            # Where the search starts: the best of the starts, whose solution every later solve
            # is warm-started from.
            self.start_loss_, self.start_solution_, self.start_weights_ = self._best
            base = self._best[2].as_dict()
            # A weight at zero (a KKT bound) starts eight decades under the paper's, from where
            # the search can still raise it.
            paper = load_weights("paper").as_dict()
            x0 = np.log10([base[n] if base[n] > 0 else 1e-8 * paper[n] for n in self.free])
            simplex = np.vstack([x0] + [x0 + self.step_decades * np.eye(len(x0))[i] for i in range(len(x0))])

            def objective(x: np.ndarray) -> float:
                # The start too is solved again from its own solution, so that every point of
                # the simplex has had the same iterations.
                if len(self.history_) >= self.max_solves:
                    raise _BudgetSpent
                values = dict(base)
                values.update({n: float(10.0**v) for n, v in zip(self.free, x)})
                return self._evaluate(CostWeights(**values), warm=self.start_solution_)

            try:
                minimize(objective, x0, method="Nelder-Mead",
                         options={"initial_simplex": simplex, "maxfev": self.max_solves, "xatol": 0.02,
                                  "fatol": 0.01})
            except _BudgetSpent:
                pass
            self.identifiability_ = self._sensitivity() if self.assess_identifiability else {}
        finally:
            sim.solver.max_iterations = saved_budget
            if self.progress and sys.stderr.isatty():
                sys.stderr.write("\n")
        self.loss_, self.solution_, self.weights_ = self._best
        self.n_solves_ = len(self.history_)
        self.fit_time_s_ = time.perf_counter() - started
        return self

    def _sensitivity(self) -> dict:
        """Per free weight: the loss change when it is halved and doubled around the best weights."""
        best_loss, _, best = self._best
        out = {}
        for name in self.free:
            changes = [self._evaluate(best.scaled({name: f}), warm=self.start_solution_) - best_loss
                       for f in (0.5, 2.0)]
            change = max(abs(c) for c in changes)
            out[name] = {"identifiable": bool(change > self.min_loss_change * best_loss),
                         "loss_change_half": changes[0], "loss_change_double": changes[1]}
        return out

    def _evaluate(self, weights: CostWeights, warm: Solution | None) -> float:
        """One inner solve, from `warm` (or the standard guess); its loss."""
        sim = self.demonstration_.simulation
        solution = sim.solve(weights, warm=warm)
        loss, rmse = gait_loss(solution, self.demonstration_, self.loss)
        self.history_.append(Evaluation(weights.as_dict(), loss, rmse, solution.converged, solution.iterations,
                                        solution.solve_time_s))
        if loss < self._best[0]:
            self._best = (loss, solution, weights)
        if self.progress and sys.stderr.isatty():
            sys.stderr.write(f"\r  bilevel solve {len(self.history_):3d}/{self.max_solves}  loss {loss:8.3f}  "
                             f"best {self._best[0]:8.3f}")
            sys.stderr.flush()
        return loss

    def simulate(self) -> Solution:
        """The forward solution of the best weights (the one the search found)."""
        return self.solution_


class _BudgetSpent(Exception):
    """Raised inside the objective to stop scipy when the solve budget is used up."""
