"""How a gait that solves the OCP moves when one weight changes: the linearised KKT system, by Riccati.

Differentiating the stationarity conditions (`ioc.estimators.kkt`) with respect to log10 of a
weight gives a linear-quadratic problem on the knots: the OCP's Hessians (the Gauss-Newton ones
FDDP uses), its dynamics Jacobians, zero gaps and, as linear terms, d(gradient)/d(log10 w_j), the
term's own gradient times w_j ln 10. One Riccati recursion (the Hessian part shared by all the
weights) and one linear rollout per weight give dx/d(log10 w_j) on every knot: the sensitivity a
bilevel search would measure with one forward solve per weight, here for the cost of one calcDiff.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from forward.cost_spec import term_of
from forward.gait_problem import GaitProblem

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


def weight_sensitivities(problem: GaitProblem, xs: list[np.ndarray], us: list[np.ndarray],
                         names: tuple[str, ...]) -> np.ndarray:
    """d(state)/d(log10 weight) for each named term: (len(names), knots, ndx), tangent space, x_0 fixed.

    Under weights per phase, a name stands for a factor on its term in every phase at once.
    """
    from ioc.estimators.stationarity import crocoddyl_derivatives

    item_weights = problem.item_weights()
    knots = crocoddyl_derivatives(problem, xs, us)  # calc + calcDiff at (xs, us)
    shooting = problem.problem
    datas = list(shooting.runningDatas) + [shooting.terminalData]
    n_w, ndx = len(names), problem.state.ndx
    # The linear terms: d(Lx, Lu)/d(log10 w_j) per knot.
    lin_x, lin_u = [], []
    for derivs, weights in zip(knots, item_weights):
        gx = np.zeros((ndx, n_w))
        gu = np.zeros((derivs.Fu.shape[1] if derivs.Fu is not None else 0, n_w))
        for item in derivs.items:
            term = term_of(item.name)
            if term in names:
                j = names.index(term)
                scale = np.log(10.0) * weights[item.name]
                gx[:, j] += scale * item.Lx
                if gu.shape[0]:
                    gu[:, j] += scale * item.Lu
        lin_x.append(gx)
        lin_u.append(gu)
    # As FDDP does, a backward pass that fails (Quu not positive definite, or values running off)
    # is restarted with a larger regularisation of Quu and Vxx; at a converged gait the first holds.
    for regularisation in REGULARISATIONS:
        gains = _backward(knots, datas, lin_x, lin_u, regularisation)
        if gains is not None:
            break
    else:
        raise np.linalg.LinAlgError(f"the Riccati pass fails even regularised by {REGULARISATIONS[-1]:g}: the "
                                    "trajectory is too far from a solve for its sensitivities")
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


def _backward(knots: list, datas: list, lin_x: list, lin_u: list, regularisation: float) -> list | None:
    """The Riccati gains (K, k) of every knot with a control, or None if the pass fails."""
    n = len(knots) - 1
    Vxx = np.asarray(datas[n].Lxx).copy()
    Vx = lin_x[n].copy()
    gains: list[tuple | None] = [None] * n
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n - 1, -1, -1):
            A, B, data = knots[k].Fx, knots[k].Fu, datas[k]
            Qxx = np.asarray(data.Lxx) + A.T @ Vxx @ A
            Qx = lin_x[k] + A.T @ Vx
            if B is not None and B.shape[1]:
                Quu = np.asarray(data.Luu) + B.T @ Vxx @ B + max(regularisation, QUU_REGULARISATION) * np.eye(B.shape[1])
                Qux = np.asarray(data.Lxu).T + B.T @ Vxx @ A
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
    return gains


def moved_states(problem: GaitProblem, xs: np.ndarray, dx: np.ndarray, step: float) -> np.ndarray:
    """The states x_k (+) step * dx_k on the state manifold."""
    state = problem.state
    return np.array([state.integrate(np.asarray(x), step * d) for x, d in zip(xs, dx)])


def angle_jacobian(problem: GaitProblem, solution: Solution, demonstration: Demonstration, residuals: np.ndarray,
                   names: tuple[str, ...]) -> np.ndarray:
    """d(angle residuals)/d(log10 w) of the named terms along the linearised KKT conditions at a solution.

    `problem` must be weighted as the solution was solved; each column costs an angle evaluation,
    not a solve: the states move by a small step along their sensitivity.
    """
    from ioc.estimators.demonstration import angle_residuals

    xs, us = solution.trajectory()
    columns = []
    for dx in weight_sensitivities(problem, xs, us, names):
        size = float(np.max(np.abs(dx)))
        if size == 0.0:  # the term has no item on this gait: its weight moves nothing
            columns.append(np.zeros_like(residuals))
            continue
        h = PROBE / size
        moved = replace(solution, xs=moved_states(problem, solution.xs, dx, h))
        columns.append((angle_residuals(moved, demonstration) - residuals) / h)
    return np.column_stack(columns)
