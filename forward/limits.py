"""The paper's admissible sets (4a)-(4c): joint position, velocity and torque limits per joint.

A `JointLimits` table holds, per actuated joint, its range (rad), its largest speed (rad/s) and
its largest torque per kilogram of body mass (N·m/kg), so one table serves every subject: the
torque a joint can give is scaled by the subject's mass, its range and speed are not. The
shipped table (`models/joint_limits.csv`) says where each number comes from.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

COLUMNS = ("joint", "lower_rad", "upper_rad", "velocity_rad_s", "effort_nm_per_kg", "source")


class LimitsError(ValueError):
    """A limits table that does not fit the model (missing joints, bad numbers)."""


@dataclass(frozen=True)
class JointLimits:
    """Limits of the model's actuated joints, in the order of its velocity vector (v[6:])."""

    joints: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    velocity_rad_s: np.ndarray
    effort_nm: np.ndarray  # for this subject: the table's N·m/kg times the body mass

    @classmethod
    def from_model(cls, model: pin.Model) -> JointLimits:
        """The limits a pin.Model carries itself (its URDF's, unscaled)."""
        names = actuated_joints(model)
        return cls(tuple(names), model.lowerPositionLimit[7:].copy(), model.upperPositionLimit[7:].copy(),
                   model.velocityLimit[6:].copy(), model.effortLimit[6:].copy())

    @classmethod
    def from_csv(cls, path: Path, model: pin.Model, mass_kg: float) -> JointLimits:
        """The table's limits for a model's joints, torques scaled to `mass_kg`."""
        path = Path(path)
        with path.open(newline="") as fh:
            reader = csv.DictReader(row for row in fh if not row.startswith("#"))
            missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise LimitsError(f"{path}: missing column(s) {', '.join(missing)}; expected {', '.join(COLUMNS)}")
            rows = {row["joint"]: row for row in reader}
        names = actuated_joints(model)
        absent = [n for n in names if n not in rows]
        if absent:
            raise LimitsError(f"{path}: no limits for joint(s) {', '.join(absent)}")
        values = {c: np.array([_number(path, rows[n], c) for n in names]) for c in COLUMNS[1:5]}
        bad = [n for n, lo, hi in zip(names, values["lower_rad"], values["upper_rad"]) if not lo < hi]
        bad += [n for n, v, e in zip(names, values["velocity_rad_s"], values["effort_nm_per_kg"]) if v <= 0 or e <= 0]
        if bad:
            raise LimitsError(f"{path}: joint(s) {', '.join(bad)} need lower < upper and positive velocity and effort")
        return cls(tuple(names), values["lower_rad"], values["upper_rad"], values["velocity_rad_s"],
                   values["effort_nm_per_kg"] * float(mass_kg))

    def applied_to(self, model: pin.Model) -> pin.Model:
        """A copy of the model carrying these limits (position, velocity and effort)."""
        model = pin.Model(model)
        lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
        lower[7:], upper[7:] = self.lower_rad, self.upper_rad
        velocity, effort = model.velocityLimit.copy(), model.effortLimit.copy()
        velocity[6:], effort[6:] = self.velocity_rad_s, self.effort_nm
        model.lowerPositionLimit, model.upperPositionLimit = lower, upper
        model.velocityLimit, model.effortLimit = velocity, effort
        return model

    def ratios(self, v: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """|v| / velocity limit and |tau| / effort limit per joint (rows: knots; NaN rows kept)."""
        return np.abs(v) / self.velocity_rad_s, np.abs(tau) / self.effort_nm


def actuated_joints(model: pin.Model) -> list[str]:
    """Names of the model's one-DoF joints, in velocity order (the free-flyer excluded)."""
    return [model.names[j] for j in range(2, model.njoints)]


def _number(path: Path, row: dict, column: str) -> float:
    try:
        return float(row[column])
    except (TypeError, ValueError):
        raise LimitsError(f"{path}: joint {row['joint']}: {column} must be a number, got {row[column]!r}") from None
