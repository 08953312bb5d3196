"""Solve a gait problem with Crocoddyl's FDDP, cold or warm, and read the solution out."""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import replace

import crocoddyl
import numpy as np

from forward.cost_spec import term_of
from forward.gait_problem import GaitProblem, interpolated_guess
from forward.phase_plan import FOOT_POINTS
from forward.solution import Solution
from forward.threads import usable_threads
from forward.weights import Weights


# The contact cones' weight in the stages of a cold solve, as fractions of its full value.
CONE_STAGES = (0.0, 0.01, 0.1, 1.0)
# FDDP's stop tests (the squared norm of the control gradient) of a cold solve and of a warm one.
TH_STOP = 1e-5
WARM_TH_STOP = 1e-3


class _Interruptible(crocoddyl.CallbackAbstract):
    """An empty callback: Python runs a pending signal's handler only when it runs Python code, so
    without one per iteration Ctrl-C would wait for the C++ solve to end (minutes); raised in here,
    KeyboardInterrupt comes out of SolverFDDP.solve."""

    def __call__(self, solver: crocoddyl.SolverAbstract) -> None:
        pass


_INTERRUPTIBLE = _Interruptible()


class GaitSolver:
    """FDDP on a built GaitProblem; re-weighting and re-solving reuse the same problem."""

    def __init__(self, problem: GaitProblem, max_iterations: int = 400, th_stop: float = TH_STOP,
                 warm_th_stop: float = WARM_TH_STOP, nthreads: int = 2) -> None:
        self.problem = problem
        self.max_iterations = max_iterations
        # FDDP's stop test (the squared norm of the control gradient) of a cold solve, and of a
        # solve from a given trajectory. A warm start after a weight change is already near the new
        # optimum, and the last two decades of the test are a crawl of 1/512 steps while the
        # barriers' Gauss-Newton rows switch on and off. Measured on s02 at 10 ms knots, four draws
        # of weights x U[0.8, 1.25]: stopped at 1e-3 the cost is within 0.083 % of the 1e-5 optimum,
        # no joint angle differs by more than 0.71 deg, mean |ROM difference| by 0.015 deg, in
        # 19-45 iterations against 60-110.
        self.th_stop = th_stop
        self.warm_th_stop = warm_th_stop
        self.nthreads = nthreads  # at most: each solve takes fewer when the machine is busy (forward.threads)
        problem.problem.nthreads = nthreads
        self.fddp = crocoddyl.SolverFDDP(problem.problem)  # its th_stop is set by each run

    def solve(self, weights: Weights | None = None, warm: Solution | None = None,
              callback: crocoddyl.CallbackAbstract | None = None,
              initial: tuple[list[np.ndarray], list[np.ndarray]] | None = None) -> Solution:
        """Solve from a previous solution, given (states, controls), or cold from the phase-end-posture guess.

        A cold solve raises the contact-cone barriers' weight in stages (CONE_STAGES), each from
        the last one's solution. With the cones from the start FDDP crawls (s06 at the paper's
        weights: 854 iterations, against 86 + 109 in two stages; s02: 272 against 55 + 23): the
        tracking terms press the forces against the cones and the barriers' Gauss-Newton model
        switches rows on and off from step to step. Straight from none to the full weight, s10's
        fast trial still crawled (104 + 896 iterations, stop 0.015, cost 125.41); through 1 % and
        10 % it converges in 104 + 49 + 7 + 9 (cost 124.92), and s02 in 52 + 43 + 3 + 3 (cost
        107.656, against 96 iterations and 107.771). The iterations and time reported are all
        stages'; the budget is shared.
        """
        if weights is not None:
            self.problem.set_weights(weights)
        self.problem.problem.nthreads = usable_threads(self.nthreads)
        if warm is not None:
            initial = warm.trajectory()
        if initial is not None:
            return self._run(initial, True, self.max_iterations, callback, self.warm_th_stop)
        shooting = self.problem.problem
        xs = interpolated_guess(self.problem.model, self.problem.plan, shooting)
        trajectory, feasible = (xs, list(shooting.quasiStatic(xs[:-1]))), False
        physical = self.problem.physical
        iterations, elapsed, stages_run = 0, 0.0, 0
        try:
            for fraction in CONE_STAGES:
                if iterations >= self.max_iterations:
                    break
                self.problem.set_physical(replace(physical, friction_cone=fraction * physical.friction_cone))
                stage = self._run(trajectory, feasible, self.max_iterations - iterations, callback, self.th_stop)
                trajectory, feasible = stage.trajectory(), True
                iterations, elapsed = iterations + stage.iterations, elapsed + stage.solve_time_s
                stages_run += 1
        finally:
            self.problem.set_physical(physical)
        if stages_run < len(CONE_STAGES):
            # The budget ran out before the full cones: that stage's gait, judged with them back.
            self.fddp.setCandidate([np.asarray(x) for x in trajectory[0]], list(trajectory[1]), True)
            stage = self._read(False, 0.0, stage.iterations)
        return replace(stage, iterations=iterations, solve_time_s=elapsed)

    def _run(self, initial: tuple[list[np.ndarray], list[np.ndarray]], feasible: bool, max_iterations: int,
             callback: crocoddyl.CallbackAbstract | None, th_stop: float) -> Solution:
        xs, us = [np.asarray(x) for x in initial[0]], [np.asarray(u) for u in initial[1]]
        self.fddp.th_stop = th_stop
        self.fddp.setCallbacks([_INTERRUPTIBLE] + ([callback] if callback else []))
        start = time.perf_counter()
        converged = bool(self.fddp.solve(xs, us, max_iterations, feasible))
        return self._read(converged, time.perf_counter() - start, max_iterations)

    def _read(self, converged: bool, elapsed: float, max_iterations: int) -> Solution:
        gp, shooting, fddp = self.problem, self.problem.problem, self.fddp
        shooting.calc(list(fddp.xs), list(fddp.us))
        models = list(shooting.runningModels) + [shooting.terminalModel]
        datas = list(shooting.runningDatas) + [shooting.terminalData]
        n, nu = len(models), gp.nu
        us = np.full((n, nu), np.nan)
        forces = {p: np.zeros((n, 3)) for p in FOOT_POINTS}
        terms: dict[str, float] = defaultdict(float)
        contacts = [dict(gp.plan.phases[knot.phase].contacts) for knot in gp.knots]
        time_s = np.zeros(n)
        t = 0.0
        item_weights = gp.item_weights()
        for k, (knot, model, data) in enumerate(zip(gp.knots, models, datas)):
            time_s[k] = t
            cost_datas, dt = gp.knot_cost_data(knot, data)
            if knot.kind == "running":
                self._contact_forces(contacts[k], data, k, forces)
                us[k] = fddp.us[k]
                t += model.dt
            else:
                # An impulse knot's "force" is an impulse (N s) and a terminal knot has no
                # dynamics: neither has a contact force.
                for f in forces.values():
                    f[k] = np.nan
            for item, weight in item_weights[k].items():
                terms[term_of(item)] += dt * weight * cost_datas[item].cost
        gap = max((float(np.max(np.abs(f))) for f in fddp.fs if len(f)), default=0.0)
        if converged:
            reason = ""
        elif fddp.iter >= max_iterations:
            reason = (f"FDDP stopped on its iteration limit ({self.max_iterations}) with stop "
                      f"{fddp.stop:.3g} > th_stop {fddp.th_stop:.3g}")
        else:
            reason = (f"FDDP gave up after {fddp.iter} iterations: no step decreased the cost "
                      f"(stop {fddp.stop:.3g} > th_stop {fddp.th_stop:.3g})")
        return Solution(
            time_s=time_s, xs=np.array([np.asarray(x) for x in fddp.xs]), us=us, forces_n=forces,
            kinds=[k.kind for k in gp.knots], contacts=contacts, phase_index=np.array([k.phase for k in gp.knots]),
            cost_terms=dict(terms), converged=converged, iterations=int(fddp.iter), stop=float(fddp.stop),
            solve_time_s=elapsed, dynamics_gap_max=gap, reason=reason, nq=gp.model.nq,
        )

    @staticmethod
    def _contact_forces(contacts: dict[str, str], data, k: int, forces: dict[str, np.ndarray]) -> None:
        """World-frame contact forces of a knot from the constrained dynamics' multipliers."""
        # Pinocchio's lambda_c stacks each contact's force (3 or 6 rows, in the contact's
        # LOCAL_WORLD_ALIGNED frame) in the order of Crocoddyl's sorted contact map.
        lam = np.asarray(data.differential.pinocchio.lambda_c)
        row = 0
        for point in sorted(contacts):
            size = 6 if contacts[point] == "6D" else 3
            forces[point][k] = lam[row : row + 3]
            row += size
