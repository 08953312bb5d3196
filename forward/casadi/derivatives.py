"""Exact first derivatives of the gait OCP from the CasADi functions, in Crocoddyl's variables.

The NLP of `forward.casadi.problem` has (q, v, a, tau, f) per knot; an action model has the state
x = (q, v) and the torques u, with (a, f) fixed by the contact dynamics. Here the implicit
function theorem on the NLP's own equalities gives, per knot, what Crocoddyl's calcDiff gives:
each cost item's unweighted gradient in x and u, and the Jacobians Fx, Fu of the next state
(in the tangent space), so the two derivative backends can be compared term by term.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from forward.casadi.dynamics import SymbolicModel
from forward.casadi.knot import KnotFunctions
from forward.casadi.problem import CasadiGaitProblem
from forward.gait_problem import ItemGradients, KnotDerivatives


class _Linearisation:
    """The CasADi Jacobians of one knot signature at x = (q + dq, v), u, with (a, f) implicit."""

    def __init__(self, sym: SymbolicModel, fn: KnotFunctions, kind: str, dt_s: float) -> None:
        nq, nv = sym.nq, sym.nv
        nf = sum(fn.sizes)
        qbar, qnext = ca.SX.sym("qbar", nq), ca.SX.sym("qnext", nq)
        dq, v, tau = ca.SX.sym("dq", nv), ca.SX.sym("v", nv), ca.SX.sym("tau", nv - 6)
        a, f = ca.SX.sym("a", nv), ca.SX.sym("f", nf)
        r = ca.SX.sym("r", fn.terms.size1_in(6))
        x, u, y = ca.vertcat(dq, v), tau, ca.vertcat(a, f)
        terms = fn.terms(qbar, dq, v, a, tau, f, r)
        outputs = [ca.jacobian(terms, x), ca.jacobian(terms, u), ca.jacobian(terms, y)]
        if kind != "terminal":
            eq = fn.equalities(qbar, dq, v, a, tau, f)
            q = sym.integrate(qbar, dq)
            if kind == "running":
                v_next = v + a * dt_s
                q_next = sym.integrate(q, v_next * dt_s)
            else:  # an impulse keeps q; `a` holds the velocity after it
                v_next, q_next = a, q
            nxt = ca.vertcat(sym.difference(qnext, q_next), v_next)
            outputs += [eq, ca.jacobian(eq, x), ca.jacobian(eq, u), ca.jacobian(eq, y),
                        ca.jacobian(nxt, x), ca.jacobian(nxt, u), ca.jacobian(nxt, y)]
        self.function = ca.Function("lin", [qbar, qnext, dq, v, tau, a, f, r], outputs)
        self.ny = nv + nf


def knot_derivatives(nlp: CasadiGaitProblem, xs: list[np.ndarray], us: list[np.ndarray]) -> list[KnotDerivatives]:
    """Per knot, each item's gradients and the dynamics Jacobians at a trajectory (xs, us)."""
    import pinocchio as pin

    gp, sym = nlp.source, nlp.sym
    nq, nv, dt = sym.nq, sym.nv, gp.plan.dt_s
    cache: dict[int, _Linearisation] = {}
    out = []
    for k, (knot, fn) in enumerate(zip(gp.knots, nlp.knot_functions)):
        lin = cache.get(id(fn))
        if lin is None:
            lin = cache[id(fn)] = _Linearisation(sym, fn, knot.kind, dt)
        q, v = np.asarray(xs[k][:nq]), np.asarray(xs[k][nq:])
        tau = np.asarray(us[k]) if knot.kind == "running" else np.zeros(nv - 6)
        zero_y = np.zeros(lin.ny)
        targets = nlp.targets[k]
        res = lin.function(q, q, np.zeros(nv), v, tau, zero_y[:nv], zero_y[nv:], targets)
        if knot.kind == "terminal":
            Tx, Tu = np.asarray(res[0]), np.asarray(res[1])
            out.append(KnotDerivatives(knot.kind, _items(fn, Tx, Tu, knot.kind), None, None))
            continue
        # The equalities are linear in y = (a, f): one Newton step from zero solves them.
        eq, Cy = np.asarray(res[3]).ravel(), np.asarray(res[6])
        y = np.linalg.solve(Cy, -eq)
        # Crocoddyl's Fx lives in the tangent space at the model's next state (the same Euler
        # step, or an impulse's unchanged q), not the demonstration's.
        q_model = pin.integrate(gp.model, q, (v + y[:nv] * dt) * dt) if knot.kind == "running" else q
        res = lin.function(q, q_model, np.zeros(nv), v, tau, y[:nv], y[nv:], targets)
        Tx, Tu, Ty, _, Cx, Cu, Cy, Nx, Nu, Ny = (np.asarray(r) for r in res[:10])
        Yx, Yu = np.linalg.solve(Cy, -Cx), np.linalg.solve(Cy, -Cu)
        Fx, Fu = Nx + Ny @ Yx, Nu + Ny @ Yu
        out.append(KnotDerivatives(knot.kind, _items(fn, Tx + Ty @ Yx, Tu + Ty @ Yu, knot.kind), Fx,
                                   Fu if knot.kind == "running" else None))
    return out


def _items(fn: KnotFunctions, Tx: np.ndarray, Tu: np.ndarray, kind: str) -> list[ItemGradients]:
    """Each item's gradients; an impulse or terminal knot has no controls."""
    return [ItemGradients(item.name, item.multiplier, Tx[i], Tu[i] if kind == "running" else np.zeros(0))
            for i, item in enumerate(fn.items)]
