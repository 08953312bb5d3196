"""Segments no marker observes, given the cohort's motion (models/held_posture.json).

A trunk or arm whose landmarks a marker set lacks is held out of the IK (ioc.mocap.scaling); its
joints then follow the shipped subjects' mean pattern over the stride of their side's foot,
placed on the trial's own foot strikes, so that the inverse dynamics and the forward problem see
an arm that swings as arms do rather than one frozen at an arbitrary pose.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import pinocchio as pin

from ioc.paths import models_dir

PATTERN_POINTS = 51  # samples of a pattern over the stride, both strikes included


def stride_side(joint: str) -> str:
    """The foot ('r' or 'l') whose stride a joint's pattern runs over: its own side's, the right one's for the trunk."""
    return "l" if joint.startswith("left_") else "r"


@lru_cache(maxsize=1)
def _table() -> dict:
    return json.loads((models_dir() / "held_posture.json").read_text())


def held_posture() -> dict[str, float]:
    """Each upper-body joint's held angle (rad) in a static pose: its pattern's mean."""
    return dict(_table()["joints_rad"])


def stride_fraction(time_s: np.ndarray, strikes: Sequence[float]) -> np.ndarray:
    """Each time's place in its stride (0..1) between successive strikes, carried on periodically past the first and last."""
    strikes = np.sort(np.asarray(strikes, dtype=float))
    if len(strikes) < 2:
        raise ValueError("a stride needs two strikes of one foot")
    stride = float(np.mean(np.diff(strikes)))
    index = np.clip(np.searchsorted(strikes, time_s, side="right") - 1, 0, len(strikes) - 2)
    inside = (time_s >= strikes[0]) & (time_s <= strikes[-1])
    local = (time_s - strikes[index]) / (strikes[index + 1] - strikes[index])
    outside = ((time_s - strikes[0]) / stride) % 1.0
    return np.where(inside, local, outside)


def held_motion(model: pin.Model, q: np.ndarray, time_s: np.ndarray, strikes: dict[str, Sequence[float]],
                joints: Sequence[str]) -> np.ndarray:
    """q (T, nq) with each held joint set to the cohort's pattern on the trial's strides (strikes: side -> times).

    A foot with one strike only borrows the other foot's stride time, shifted to its strike.
    """
    pattern = _table()["pattern_rad"]
    grid = np.linspace(0.0, 1.0, PATTERN_POINTS)
    out = np.array(q, dtype=float, copy=True)
    fractions = {}
    for side in ("r", "l"):
        mine = sorted(strikes.get(side, ()))
        other = sorted(strikes.get("l" if side == "r" else "r", ()))
        if len(mine) < 2 and len(other) >= 2 and mine:
            stride = float(np.mean(np.diff(other)))
            mine = [mine[0], mine[0] + stride]
        if len(mine) < 2:
            raise ValueError(f"the trial has {len(mine)} strike(s) of the {'right' if side == 'r' else 'left'} "
                             "foot: the held segments' motion needs a stride")
        fractions[side] = stride_fraction(time_s, mine)
    for joint in joints:
        out[:, model.idx_qs[model.getJointId(joint)]] = np.interp(fractions[stride_side(joint)], grid, pattern[joint])
    return out
