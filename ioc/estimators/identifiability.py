"""Which weights a gait's angles pin down: how far the angle loss moves when a weight halves or doubles.

The bilevel search measures it with forward solves (two per weight). The single-level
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

import numpy as np

# A weight is identifiable when halving or doubling it moves the angle RMSE by more than this
# (degrees): a tenth of a degree is 1-2 % of a fitted subject's RMSE (5-7 deg), a change no
# Table I comparison would notice.
MIN_LOSS_CHANGE_DEG = 0.1
FACTOR_TWO_DECADES = float(np.log10(2.0))


def verdict(change_deg: float, active: bool, min_loss_change_deg: float = MIN_LOSS_CHANGE_DEG) -> dict:
    """Identifiable or not, and why not: "inactive" (its term acts nowhere on the gait) or "flat"."""
    if not active:
        return {"identifiable": False, "cause": "inactive"}
    if change_deg > min_loss_change_deg:
        return {"identifiable": True}
    return {"identifiable": False, "cause": "flat"}  # the loss moves by less than min_loss_change_deg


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
        out[name] = {**verdict(rise, bool(np.any(column)), min_loss_change_deg), "loss_change_half": alone[0],
                     "loss_change_double": alone[1], "loss_rise_refitted_deg": rise}
    return out


def _refitted_loss(residuals: np.ndarray, others: np.ndarray) -> float:
    """The residuals' norm once the other weights' columns have removed what they can (least squares)."""
    if others.shape[1] == 0 or not np.any(others):
        return float(np.linalg.norm(residuals))
    step, *_ = np.linalg.lstsq(others, -residuals, rcond=1e-10)
    return float(np.linalg.norm(residuals + others @ step))
