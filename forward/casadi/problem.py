"""The gait OCP of `forward.gait_problem` in CasADi multiple shooting, solved by IPOPT.

Same knots and cost items as the built Crocoddyl problem (`forward.cost_spec`), weighted by the
same rule (`forward.cost_spec.item_weight`), so both backends solve one OCP. The dynamics are in
inverse form: a running knot's decision variables are its state, acceleration, torques and the phase's contact forces, tied by
RNEA(q, v, a) = S^T tau + sum J^T f, Crocoddyl's contact condition (a contact's acceleration is
-Kd times its velocity) and the semi-implicit Euler step of IntegratedActionModelEuler. A
heel-strike knot keeps q and jumps v: M (v+ - v-) = J^T Lambda with the new contacts at rest.
Configurations are tangent increments on a fixed linearisation point per knot, so IPOPT never
sees a quaternion. `soft` penalises what FDDP penalises; `hard` makes the friction cones, the
joint limits, the floor and the ground clearance inequalities.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from forward.casadi.dynamics import SymbolicModel
from forward.casadi.knot import KnotFunctions
from forward.casadi.memory import check_memory
from forward.cost_spec import item_weight, term_weights
from forward.gait_problem import GaitProblem, interpolated_guess
from forward.phase_plan import FOOT_POINTS
from forward.solution import Solution
from forward.weights import Weights

MODES = ("soft", "hard")


@dataclass
class IpoptResult:
    """IPOPT's answer next to the gait solution: its status and the largest constraint violation."""

    solution: Solution
    status: str
    constraint_violation_max: float
    active_constraints: dict[str, int]  # hard mode: inequality family -> rows within 1e-6 of a bound
    setup_time_s: float = 0.0  # expanding and differentiating the NLP: paid by the first solve only


