"""How a gait that solves the OCP moves when one weight changes: the linearised KKT system, by Riccati.

Differentiating the stationarity conditions (`ioc.estimators.kkt`) with respect to log10 of a
weight gives a linear-quadratic problem on the knots: the OCP's Hessians, its dynamics Jacobians,
zero gaps and, as linear terms, d(gradient)/d(log10 w_j), the term's own gradient times w_j ln 10.
One Riccati recursion (the Hessian part shared by all the weights) and one linear rollout per
weight give dx/d(log10 w_j) on every knot: the sensitivity a bilevel search would measure with one
forward solve per weight.

Two Hessians: "gauss-newton", the ones FDDP uses (no residual or dynamics second derivatives, which
Crocoddyl does not compute), for the cost of one calcDiff; "exact", the Hessian of the Lagrangian
(cost plus costates times dynamics) by central differences of Crocoddyl's exact gradients in each
knot's chart, for 2 ndx calcDiffs of a knot. The first is close enough for a Gauss-Newton
search to descend; the second is the optimum's own sensitivity (what re-solves measure).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from forward.cost_spec import term_of
from forward.gait_problem import GaitProblem
from ioc.estimators.names import HESSIANS

if TYPE_CHECKING:
    from forward.solution import Solution
    from ioc.estimators.demonstration import Demonstration

# Added to every Quu: the Riccati recursion of the gait's Gauss-Newton model is positive definite
# (the torque term), this only guards its factorisation against round-off.
QUU_REGULARISATION = 1e-9
# The regularisations of Quu and Vxx a failed backward pass is restarted with (the first: none but Quu's guard).
REGULARISATIONS = (0.0, 1e-6, 1e-3, 1.0, 1e3)
# Tangent-space length of the probe along a sensitivity: small against the gait, large against round-off.
PROBE = 1e-3
# Central-difference step on the gradients (tangent space and controls): truncation and round-off
# are both ~1e-10 of the Hessian at this step on the gait's knots.
HESSIAN_STEP = 1e-6


def weight_sensitivities(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray],
                         names: tuple[str, ...], hessian: str = "gauss-newton") -> np.ndarray:
    """d(state)/d(log10 weight) for each named term: (len(names), knots, ndx), tangent space, x_0 fixed.

    A name is a term ("a1_com": under weights per phase, a factor on it in every phase at once) or a
    term in one contact phase ("flexing_RF/a1_com", the knots of that phase only). hessian: "gauss-newton" (FDDP's) or "exact" (the Lagrangian's, by differences of gradients).
    """
    from ioc.estimators.stationarity import crocoddyl_derivatives

    if hessian not in HESSIANS:
        raise ValueError(f"hessian={hessian!r}: use one of {', '.join(HESSIANS)}")
    item_weights = problem.item_weights()
    knots = crocoddyl_derivatives(problem, xs, us)  # calc + calcDiff at (xs, us)
    datas = _datas(problem)
    hessians = (lagrangian_hessians(problem, xs, us, datas) if hessian == "exact"
                else _gauss_newton_hessians(knots, datas))
    n_w, ndx = len(names), problem.state.ndx
    phases = problem.phase_names()
    # The linear terms: d(Lx, Lu)/d(log10 w_j) per knot.
    lin_x, lin_u = [], []
    for knot, derivs, weights in zip(problem.knots, knots, item_weights):
        gx = np.zeros((ndx, n_w))
        gu = np.zeros((derivs.Fu.shape[1] if derivs.Fu is not None else 0, n_w))
        for item in derivs.items:
            term = term_of(item.name)
            for j in (names.index(n) for n in (term, f"{phases[knot.phase]}/{term}") if n in names):
                scale = np.log(10.0) * weights[item.name]
                gx[:, j] += scale * item.Lx
                if gu.shape[0]:
                    gu[:, j] += scale * item.Lu
        lin_x.append(gx)
        lin_u.append(gu)
    gains = _regularised_backward(knots, hessians, lin_x, lin_u)
    n = len(knots) - 1
    dx = np.zeros((n + 1, ndx, n_w))
    for k in range(n):
        A, B = knots[k].Fx, knots[k].Fu
        step = A @ dx[k]
        if gains[k] is not None:
            K, kff = gains[k]
            step = step + B @ (kff + K @ dx[k])
        dx[k + 1] = step
    return np.moveaxis(dx, 2, 0)


def _blocks(Lxx: np.ndarray, Luu: np.ndarray | None, Lxu: np.ndarray | None) -> dict:
    return {"Lxx": Lxx, "Luu": Luu, "Lxu": Lxu}


def _datas(problem: GaitProblem) -> list:
    shooting = problem.problem
    return list(shooting.runningDatas) + [shooting.terminalData]


def _gauss_newton_hessians(knots: list, datas: list) -> list[dict]:
    """FDDP's Hessians of every knot, as calcDiff left them in the action datas."""
    return [_blocks(np.asarray(d.Lxx), np.asarray(d.Luu) if k.Fu is not None else None,
                    np.asarray(d.Lxu) if k.Fu is not None else None) for k, d in zip(knots, datas)]


