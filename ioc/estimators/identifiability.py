"""Which weights a gait's angles pin down: how far the angle loss moves when a weight halves or doubles.

The bilevel search measures it with forward solves (two per weight, `verdict`). The single-level
fit measures it on its own linear model: the angle residuals r (their norm is the loss) move with
log10 of the free weights along the OCP's linearised KKT conditions (`ioc.estimators.sensitivity`),
one Jacobian J for the cost of one calcDiff. There a weight is judged with the others refitted:
its column of J is stepped by +-log10(2) and the other columns absorb what they can (least
squares), so a direction the angles cannot see, one weight trading against another, leaves each
of them unidentifiable, which a one-weight-at-a-time test misses. That linear model is no
stand-in for solves: on s07's fitted weights, at their converged gait, it gave a2 -0.12/+0.24 deg
where halving and doubling by solves gave +0.23/+0.44 deg.

The threshold is absolute, in degrees of the loss: a relative one says nothing near a zero loss
(a synthetic optimum), where every change is large against the loss itself.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from forward.gait_problem import GaitProblem
    from forward.solution import Solution
    from ioc.estimators.demonstration import Demonstration

# A weight is identifiable when halving or doubling it moves the angle RMSE by more than this
# (degrees): a tenth of a degree is 1-2 % of a fitted subject's RMSE (5-7 deg), a change no
# Table I comparison would notice.
MIN_LOSS_CHANGE_DEG = 0.1
# Tangent-space length of the probe along a sensitivity: small against the gait, large against round-off.
PROBE = 1e-3
FACTOR_TWO_DECADES = float(np.log10(2.0))


def loss_jacobian(problem: GaitProblem, solution: Solution, demonstration: Demonstration,
                  free: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The angle residuals of a solution and their Jacobian in log10 of the free weights (at the problem's weights)."""
    from ioc.estimators.demonstration import angle_residuals
    from ioc.estimators.sensitivity import moved_states, weight_sensitivities

    residuals = angle_residuals(solution, demonstration)
    xs, us = solution.trajectory()
    columns = []
    for dx in weight_sensitivities(problem, xs, us, free):
        size = float(np.max(np.abs(dx)))
        if size == 0.0:  # the term has no item on this gait: its weight moves nothing
            columns.append(np.zeros_like(residuals))
            continue
        h = PROBE / size
        moved = replace(solution, xs=moved_states(problem, solution.xs, dx, h))
        columns.append((angle_residuals(moved, demonstration) - residuals) / h)
    return residuals, np.column_stack(columns)


def verdict(change_half: float, change_double: float, active: bool,
            min_loss_change_deg: float = MIN_LOSS_CHANGE_DEG, judged_change: float | None = None) -> dict:
    """One weight's entry: its loss changes, identifiable or not, and why not ("inactive" or "flat")."""
    change = max(abs(change_half), abs(change_double)) if judged_change is None else judged_change
    entry = {"identifiable": bool(active and change > min_loss_change_deg),
             "loss_change_half": change_half, "loss_change_double": change_double}
    if not active:
        entry["cause"] = "inactive"  # no item of its term on this gait: its weight moves nothing
    elif not entry["identifiable"]:
        entry["cause"] = "flat"  # the loss moves by less than min_loss_change_deg
    return entry


def identifiability(residuals: np.ndarray, jacobian: np.ndarray, free: tuple[str, ...],
                    min_loss_change_deg: float = MIN_LOSS_CHANGE_DEG) -> dict:
    """Per free weight on the linear model: the loss change when it alone halves and doubles, and the verdict on the rise with the others refitted."""
    loss = float(np.linalg.norm(residuals))
    out = {}
    for j, name in enumerate(free):
        column = jacobian[:, j]
        alone = [float(np.linalg.norm(residuals + column * d) - loss) for d in (-FACTOR_TWO_DECADES, FACTOR_TWO_DECADES)]
        others = np.delete(jacobian, j, axis=1)
        refitted = [_refitted_loss(residuals + column * d, others)
                    for d in (-FACTOR_TWO_DECADES, 0.0, FACTOR_TWO_DECADES)]
        rise = max(refitted[0], refitted[2]) - refitted[1]
        out[name] = verdict(*alone, bool(np.any(column)), min_loss_change_deg, judged_change=rise)
        out[name]["loss_rise_refitted_deg"] = rise
    return out


def _refitted_loss(residuals: np.ndarray, others: np.ndarray) -> float:
    """The residuals' norm once the other weights' columns have removed what they can (least squares)."""
    if others.shape[1] == 0 or not np.any(others):
        return float(np.linalg.norm(residuals))
    step, *_ = np.linalg.lstsq(others, -residuals, rcond=1e-10)
    return float(np.linalg.norm(residuals + others @ step))