class CasadiGaitProblem:
    """A built GaitProblem's OCP as an IPOPT NLP; weights are parameters, so re-solving never rebuilds."""

    def __init__(self, problem: GaitProblem, constraints: str = "soft", max_iterations: int = 1000,
                 tol: float = 1e-6, verbose: bool = False, build: bool = True) -> None:
        if constraints not in MODES:
            raise ValueError(f"constraints must be one of {', '.join(MODES)}, got {constraints!r}")
        if build:
            check_memory(problem.plan.n_action_models, problem.criteria)
        self.source = problem
        self.mode = constraints
        self.sym = SymbolicModel(problem.model)
        q, v, u = ca.SX.sym("q", self.sym.nq), ca.SX.sym("v", self.sym.nv), ca.SX.sym("u", self.sym.nv - 6)
        self._torques = ca.Function("torques", [q, v, u], [self.sym.joint_torques(q, v, u)])
        self.max_iterations = max_iterations
        self.tol = tol
        self.verbose = verbose
        self.knot_functions = self._knot_functions()
        self.targets = [fn.targets_of(knot.costs.items) for fn, knot in zip(self.knot_functions, problem.knots)]
        # FDDP's guess (the phase-end postures in turn): the cold start, and each knot's
        # linearisation point for the configuration increments.
        self.guess_xs = interpolated_guess(problem.model, problem.plan, problem.problem)
        self.qbar = [x[: self.sym.nq].copy() for x in self.guess_xs]
        if build:  # the NLP itself; its derivatives alone (forward.casadi.derivatives) need only the knots
            self._build()

    # --- structure -------------------------------------------------------------------------
    def _knot_functions(self) -> list[KnotFunctions]:
        gp, cache, out = self.source, {}, []
        for knot in gp.knots:
            phase = gp.plan.phases[knot.phase]
            items = knot.costs.items
            # Targets that move are inputs; what else an item holds (posture weights) is baked in.
            key = (knot.kind, knot.phase, tuple((i.name, i.multiplier, None if i.weights is None else
                                                 np.asarray(i.weights).tobytes()) for i in items))
            if key not in cache:
                dt = gp.plan.dt_s if knot.kind == "running" else 0.0
                cache[key] = KnotFunctions(self.sym, gp, knot.kind, phase.contacts, items, dt, self.mode)
            out.append(cache[key])
        return out

    def _build(self) -> None:
        sym, gp, opti = self.sym, self.source, ca.Opti()
        nq, nv, nu, dt = sym.nq, sym.nv, sym.nv - 6, gp.plan.dt_s
        x0 = np.asarray(gp.plan.x0, dtype=float)
        qbar_s, dq_s, qbar_n, dq_n, v_n = (ca.SX.sym(n, m) for n, m in
                                           (("qb", nq), ("dq", nv), ("qb1", nq), ("dq1", nv), ("vn", nv)))
        step = sym.difference(sym.integrate(sym.integrate(qbar_s, dq_s), v_n * dt), sym.integrate(qbar_n, dq_n))
        hold = sym.difference(sym.integrate(qbar_s, dq_s), sym.integrate(qbar_n, dq_n))
        f_step = ca.Function("step", [qbar_s, dq_s, qbar_n, dq_n, v_n], [step])
        f_hold = ca.Function("hold", [qbar_s, dq_s, qbar_n, dq_n], [hold])
        n = len(gp.knots)
        self.dq = [ca.DM.zeros(nv)] + [opti.variable(nv) for _ in range(n - 1)]
        self.v = [ca.DM(x0[nq:])] + [opti.variable(nv) for _ in range(n - 1)]
        self.a, self.tau, self.f, self.w = [], [], [], []
        gaps, inequalities = [], []
        cost = 0
        lower_q, upper_q = gp.model.lowerPositionLimit[7:], gp.model.upperPositionLimit[7:]
        for k, (knot, fn) in enumerate(zip(gp.knots, self.knot_functions)):
            qb, dq, v = ca.DM(self.qbar[k]), self.dq[k], self.v[k]
            nf = sum(fn.sizes)
            if knot.kind == "running":
                a = opti.variable(nv)
            else:  # an impulse knot's `a` is the velocity after it; a terminal knot has none
                a = self.v[k + 1] if knot.kind == "impulse" else ca.DM.zeros(nv)
            tau = opti.variable(nu) if knot.kind == "running" else ca.DM.zeros(nu)
            f = opti.variable(nf) if nf else ca.DM.zeros(0)
            w = opti.parameter(len(fn.items))
            self.a.append(a)
            self.tau.append(tau)
            self.f.append(f)
            self.w.append(w)
            cost = cost + ca.dot(w, fn.terms(qb, dq, v, a, tau, f, self.targets[k]))
            if knot.kind != "terminal":
                opti.subject_to(fn.equalities(qb, dq, v, a, tau, f) == 0)
                qn = ca.DM(self.qbar[k + 1])
                if knot.kind == "running":
                    opti.subject_to(self.v[k + 1] == v + a * dt)
                    gap = f_step(qb, dq, qn, self.dq[k + 1], self.v[k + 1])
                else:
                    gap = f_hold(qb, dq, qn, self.dq[k + 1])
                opti.subject_to(gap == 0)
                gaps.append(gap)
            if self.mode == "hard":
                g = fn.inequality(qb, dq, v, a, tau, f)
                if g.shape[0]:
                    lb, ub = fn.bounds
                    opti.subject_to(opti.bounded(lb, g, ub))
                    inequalities.append((k, g, lb, ub, fn.families))
                if k > 0:
                    opti.subject_to(opti.bounded(lower_q - self.qbar[k][7:], dq[6:], upper_q - self.qbar[k][7:]))
                    inequalities.append((k, dq[6:] + self.qbar[k][7:], lower_q, upper_q, ["joint_limits"] * nu))
        opti.minimize(cost)
        # Expanded to SX: slower to build, several times faster per iteration (measured).
        options = {"expand": True, "ipopt.max_iter": self.max_iterations, "ipopt.tol": self.tol,
                   "ipopt.constr_viol_tol": 0.1 * self.tol,
                   "ipopt.print_level": 5 if self.verbose else 0, "print_time": False, "record_time": True,
                   "ipopt.linear_solver": "mumps", "ipopt.sb": "yes"}
        opti.solver("ipopt", options)
        self.opti, self.cost, self.gaps, self.inequalities = opti, cost, gaps, inequalities

    # --- solving ----------------------------------------------------------------------------
    def set_weights(self, weights: Weights) -> None:
        """The weight of every item: its term's (of the knot's phase) weight times its multiplier, as in the FDDP models."""
        phases = self.source.plan.phases
        for knot, fn, w in zip(self.source.knots, self.knot_functions, self.w):
            terms = term_weights(weights.for_phase(phases[knot.phase].name), self.source.physical,
                                 self.source.tracking_weight)
            self.opti.set_value(w, [item_weight(i.name, i.multiplier, terms) for i in fn.items])

    def solve(self, weights: Weights | None = None, warm: Solution | None = None) -> IpoptResult:
        """Solve from a solution (FDDP's, or a previous IPOPT one) or the phase-end-posture guess."""
        self.set_weights(weights or self.source.weights)
        self._initial_guess(warm)
        start = time.perf_counter()
        try:
            self.opti.solve()
            value = self.opti.value
        except RuntimeError:
            value = self.opti.debug.value
        return self._read(value, time.perf_counter() - start)

    def evaluate(self, trajectory: Solution, weights: Weights | None = None) -> IpoptResult:
        """The NLP's cost terms and constraint residuals at a trajectory (e.g. FDDP's), unsolved."""
        self.set_weights(weights or self.source.weights)
        self._initial_guess(trajectory)
        return self._read(lambda x: self.opti.value(x, self.opti.initial()), 0.0, solved=False)

    def _initial_guess(self, warm: Solution | None) -> None:
        import pinocchio as pin

        gp, opti, model = self.source, self.opti, self.source.model
        nq, dt = self.sym.nq, gp.plan.dt_s
        if warm is None:  # FDDP's guess with quasi-static torques
            xs = np.array(self.guess_xs)
            us = [u if len(u) else np.zeros(self.sym.nv - 6) for u in gp.problem.quasiStatic(self.guess_xs[:-1])]
        else:
            xs, us = warm.xs, np.nan_to_num(warm.us)
        data = model.createData()
        for k, knot in enumerate(gp.knots):
            if k > 0:
                opti.set_initial(self.dq[k], pin.difference(model, self.qbar[k], xs[k][:nq]))
                opti.set_initial(self.v[k], xs[k][nq:])
            if knot.kind == "running":
                opti.set_initial(self.a[k], (xs[k + 1][nq:] - xs[k][nq:]) / dt)
                opti.set_initial(self.tau[k], us[k])
            if knot.kind != "terminal":
                guess = self._warm_forces(data, knot.kind, xs[k], xs[k + 1], us[k], self.knot_functions[k])
                opti.set_initial(self.f[k], np.concatenate(guess))

    def _warm_forces(self, data, kind: str, x: np.ndarray, x_next: np.ndarray, tau: np.ndarray,
                     fn: KnotFunctions) -> list[np.ndarray]:
        """The contact wrenches (impulses at a heel strike) that best close a knot's dynamics (least squares)."""
        import pinocchio as pin

        model, gp = self.source.model, self.source
        nq, dt = self.sym.nq, gp.plan.dt_s
        q, v = x[:nq], x[nq:]
        if kind == "running":
            rhs = pin.rnea(model, data, q, v, (x_next[nq:] - v) / dt) - np.asarray(self._torques(q, v, tau)).ravel()
        else:  # M (v+ - v-) = J^T Lambda
            zero = np.zeros(model.nv)
            rhs = pin.rnea(model, data, q, zero, x_next[nq:] - v) - pin.rnea(model, data, q, zero, zero)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        blocks = [pin.getFrameJacobian(model, data, gp.contact_frame(p, k), pin.LOCAL_WORLD_ALIGNED)[:s]
                  for (p, k), s in zip(fn.contacts.items(), fn.sizes)]
        if not blocks:
            return []
        f = np.linalg.lstsq(np.vstack(blocks).T, rhs, rcond=None)[0]
        return np.split(f, np.cumsum(fn.sizes)[:-1])

    def _read(self, value, elapsed: float, solved: bool = True) -> IpoptResult:
        import pinocchio as pin

        gp, model = self.source, self.source.model
        nq, nv = self.sym.nq, self.sym.nv
        n = len(gp.knots)
        xs = np.zeros((n, nq + nv))
        us = np.full((n, nv - 6), np.nan)
        forces = {p: np.zeros((n, 3)) for p in FOOT_POINTS}
        terms: dict[str, float] = {}
        contacts = [dict(gp.plan.phases[knot.phase].contacts) for knot in gp.knots]
        for k, (knot, fn) in enumerate(zip(gp.knots, self.knot_functions)):
            dq, v = np.asarray(value(self.dq[k])).ravel(), np.asarray(value(self.v[k])).ravel()
            xs[k] = np.concatenate([pin.integrate(model, self.qbar[k], dq), v])
            a, tau, f = (np.asarray(value(x)).ravel() for x in (self.a[k], self.tau[k], self.f[k]))
            if knot.kind == "running":
                us[k] = tau
                row = 0
                for point, size in zip(fn.contacts, fn.sizes):
                    forces[point][k] = f[row: row + 3]
                    row += size
            else:
                for series in forces.values():
                    series[k] = np.nan
            w = np.asarray(value(self.w[k])).ravel()
            values = np.asarray(fn.terms(self.qbar[k], dq, v, a, tau, f, self.targets[k])).ravel() * w
            for item, val in zip(fn.items, values):
                terms[item.term] = terms.get(item.term, 0.0) + float(val)
        stats = self.opti.stats() if solved else {"return_status": "not solved"}
        # The wall time includes the NLP's expansion on a first solve; IPOPT's own run is timed apart.
        ipopt_s = float(stats.get("t_wall_total", elapsed))
        status = str(stats.get("return_status", "unknown"))
        g, lbg, ubg = (np.asarray(value(x)).ravel() for x in (self.opti.g, self.opti.lbg, self.opti.ubg))
        violation = float(max(np.max(np.maximum(lbg - g, 0.0), initial=0.0), np.max(np.maximum(g - ubg, 0.0), initial=0.0)))
        gap = max((float(np.max(np.abs(np.asarray(value(x))))) for x in self.gaps), default=0.0)
        active: dict[str, int] = {}
        for k, expr, lb, ub, families in self.inequalities:
            val = np.asarray(value(expr)).ravel()
            for family, x, lo, hi in zip(families, val, lb, ub):
                if min(abs(x - lo), abs(hi - x)) < 1e-6:
                    active[family] = active.get(family, 0) + 1
        converged = status == "Solve_Succeeded"
        iterations = stats.get("iter_count", 0)
        solution = Solution(
            time_s=gp.plan.dt_s * np.cumsum([0] + [knot.kind == "running" for knot in gp.knots[:-1]]), xs=xs, us=us, forces_n=forces,
            kinds=[k.kind for k in gp.knots], contacts=contacts,
            phase_index=np.array([k.phase for k in gp.knots]), cost_terms=terms, converged=converged,
            iterations=int(iterations), stop=float(stats["iterations"]["inf_du"][-1]) if stats.get("iterations") else np.nan,
            solve_time_s=ipopt_s, dynamics_gap_max=gap, nq=nq,
            reason="" if converged else f"IPOPT stopped with status {status}")
        return IpoptResult(solution, status, violation, active, setup_time_s=elapsed - ipopt_s)
