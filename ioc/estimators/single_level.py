"""Single-level inverse optimal control: the weights and the gait as one problem.

The bilevel search (`ioc.estimators.bilevel`) solves the OCP for every trial of the weights and
measures each weight's effect with one more solve. Single-level IOC (Bečanović et al., 2024)
writes the same problem as one NLP over the weights w, the gait z and its costates,

    min  ||angles(z) - angles(demonstration)||^2   s.t.   the OCP's KKT conditions at (z, w),

and solves it as a reduced-space SQP: each iteration takes a few FDDP steps on z at the current
weights (towards the KKT conditions, from the last iterate, never from scratch), linearises the
KKT conditions there (Gauss-Newton Hessians, as FDDP's own model) and eliminates the gait's and
the costates' steps with one Riccati recursion (`ioc.estimators.sensitivity`), which leaves a
small least-squares step in log10 of the free weights, damped and held in a trust region. So the
weights and the gait converge together, and a weight's effect costs one linear rollout, not a
solve. The Riccati model leaves out the dynamics' second derivatives (FDDP's Gauss-Newton
approximation): the step's direction is approximate, the loss that accepts or rejects it is not.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from forward.gait_solver import GaitSolver, WARM_TH_STOP
from forward.solution import Solution
from forward.weights import COST_NAMES, CostWeights
from ioc.estimators.demonstration import Demonstration, angle_residuals
from ioc.estimators.identifiability import MIN_LOSS_CHANGE_DEG, identifiability
from ioc.estimators.kkt import FitError, check_free_weights
from ioc.estimators.sensitivity import angle_jacobian
from ioc.progress import terminal_bar

@dataclass
class Iterate:
    """One SQP iteration: where it was, the loss after its FDDP steps, whether the step was kept."""

    weights: dict[str, float]
    loss: float
    accepted: bool
    fddp_iterations: int
    fddp_converged: bool
    step_decades: float  # the largest weight change of the step taken from here (0 at the end)


class SingleLevelIOC:
    """Weights and gait fitted together: the angle RMSE against the demonstration under the OCP's KKT conditions.

    start: the first weights; free: those fitted (the torque weight is held by default, the scale
    the angles cannot fix); max_iterations: SQP iterations; inner_iterations: FDDP steps per
    iteration; trust_decades: the first trust radius of a step, in decades of each weight;
    tol_decades: stop once a step is smaller and FDDP has converged at its weights;
    min_loss_change_deg: the identifiability threshold (`ioc.estimators.identifiability`).
    """

    def __init__(self, start: CostWeights, free: tuple[str, ...] = tuple(n for n in COST_NAMES if n != "a5_torque"),
                 max_iterations: int = 25, inner_iterations: int = 20, trust_decades: float = 0.5,
                 tol_decades: float = 0.01, th_stop: float = WARM_TH_STOP,
                 min_loss_change_deg: float = MIN_LOSS_CHANGE_DEG, nthreads: int = 2, progress: bool = True) -> None:
        self.start = start
        self.free = tuple(free)
        self.max_iterations = max_iterations
        self.inner_iterations = inner_iterations
        self.trust_decades = trust_decades
        self.tol_decades = tol_decades
        self.th_stop = th_stop
        self.min_loss_change_deg = min_loss_change_deg
        self.nthreads = nthreads
        self.progress = progress

    def check_options(self) -> None:
        """Raise FitError on an option the fit cannot run with."""
        check_free_weights(self.free)
        if not isinstance(self.start, CostWeights):
            raise FitError("single-level IOC fits one set of six weights: give CostWeights, e.g. "
                           "ioc.load_weights('paper')")
        for name in ("max_iterations", "inner_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise FitError(f"{name}={value!r}: use a whole number, at least 1")
        if not self.trust_decades > 0 or not self.tol_decades > 0:
            raise FitError("trust_decades and tol_decades must be positive")

    def fit(self, demonstration: Demonstration, initial: Solution | None = None) -> SingleLevelIOC:
        """Fit from `initial` (a solution of the demonstration's problem) or the demonstration's trajectory.

        Results in weights_, loss_, solution_ (the last accepted iterate's gait), history_,
        identifiability_, n_iterations_, fit_time_s_.
        """
        self.check_options()
        started = time.perf_counter()
        problem = demonstration.problem
        given = problem.weights
        solver = GaitSolver(problem, max_iterations=self.inner_iterations, th_stop=self.th_stop,
                            warm_th_stop=self.th_stop, nthreads=self.nthreads)
        base = self.start.as_dict()
        x = np.log10([max(base[n], 1e-300) for n in self.free])
        trajectory = initial.trajectory() if initial is not None else (demonstration.xs, demonstration.us)
        self.history_: list[Iterate] = []
        radius = self.trust_decades
        best = None  # (loss, x, solution, residuals, jacobian)
        self._bar = terminal_bar(self.max_iterations, "single-level fit", unit="iteration", enabled=self.progress)
        try:
            for _ in range(self.max_iterations):
                weights = self._weights_at(base, x)
                solution = solver.solve(weights, initial=trajectory)
                residuals = angle_residuals(solution, demonstration)
                loss = float(np.linalg.norm(residuals))
                accepted = best is None or loss < best[0]
                self.history_.append(Iterate(weights.as_dict(), loss, accepted, solution.iterations,
                                             bool(solution.converged), 0.0))
                self._report(loss, best)
                if accepted:
                    jacobian = angle_jacobian(problem, solution, demonstration, residuals, self.free)
                    best = (loss, x, solution, residuals, jacobian)
                    trajectory = solution.trajectory()
                    radius = min(2.0 * radius, self.trust_decades)
                else:
                    radius *= 0.25  # back to the best iterate, with a shorter step
                step = self._step(best[3], best[4], radius)
                self.history_[-1].step_decades = float(np.max(np.abs(step)))
                if np.max(np.abs(step)) < self.tol_decades and best[2].converged:
                    break
                x = best[1] + step
        finally:
            problem.set_weights(given)
            if self._bar is not None:
                self._bar.close()
            self._bar = None
        self.loss_, x_best, self.solution_, residuals, jacobian = best
        self.start_loss_ = self.history_[0].loss
        self.weights_ = self._weights_at(base, x_best)
        self.identifiability_ = identifiability(residuals, jacobian, self.free, self.min_loss_change_deg)
        self.n_iterations_ = len(self.history_)
        self.fit_time_s_ = time.perf_counter() - started
        return self

    def _weights_at(self, base: dict[str, float], x: np.ndarray) -> CostWeights:
        values = dict(base)
        values.update({n: float(10.0**v) for n, v in zip(self.free, x)})
        return CostWeights(**values)

    @staticmethod
    def _step(residuals: np.ndarray, jacobian: np.ndarray, radius: float) -> np.ndarray:
        """The Gauss-Newton step in log10 w, Levenberg-Marquardt damped until it lies in the trust radius."""
        H, g = jacobian.T @ jacobian, jacobian.T @ residuals
        scale = max(float(np.max(np.diag(H))), 1e-300)
        for damping in (0.0, *np.logspace(-8, 4, 25)):
            try:
                step = -np.linalg.solve(H + damping * scale * np.eye(len(g)), g)
            except np.linalg.LinAlgError:
                continue
            if np.all(np.isfinite(step)) and np.max(np.abs(step)) <= radius:
                return step
        return np.zeros(len(g))

    def _report(self, loss: float, best) -> None:
        bar = getattr(self, "_bar", None)  # set by fit
        if bar is not None:
            shown = loss if best is None else min(loss, best[0])
            bar.set_postfix_str(f"loss {loss:.3f} deg, best {shown:.3f}", refresh=False)
            bar.update(1)