def _regularised_backward(knots: list, hessians: list[dict], lin_x: list, lin_u: list,
                          values: list | None = None) -> list:
    """_backward restarted, as FDDP does, with a larger regularisation of Quu and Vxx while it fails (Quu
    not positive definite, or values running off); at a converged gait the first holds."""
    for regularisation in REGULARISATIONS:
        gains = _backward(knots, hessians, lin_x, lin_u, regularisation, values)
        if gains is not None:
            return gains
    raise np.linalg.LinAlgError(f"the Riccati pass fails even regularised by {REGULARISATIONS[-1]:g}: the "
                                "trajectory is too far from a solve for its sensitivities")


def _backward(knots: list, hessians: list[dict], lin_x: list, lin_u: list, regularisation: float,
              values: list | None = None) -> list | None:
    """The Riccati gains (K, k) of every knot with a control, or None if the pass fails; values, if given,
    gets the value's gradient Vx of every knot."""
    n = len(knots) - 1
    Vxx = hessians[n]["Lxx"].copy()
    Vx = lin_x[n].copy()
    gains: list[tuple | None] = [None] * n
    if values is not None:
        values[:] = [None] * n + [Vx]
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n - 1, -1, -1):
            A, B, H = knots[k].Fx, knots[k].Fu, hessians[k]
            Qxx = H["Lxx"] + A.T @ Vxx @ A
            Qx = lin_x[k] + A.T @ Vx
            if B is not None and B.shape[1]:
                Quu = H["Luu"] + B.T @ Vxx @ B + max(regularisation, QUU_REGULARISATION) * np.eye(B.shape[1])
                Qux = H["Lxu"].T + B.T @ Vxx @ A
                try:
                    factor = cho_factor(Quu)
                except (np.linalg.LinAlgError, ValueError):
                    return None
                K = -cho_solve(factor, Qux)
                kff = -cho_solve(factor, lin_u[k] + B.T @ Vx)
                Vxx = Qxx + Qux.T @ K
                Vx = Qx + Qux.T @ kff
                gains[k] = (K, kff)
            else:
                Vxx, Vx = Qxx, Qx
            Vxx = 0.5 * (Vxx + Vxx.T)
            if regularisation:
                Vxx += regularisation * np.eye(len(Vxx))
            if not (np.all(np.isfinite(Vxx)) and np.all(np.isfinite(Vx))):
                return None
            if values is not None:
                values[k] = Vx
    return gains


