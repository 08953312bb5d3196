"""One knot of the CasADi gait NLP: its cost items, dynamics equalities and hard inequalities as SX functions.

Knots with the same signature (kind, contact set, items) share one set of functions; the
CoM and point targets, which move from knot to knot, are inputs (`targets_of`), the other
targets are baked in per phase, and the weights are inputs, so re-weighting never rebuilds.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from forward.casadi.dynamics import SymbolicModel, log3
from forward.cost_spec import CostItem
from forward.gait_problem import BAUMGARTE_GAINS, GaitProblem

# In hard mode these terms are inequalities instead of penalties.
HARD_TERMS = ("friction_cone", "joint_limits", "velocity_limits", "torque_limits", "floor", "a3_clearance")
# Items whose target moves from knot to knot: an input of the knot's functions (flattened).
MOVING_TARGETS = ("com_position", "point_position", "point_rotation", "posture")


class KnotFunctions:
    """SX functions of one knot signature (contacts, items, kind) shared by the knots that have it."""

    def __init__(self, sym: SymbolicModel, gp: GaitProblem, kind: str, contacts: dict[str, str],
                 items: list[CostItem], dt_s: float, mode: str) -> None:
        nq, nv = sym.nq, sym.nv
        self.items = [i for i in items if not (mode == "hard" and i.term in HARD_TERMS)]
        # A terminal knot has no dynamics, hence no contact forces.
        self.contacts = dict(sorted(contacts.items())) if kind != "terminal" else {}
        self.sizes = [6 if k == "6D" else 3 for k in self.contacts.values()]
        nf = sum(self.sizes)
        qbar, dq, v = ca.SX.sym("qbar", nq), ca.SX.sym("dq", nv), ca.SX.sym("v", nv)
        a, tau, f = ca.SX.sym("a", nv), ca.SX.sym("tau", nv - 6), ca.SX.sym("f", nf)
        moving = [i for i in self.items if i.kind in MOVING_TARGETS]
        sizes = [np.size(i.target) for i in moving]
        r = ca.SX.sym("r", sum(sizes))
        starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self._target = {item.name: r[starts[j]: starts[j + 1]] for j, item in enumerate(moving)}
        q = sym.integrate(qbar, dq)
        frames = {p: gp.contact_frame(p, k) for p, k in self.contacts.items()}
        jacobians = {p: sym.frame_jacobian(q, frames[p])[: s, :] for p, s in zip(self.contacts, self.sizes)}
        forces, row = {}, 0
        for p, s in zip(self.contacts, self.sizes):
            forces[p] = f[row: row + s]
            row += s
        values = ca.vertcat(*[self._cost(sym, gp, item, q, v, a, tau, forces) for item in self.items])
        scale = dt_s if kind == "running" else 1.0
        self.terms = ca.Function("terms", [qbar, dq, v, a, tau, f, r],
                                 [scale * values if self.items else ca.SX(0, 1)])
        generalized = sum((jacobians[p].T @ forces[p] for p in self.contacts), ca.SX.zeros(nv))
        if kind == "running":
            dynamics = sym.rnea(q, v, a) - sym.joint_torques(q, v, tau) - generalized
            rest = [self._contact_acceleration(sym, q, v, a, frames[p], s) for p, s in zip(self.contacts, self.sizes)]
        elif kind == "impulse":
            # Here `a` holds v+ and `f` the impulses: M (v+ - v) = J^T Lambda, the new contacts at rest.
            zero = ca.SX.zeros(nv)
            dynamics = sym.rnea(q, zero, a - v) - sym.rnea(q, zero, zero) - generalized
            rest = [jacobians[p] @ a for p in self.contacts]
        else:
            dynamics, rest = ca.SX(0, 1), []
        self.equalities = ca.Function("eq", [qbar, dq, v, a, tau, f], [ca.vertcat(dynamics, *rest)])
        inequalities, self.bounds = self._hard(sym, gp, items, q, v, tau, forces, mode)
        self.inequality = ca.Function("ineq", [qbar, dq, v, a, tau, f], [inequalities])

    def targets_of(self, items: list[CostItem]) -> np.ndarray:
        """The `r` input of `terms` for a knot with these items: its CoM and point targets."""
        kept = {i.name: i for i in items}
        return np.concatenate([np.zeros(0)] + [np.asarray(kept[name].target, dtype=float).ravel()
                                               for name in self._target])

    @staticmethod
    def _contact_acceleration(sym: SymbolicModel, q, v, a, frame: int, size: int) -> ca.SX:
        """Crocoddyl's contact condition: the contact's acceleration + Kd times its velocity = 0.

        A point contact's acceleration is the classical one; a 6D contact's is the spatial one
        (the classical minus omega x v), both in world-aligned axes.
        """
        eps = ca.SX.sym("eps")
        moving = sym.frame_velocity(sym.integrate(q, eps * v), v + eps * a, frame)
        velocity = ca.substitute(moving, eps, 0.0)
        rate = ca.substitute(ca.jacobian(moving, eps), eps, 0.0)
        if size == 6:
            rate = ca.vertcat(rate[:3] - ca.cross(velocity[3:], velocity[:3]), rate[3:])
        return rate[:size] + BAUMGARTE_GAINS[1] * velocity[:size]

    def _cost(self, sym: SymbolicModel, gp: GaitProblem, item: CostItem, q, v, a, tau, forces) -> ca.SX:
        """The item's unweighted activation value, as Crocoddyl computes it (`a`: v+ on an impulse knot)."""
        model = gp.model
        kind = item.kind
        if kind == "com_position":
            return 0.5 * ca.sumsqr(sym.com(q) - self._target[item.name])
        if kind == "point_position":
            return 0.5 * ca.sumsqr(sym.frame_placement(q, model.getFrameId(item.point))[1] - self._target[item.name])
        if kind == "point_rotation":
            rotation = sym.frame_placement(q, model.getFrameId(item.point))[0]
            target = ca.reshape(self._target[item.name], 3, 3).T  # the row-major 3x3 flattened by targets_of
            return 0.5 * ca.sumsqr(log3(ca.mtimes(target.T, rotation)))
        if kind == "point_above":
            z = sym.frame_placement(q, model.getFrameId(item.point))[1][2]
            return 0.5 * ca.fmin(z - item.target, 0.0) ** 2
        if kind == "point_velocity":
            return _weighted_square(sym.frame_velocity(q, v, model.getFrameId(item.point), "local"), item.weights)
        if kind == "control":
            return _weighted_square(tau, item.weights)
        if kind == "joint_acceleration":
            return _weighted_square(a, item.weights)
        if kind == "joint_power":
            return ca.sum1(ca.sqrt(float(item.target) ** 2 + (tau * v[sym.nv - tau.shape[0]:]) ** 2))
        if kind == "angular_momentum":
            return 0.5 * ca.sumsqr(sym.centroidal_momentum(q, v)[3:])
        if kind == "landing_impulse":
            return 0.5 * sum(ca.sumsqr(forces[p][:3]) for p in item.points)
        if kind == "posture":
            r = ca.vertcat(sym.difference(self._target[item.name], q), v)
            return 0.5 * ca.dot(ca.DM(item.weights), r * r)
        if kind == "joint_limits":
            return _outside(q[7:], item.target[0], item.target[1])
        if kind == "velocity_limits":
            return _outside(v[6:], -item.target, item.target)
        if kind == "torque_limits":
            return _outside(tau, -item.target, item.target)
        if kind == "contact_force":
            r = forces[item.point] - ca.DM(item.target)
            return 0.5 * ca.dot(ca.DM(item.weights), r * r)
        # contact_cone
        _, cone = gp.contact_cone(item.point, self.contacts[item.point])
        return _outside(ca.DM(cone.A) @ forces[item.point], cone.lb, cone.ub)

    def _hard(self, sym: SymbolicModel, gp: GaitProblem, items: list[CostItem], q, v, tau, forces,
              mode: str) -> tuple[ca.SX, tuple[np.ndarray, np.ndarray]]:
        """Hard mode's inequalities g(x) with their bounds (lower, upper) and family names."""
        rows, lower, upper, self.families = [], [], [], []
        if mode != "hard":
            return ca.SX(0, 1), (np.zeros(0), np.zeros(0))
        for item in items:
            if item.term not in HARD_TERMS or item.kind == "joint_limits":
                continue
            if item.kind in ("velocity_limits", "torque_limits"):
                rows.append(v[6:] if item.kind == "velocity_limits" else tau)
                lower.append(-item.target)
                upper.append(item.target)
            elif item.kind == "point_above":
                rows.append(sym.frame_placement(q, gp.model.getFrameId(item.point))[1][2])
                lower.append([item.target])
                upper.append([np.inf])
            else:
                _, cone = gp.contact_cone(item.point, self.contacts[item.point])
                rows.append(ca.DM(cone.A) @ forces[item.point])
                lower.append(cone.lb)
                upper.append(cone.ub)
            self.families += [item.term] * (len(lower[-1]))
        if not rows:
            return ca.SX(0, 1), (np.zeros(0), np.zeros(0))
        return ca.vertcat(*rows), (np.concatenate(lower), np.concatenate(upper))


def _weighted_square(x: ca.SX, weights: np.ndarray | None) -> ca.SX:
    """Crocoddyl's (weighted) quadratic activation: 0.5 sum_i w_i x_i^2 (w = 1 without weights)."""
    return 0.5 * (ca.sumsqr(x) if weights is None else ca.dot(ca.DM(weights), x * x))


def _outside(x: ca.SX, lower, upper) -> ca.SX:
    """Crocoddyl's quadratic barrier: 0.5 ||x below lower or above upper||^2."""
    return 0.5 * (ca.sumsqr(ca.fmin(x - ca.DM(lower), 0.0)) + ca.sumsqr(ca.fmax(x - ca.DM(upper), 0.0)))
