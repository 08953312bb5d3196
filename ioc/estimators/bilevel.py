"""Bilevel inverse optimal control: search the weights whose forward gait best matches a demonstration.

The outer loop works on log10 of the free weights, by default with Nelder-Mead (scipy):
derivative-free, because the loss (an angle RMSE of the FDDP solution) is only piecewise smooth
in the weights when the solves start far from their optimum (FDDP can land in another local
optimum when a weight moves), and finite-difference gradients over 5 weights cost 6 solves per
step against Nelder-Mead's 1-2. From an optimum the residuals are smooth, and Gauss-Newton
(`outer="least-squares"`) converges where Nelder-Mead's budget would not. Every inner solve
re-weights the one built problem. Every solve starts from one fixed trajectory, never from the best
so far: the inner solves stop on their budget before FDDP converges, so a chain of warm starts
would keep improving the gait whatever the weights, and the search would follow the order of its
evaluations (it did: 6 of the 9 paper9 fits returned the same weights). That trajectory is either
the best start's solution (`warm_start="start"`: the starts solved from the same cold guess) or the
demonstration itself (`"demonstration"`): when the demonstration is an optimum of the problem, a
solve from it at the right weights stays there and at wrong ones moves away, so the truncated solve
measures what a converged one would, where a cold one measures mostly how far 60 iterations get.
Because no solve starts from another, the independent ones (the starts, Nelder-Mead's first
simplex, the identifiability solves) run side by side on `workers` processes
(`forward.solver_pool`), and so does each Nelder-Mead point with the point the search will most
likely ask next (`ioc.estimators.nelder_mead`); the search is the same solve for solve whatever
their number, the guesses it never asks for are counted apart (n_unused_guesses_).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from forward.gait_solver import TH_STOP, WARM_TH_STOP
from forward.solver_pool import SolverPool, SolveTask
from forward.solution import Solution
from forward.weights import COST_NAMES, CostWeights, PhaseWeights, Weights
from ioc.estimators.demonstration import Demonstration, angle_residuals
from ioc.estimators.identifiability import MIN_LOSS_CHANGE_DEG, verdict
from ioc.estimators import nelder_mead
from ioc.estimators.kkt import FitError, check_free_weights
from ioc.estimators.names import HESSIANS, OUTERS, PHASE_SEARCHES
from ioc.estimators.search_space import MAX_DECADES, SearchSpace, search_space
from ioc.progress import terminal_bar

WARM_STARTS = ("start", "demonstration")


@dataclass
class Evaluation:
    """One inner solve of the outer loop."""

    weights: dict[str, float]
    loss: float  # the angle RMSE (deg) against the demonstration
    converged: bool
    iterations: int
    solve_time_s: float


def check_search_options(outer: str, warm_start: str) -> None:
    """Raise FitError on an outer method or a warm start the search does not know."""
    if warm_start not in WARM_STARTS:
        raise FitError(f"unknown warm_start {warm_start!r}: use one of {', '.join(WARM_STARTS)}")
    if outer not in OUTERS:
        raise FitError(f"unknown outer method {outer!r}: use one of {', '.join(OUTERS)}")


class BilevelIOC:
    """Weights whose forward FDDP gait minimises its angle RMSE against the demonstration.

    start: the first weights (e.g. the KKT fit's); extra_starts are evaluated too and the search
    begins from the best of all. free: the weights searched (the others stay at their start value;
    the torque weight is held by default, the scale the loss cannot fix). max_solves: the budget of
    inner forward solves; max_iterations: FDDP iterations per solve; th_stop, warm_th_stop: FDDP's
    stop tests of the cold solves (the starts) and of the solves from the search's trajectory.
    warm_start: what every solve starts from, "start" (the best start's cold solution) or
    "demonstration" (its states and controls). outer: "nelder-mead" on the loss, or
    "least-squares" (trust-region Gauss-Newton on the angle residuals whose norm is the loss,
    Jacobian by forward differences of fd_step_decades in log10 weight: one solve per free weight),
    or "sensitivity" (the same Gauss-Newton, its Jacobian from the Riccati sensitivities of the
    solve at the point, `ioc.estimators.sensitivity`: one solve per outer iteration whatever the
    number of free weights; sensitivity_hessian "gauss-newton", FDDP's, or "exact", the
    Lagrangian's, which costs 2 ndx calcDiffs a knot and gives the optimum's own sensitivity). With assess_identifiability, each free weight is then halved and
    doubled (2 more solves per weight, outside the budget; on the linear model at the result under
    "sensitivity", no solve): a weight is identifiable when either moves the loss by more than
    min_loss_change_deg (`ioc.estimators.identifiability`); a halved or doubled weight that lowers
    the loss becomes the result (its changes are those around the weights it beat).
    final_iterations: when given, the result's weights are also solved cold, from the standard
    guess, with this budget (final_solution_), beside the identifiability solves. workers:
    processes for the independent solves (1: all in this process, on nthreads OpenMP threads).
    The search builds its own solvers on the demonstration's problem and gives the problem back
    with the weights it had. Starts that are PhaseWeights (all of them) make a per-phase search:
    with phase_search "level", each free term's level moves in every phase at once, over the best
    start's phase profile; with "each" (outer "sensitivity" only), every phase's weight of every
    free term moves on its own, "<phase>/<term>" in parameters_ and identifiability_
    (`ioc.estimators.search_space`). No free weight goes more than max_decades above its typical
    scale (the largest start value for the six, 1 for a library criterion): the search's ceiling.
    """

    def __init__(self, start: Weights, free: tuple[str, ...] | None = None,
                 extra_starts: tuple[Weights, ...] = (), max_solves: int = 20, max_iterations: int = 60,
                 th_stop: float = TH_STOP, warm_th_stop: float = WARM_TH_STOP, step_decades: float = 0.5,
                 warm_start: str = "start", outer: str = "nelder-mead", fd_step_decades: float = 0.01,
                 assess_identifiability: bool = True, min_loss_change_deg: float = MIN_LOSS_CHANGE_DEG,
                 final_iterations: int | None = None, nthreads: int = 2, workers: int = 1,
                 progress: bool = True, sensitivity_hessian: str = "gauss-newton", phase_search: str = "level",
                 max_decades: float = MAX_DECADES) -> None:
        self.start = start
        # By default every weight of the start's basis but the torque's, the scale the loss cannot fix.
        basis = getattr(start, "names", COST_NAMES)  # a start that is not weights is refused by check_options
        self.free = tuple(n for n in basis if n != "a5_torque") if free is None else tuple(free)
        self.extra_starts = tuple(extra_starts)
        self.max_solves = max_solves
        self.max_iterations = max_iterations
        self.th_stop = th_stop
        self.warm_th_stop = warm_th_stop
        self.step_decades = step_decades
        self.warm_start = warm_start
        self.outer = outer
        self.fd_step_decades = fd_step_decades
        self.assess_identifiability = assess_identifiability
        self.min_loss_change_deg = min_loss_change_deg
        self.final_iterations = final_iterations
        self.nthreads = nthreads
        self.workers = workers
        self.progress = progress
        self.sensitivity_hessian = sensitivity_hessian
        self.phase_search = phase_search
        self.max_decades = max_decades

    def check_options(self) -> None:
        """Raise FitError on an option the search cannot run with (fit calls it first)."""
        starts = (self.start, *self.extra_starts)
        if not (all(isinstance(w, CostWeights) for w in starts) or all(isinstance(w, PhaseWeights) for w in starts)):
            raise FitError("start and extra_starts must be CostWeights, e.g. ioc.load_weights('paper'), or all "
                           "PhaseWeights (one set per phase)")
        if len({w.names for w in starts}) != 1:
            raise FitError("start and extra_starts must weight the same criteria, got "
                           + "; ".join(", ".join(w.names) for w in starts))
        check_free_weights(self.free, self.start.names)
        check_search_options(self.outer, self.warm_start)
        if self.phase_search not in PHASE_SEARCHES:
            raise FitError(f"unknown phase_search {self.phase_search!r}: use one of {', '.join(PHASE_SEARCHES)}")
        if self.phase_search == "each" and not isinstance(self.start, PhaseWeights):
            raise FitError("phase_search='each' searches one weight per term and phase: give PhaseWeights starts")
        if self.phase_search == "each" and self.outer != "sensitivity":
            raise FitError("phase_search='each' needs outer='sensitivity': a Jacobian by re-solves would cost a solve "
                           "per phase and term")
        if self.sensitivity_hessian not in HESSIANS:
            raise FitError(f"unknown sensitivity_hessian {self.sensitivity_hessian!r}: use one of {', '.join(HESSIANS)}")
        if not self.max_decades > 0:
            raise FitError(f"max_decades={self.max_decades!r}: the ceiling must lie above the typical scales, use "
                           f"a positive number of decades (default {MAX_DECADES:g})")
        if not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise FitError(f"max_iterations={self.max_iterations!r}: use a whole number of FDDP iterations, at least 1")
        if not isinstance(self.workers, int) or self.workers < 1:
            raise FitError(f"workers={self.workers!r}: use a whole number of processes, at least 1")
        if self.max_solves < len(self.extra_starts) + 2:
            raise FitError(f"max_solves={self.max_solves} leaves no room to search: it needs at least "
                           f"{len(self.extra_starts) + 2}")

    def fit(self, demonstration: Demonstration) -> BilevelIOC:
        """Search the weights; results in weights_, loss_, history_, n_solves_, n_unused_guesses_, solution_."""
        self.check_options()
        started = time.perf_counter()
        self._pool = SolverPool(demonstration.problem, self.workers, self.max_iterations, self.th_stop, self.warm_th_stop,
                                self.nthreads)
        self._known: dict[Weights, tuple[float, np.ndarray]] = {}
        self._guessed: dict[Weights, Future] = {}  # solving, or solved, before the search asked for them
        self._solutions: dict[Weights, Solution] = {}  # what the sensitivity outer linearises at
        self.history_: list[Evaluation] = []
        self._best: tuple[float, Solution | None, Weights | None] = (np.inf, None, None)
        self.demonstration_ = demonstration
        self._initial = (demonstration.xs, demonstration.us) if self.warm_start == "demonstration" else None
        self._bar = terminal_bar(self.max_solves, "bilevel search", unit="solve", enabled=self.progress)
        try:
            starts = (self.start, *self.extra_starts)
            self._evaluate_all(starts)
            # Where the search starts: the best of the starts, whose solution every later solve
            # is warm-started from unless the demonstration is.
            self.start_loss_, self.start_solution_, self.start_weights_ = self._best
            if self.warm_start == "start":
                self._initial = self.start_solution_.trajectory()
                self._known.clear()  # the starts' cold solves are not solves from that trajectory
            self.parameters_ = (tuple(f"{p}/{n}" for p in self.start.phases for n in self.free)
                                if self.phase_search == "each" else self.free)
            space = search_space(self._best[2], starts, self.free, self.parameters_, self.phase_search,
                                 self.max_decades)

            # The start too is solved again from the search's fixed trajectory, so that every
            # point of the search has had the same iterations.
            try:
                if self.outer == "nelder-mead":
                    x0 = space.x0
                    simplex = np.vstack([x0] + [x0 + self.step_decades * e for e in np.eye(len(x0))])
                    nelder_mead.minimize(lambda x: self._evaluate(space.weights_at(x))[0], simplex, xatol=0.02,
                                         fatol=0.01,
                                         prefetch=lambda points: self._prefetch([space.weights_at(x) for x in points]))
                else:
                    self._least_squares(space)
            except _BudgetSpent:
                pass
            best = self._best[2]
            final = [SolveTask(best, None, self.final_iterations)] if self.final_iterations else []
            linear = self._linear_identifiability() if self.outer == "sensitivity" and self.assess_identifiability else None
            if linear is not None:
                self.identifiability_, solved = linear, []
            elif self.phase_search == "each":  # two solves per phase and term: not measured without sensitivities
                self.identifiability_, solved = {}, []
            else:
                self.identifiability_, solved = self._sensitivity(final) if self.assess_identifiability else ({}, [])
            self.final_solution_ = None
            if final:
                # A halved or doubled weight that became the result is solved after the others.
                self.final_solution_ = (solved[0] if solved and self._best[2] == best
                                        else self._pool.solve(SolveTask(self._best[2], None, self.final_iterations)))
        finally:
            self._pool.close()  # the pool gives the problem back with the weights it had
            self.n_unused_guesses_ = sum(not future.cancelled() for future in self._guessed.values())
            del self._pool, self._known, self._guessed, self._solutions
            if self._bar is not None:
                self._bar.close()
            self._bar = None
        self.loss_, self.solution_, self.weights_ = self._best
        self.n_solves_ = len(self.history_)
        self.fit_time_s_ = time.perf_counter() - started
        return self

    def _least_squares(self, space: SearchSpace) -> None:
        """Trust-region Gauss-Newton (scipy) on the angle residuals over log10 of the free weights, under the ceiling."""
        from scipy.optimize import least_squares

        last: dict[str, np.ndarray] = {}

        def residuals(x: np.ndarray) -> np.ndarray:
            if np.any(x > space.upper):
                # Not solved: scipy's trust region shrinks on a non-finite residual and steps again. Bounds
                # in least_squares would rescale every step (trf's reflective variant), in the box too.
                return np.full_like(last["r"], np.nan)
            last["x"], last["r"] = x.copy(), self._evaluate(space.weights_at(x))[1]
            return last["r"]

        def jacobian(x: np.ndarray) -> np.ndarray:
            r0 = last["r"] if np.array_equal(last.get("x"), x) else residuals(x)
            if self.outer == "sensitivity":
                weights = space.weights_at(x)
                J = self._riccati_jacobian(weights, self._solutions.get(weights), r0)
                if J is not None:
                    return J
                # A solve too far from converged for its sensitivities: this Jacobian by re-solves.
            # Backward differences where a forward step would cross the ceiling.
            h = np.where(x + self.fd_step_decades <= space.upper, self.fd_step_decades, -self.fd_step_decades)
            steps = [x + hi * e for hi, e in zip(h, np.eye(len(x)))]
            columns = self._evaluate_all([space.weights_at(xi) for xi in steps])  # one solve per column, side by side
            return np.column_stack([(r - r0) / hi for hi, (_, r) in zip(h, columns)])

        # xtol 1e-3 of |x| (log10 weights of order 1-5): steps under about 1 % of a weight.
        least_squares(residuals, space.x0, jac=jacobian, method="trf", xtol=1e-3, ftol=1e-4)

    def _riccati_jacobian(self, weights: Weights, solution: Solution | None,
                          residuals: np.ndarray) -> np.ndarray | None:
        """d(residuals)/d(log10 free weights) at a solved point, from its solution's Riccati sensitivities;
        None where they are not usable (no solution, a Riccati pass that fails, values that are not finite).

        An exact-Hessian pass that fails (an inner solve stopped short of stationarity, where the
        Lagrangian's Hessian need not be positive on the controls) falls back to Gauss-Newton's.
        """
        from ioc.estimators.sensitivity import angle_jacobian

        if solution is None:
            return None
        problem = self.demonstration_.problem
        given = problem.weights
        try:
            problem.set_weights(weights)
            for hessian in dict.fromkeys((self.sensitivity_hessian, "gauss-newton")):
                try:
                    jacobian = angle_jacobian(problem, solution, self.demonstration_, residuals, self.parameters_,
                                              hessian)
                except (np.linalg.LinAlgError, ValueError):
                    continue
                if np.all(np.isfinite(jacobian)):
                    return jacobian
            return None
        finally:
            problem.set_weights(given)

    def _linear_identifiability(self) -> dict | None:
        """Per free weight, identifiability on the linear model at the result (no solve); None where the
        result's solve has no usable sensitivities (then it is measured by solves)."""
        from ioc.estimators.identifiability import identifiability

        _, solution, best = self._best  # a start's cold solve, if the budget ended before the search re-solved it
        residuals = angle_residuals(solution, self.demonstration_)
        jacobian = self._riccati_jacobian(best, solution, residuals)
        return None if jacobian is None else identifiability(residuals, jacobian, self.parameters_,
                                                             self.min_loss_change_deg)

    def _sensitivity(self, beside: list[SolveTask]) -> tuple[dict, list[Solution]]:
        """Per free weight: the loss change when it is halved and doubled around the best weights; beside's solutions."""
        best_loss, _, best = self._best
        perturbed = [best.scaled({name: f}) for name in self.free for f in (0.5, 2.0)]
        results, solved = self._solve_with(perturbed, False, beside)
        losses = iter(loss for loss, _ in results)
        acting = self.demonstration_.problem.terms_with_items()
        out = {}
        for name in self.free:
            half, double = next(losses) - best_loss, next(losses) - best_loss
            out[name] = {**verdict(max(abs(half), abs(double)), name in acting, self.min_loss_change_deg),
                         "loss_change_half": half, "loss_change_double": double}
        return out, solved

    def _evaluate(self, weights: Weights, spend: bool = True) -> tuple[float, np.ndarray]:
        """One inner solve from the search's fixed trajectory (the standard guess before it is set): loss, residuals."""
        return self._evaluate_all([weights], spend)[0]

    def _evaluate_all(self, candidates: list[Weights], spend: bool = True) -> list[tuple[float, np.ndarray]]:
        """Inner solves of weights not solved yet (side by side), in order; a solve already made is not repeated."""
        return self._solve_with(candidates, spend, [])[0]

    def _solve_with(self, candidates: list[Weights], spend: bool,
                    beside: list[SolveTask]) -> tuple[list[tuple[float, np.ndarray]], list[Solution]]:
        """`_evaluate_all`, with other solves (`beside`) on the same workers at the same time: their solutions."""
        new = list(dict.fromkeys(w for w in candidates if w not in self._known))
        if spend and new and len(self.history_) >= self.max_solves:
            raise _BudgetSpent
        if spend:
            new = new[: self.max_solves - len(self.history_)]
        unsolved = [w for w in new if w not in self._guessed]
        # The long solves first, so that the short ones fill the other worker around them.
        solutions = self._pool.map(list(beside) + [SolveTask(w, self._initial) for w in unsolved])
        solved = dict(zip(unsolved, solutions[len(beside):]))
        for weights in new:
            self._record(weights, self._guessed.pop(weights).result() if weights in self._guessed else solved[weights])
        if any(w not in self._known for w in candidates):
            raise _BudgetSpent
        return [self._known[w] for w in candidates], solutions[: len(beside)]

    def _prefetch(self, candidates: list[Weights]) -> None:
        """Start on the workers what the search is about to ask for (needed first, then guesses); recorded when asked for.

        Nothing waits for a guess: the search goes on as soon as the point it needs is solved, and a
        guess it then asks for has been solving beside it since. Guesses not started yet and no
        longer guessed are cancelled.
        """
        if self.workers == 1:
            return  # with nothing beside it, a guess would cost its whole solve
        wanted = set(candidates)
        for weights in [w for w, future in self._guessed.items() if w not in wanted and future.cancel()]:
            del self._guessed[weights]
        new = [w for w in dict.fromkeys(candidates) if w not in self._known and w not in self._guessed]
        for weights in new[: self.max_solves - len(self.history_)]:  # no guess the budget could not ask for
            self._guessed[weights] = self._pool.submit(SolveTask(weights, self._initial))

    def _record(self, weights: Weights, solution: Solution) -> None:
        residuals = angle_residuals(solution, self.demonstration_)
        loss = float(np.linalg.norm(residuals))
        self._known[weights] = (loss, residuals)
        if self.outer == "sensitivity":
            self._solutions[weights] = solution
        self.history_.append(Evaluation(weights.as_dict(), loss, solution.converged, solution.iterations,
                                        solution.solve_time_s))
        if loss < self._best[0]:
            self._best = (loss, solution, weights)
        bar = getattr(self, "_bar", None)  # set by fit; a solve outside it draws nothing
        if bar is not None:
            bar.set_postfix_str(f"loss {loss:.3f} deg, best {self._best[0]:.3f}", refresh=False)
            bar.update(1)


class _BudgetSpent(Exception):
    """Raised inside the objective to stop scipy when the solve budget is used up."""