def lagrangian_hessians(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray], datas: list) -> list[dict]:
    """Per knot, the exact Hessian of the Lagrangian in the knot's chart x = x_k (+) dx: blocks Lxx, Luu, Lxu.

    The Hessian of a cost item a(r(x, u)) is Rx^T a''(r) Rx, FDDP's own (a barrier's curvature on
    the side it is on), plus a'(r) . r'': the second part and the costates' lambda . f'' are central
    differences of Rx^T a'(r) and Fx^T lambda along the state with a'(r) held at the knot, so no
    difference crosses the kink of a barrier the gait touches. The costates are `_costates`'; the
    next state is read in the chart at x_k+1, so the free flyer's group operations' second
    derivatives are in too. The contact dynamics and every residual are linear in the
    torques: Luu is FDDP's, exact. datas: the action datas of a calc and calcDiff at (xs, us).
    """
    from crocoddyl import Jcomponent

    shooting, state, ndx = problem.problem, problem.state, problem.state.ndx
    models = list(shooting.runningModels) + [shooting.terminalModel]
    n = len(models) - 1
    costates = _costates(problem, datas)
    out = []
    for k, (knot, model) in enumerate(zip(problem.knots, models)):
        nominal = datas[k]
        cost_datas, dt = problem.knot_cost_data(knot, nominal)
        slopes = {item: dt * knot.costs.sum.costs[item].weight * np.asarray(cost_datas[item].activation.Ar).copy()
                  for item in knot.costs.multipliers}
        data, x_k, nu = model.createData(), np.asarray(xs[k]), model.nu if k < n else 0

        def gradient(dx: np.ndarray) -> np.ndarray:
            x = state.integrate(x_k, dx)
            if k < n:
                model.calc(data, x, np.asarray(us[k]))
                model.calcDiff(data, x, np.asarray(us[k]))
                adjoint = _first(state.Jdiff(np.asarray(xs[k + 1]), data.xnext, Jcomponent.second)).T @ costates[k + 1]
                gx, gu = np.asarray(data.Fx).T @ adjoint, np.asarray(data.Fu).T @ adjoint
            else:
                model.calc(data, x)
                model.calcDiff(data, x)
                gx, gu = np.zeros(ndx), np.zeros(0)
            items = problem.knot_cost_data(knot, data)[0]
            for item, slope in slopes.items():
                residual = items[item].residual
                gx = gx + np.asarray(residual.Rx).T @ slope
                if nu:
                    gu = gu + np.asarray(residual.Ru).T @ slope
            return np.concatenate([_first(state.Jintegrate(x_k, dx, Jcomponent.second)).T @ gx, gu])

        columns = np.empty((ndx + nu, ndx))
        for i in range(ndx):
            step = np.zeros(ndx)
            step[i] = HESSIAN_STEP
            columns[:, i] = (gradient(step) - gradient(-step)) / (2 * HESSIAN_STEP)
        Lxx = np.asarray(nominal.Lxx) + 0.5 * (columns[:ndx] + columns[:ndx].T)
        if nu:
            out.append(_blocks(Lxx, np.asarray(nominal.Luu).copy(), np.asarray(nominal.Lxu) + columns[ndx:].T))
        else:
            out.append(_blocks(Lxx, None, None))
    return out


def _costates(problem: GaitProblem, datas: list) -> list[np.ndarray | None]:
    """The multipliers of the dynamics at a (nearly) stationary gait: the value gradients Vx of FDDP's
    Gauss-Newton backward pass (None at x_0, which is given).

    At an exact optimum they equal the adjoint recursion's lambda_k = Lx_k + Fx_k^T lambda_k+1, but
    the recursion carries a converged solve's small residual in Lu back through the contacts'
    stabilised dynamics, which amplify it about twofold a knot (s02, four phases: the controls'
    stationarity off by 240 times |Lu| at x_0); the backward pass takes out each knot's residual
    with its Newton step, as FDDP does.
    """
    from forward.gait_problem import KnotDerivatives

    knots = [KnotDerivatives(knot.kind, [], np.asarray(d.Fx) if knot.kind != "terminal" else None,
                             np.asarray(d.Fu) if knot.kind == "running" else None)
             for knot, d in zip(problem.knots, datas)]
    values: list = []
    _regularised_backward(knots, _gauss_newton_hessians(knots, datas), [np.asarray(d.Lx)[:, None] for d in datas],
                          [np.asarray(d.Lu)[:, None] if k.Fu is not None else np.zeros((0, 1))
                           for k, d in zip(knots, datas)], values)
    return [None if v is None else v[:, 0] for v in values]


def _first(matrices) -> np.ndarray:
    """A copy of the first matrix of a Crocoddyl Jacobian list, taken while the list holds its memory
    (an element read off a temporary list points into freed memory)."""
    return np.array(matrices[0])


def moved_states(problem: GaitProblem, xs: np.ndarray, dx: np.ndarray, step: float) -> np.ndarray:
    """The states x_k (+) step * dx_k on the state manifold."""
    state = problem.state
    return np.array([state.integrate(np.asarray(x), step * d) for x, d in zip(xs, dx)])


def angle_jacobian(problem: GaitProblem, solution: Solution, demonstration: Demonstration, residuals: np.ndarray,
                   names: tuple[str, ...], hessian: str = "gauss-newton") -> np.ndarray:
    """d(angle residuals)/d(log10 w) of the named terms along the linearised KKT conditions at a solution.

    `problem` must be weighted as the solution was solved; each column costs an angle evaluation,
    not a solve: the states move by a small step along their sensitivity.
    """
    from ioc.estimators.demonstration import angle_residuals

    xs, us = solution.trajectory()
    columns = []
    for dx in weight_sensitivities(problem, xs, us, names, hessian):
        size = float(np.max(np.abs(dx)))
        if size == 0.0:  # the term has no item on this gait: its weight moves nothing
            columns.append(np.zeros_like(residuals))
            continue
        h = PROBE / size
        moved = replace(solution, xs=moved_states(problem, solution.xs, dx, h))
        columns.append((angle_residuals(moved, demonstration) - residuals) / h)
    return np.column_stack(columns)
