"""The posture term's per-degree-of-freedom profile: how strongly each DoF is held, in q and in v.

F6 of the paper pulls the state towards the phase's posture with one weight a6. Weighting every
DoF alike leaves the redundant ones (pelvis orientation, spine) free to move wherever the torque
term is cheapest; a profile weights them per DoF (as Crocoddyl's biped template weighs its
base orientation apart from its joints), and a6 stays the single scale the IOC fits. The
profile is data (`models/posture_profile.json`): ordered rules of DoF-name patterns, the first
that matches a DoF gives its position weight (per rad^2 or m^2) and velocity weight (per
(rad/s)^2 or (m/s)^2; the velocity target is zero).
"""

from __future__ import annotations

import fnmatch
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

# The free-flyer's tangent components (Pinocchio's order: linear, then angular, local frame).
BASE_DOFS = ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_rx", "pelvis_ry", "pelvis_rz")


class ProfileError(ValueError):
    """A posture profile that does not cover the model or holds bad numbers."""


def dof_names(model: pin.Model) -> list[str]:
    """A name per velocity component: the pelvis's six, then each joint's name."""
    return list(BASE_DOFS) + [model.names[j] for j in range(2, model.njoints)]


@dataclass(frozen=True)
class PostureProfile:
    """Per-DoF weights of the posture term over the state x = (q, v): (2 nv,) activation weights."""

    dofs: tuple[str, ...]
    position: np.ndarray  # (nv,)
    velocity: np.ndarray  # (nv,)

    @property
    def weights(self) -> np.ndarray:
        """The state activation's weights (position block, then velocity block)."""
        return np.concatenate([self.position, self.velocity])

    @classmethod
    def uniform(cls, model: pin.Model) -> PostureProfile:
        """Every joint held alike (the pelvis position free), no velocity term: the paper's F6 read literally."""
        names = dof_names(model)
        position = np.array([0.0 if n.startswith("pelvis_t") else 1.0 for n in names])
        return cls(tuple(names), position, np.zeros(len(names)))

    @classmethod
    def from_rules(cls, rules: list[dict], model: pin.Model, source: str = "posture profile") -> PostureProfile:
        """The profile of a model's DoFs from ordered rules {"dofs": [patterns], "position": w, "velocity": w}."""
        names = dof_names(model)
        position, velocity = np.full(len(names), np.nan), np.full(len(names), np.nan)
        for r, rule in enumerate(rules):
            patterns = rule.get("dofs")
            if isinstance(patterns, str):
                patterns = [patterns]
            values = [rule.get("position"), rule.get("velocity")]
            if not patterns or any(isinstance(w, bool) or not isinstance(w, (int, float)) or w < 0 for w in values):
                raise ProfileError(f"{source}: rule {r + 1} needs 'dofs' (name patterns) and numbers "
                                   f"'position' and 'velocity' >= 0, got {rule}")
            for i, name in enumerate(names):
                if np.isnan(position[i]) and any(fnmatch.fnmatchcase(name, p) for p in patterns):
                    position[i], velocity[i] = values
        uncovered = [n for n, w in zip(names, position) if np.isnan(w)]
        if uncovered:
            raise ProfileError(f"{source}: no rule covers {', '.join(uncovered)}; end the rules with "
                               "{\"dofs\": \"*\", ...}")
        return cls(tuple(names), position, velocity)

    @classmethod
    def from_json(cls, path: Path, model: pin.Model) -> PostureProfile:
        """The profile in a JSON file {"rules": [...]} for a model."""
        path = Path(path)
        try:
            rules = json.loads(path.read_text())["rules"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise ProfileError(f"{path}: not a posture profile with a 'rules' list ({error})") from None
        return cls.from_rules(rules, model, str(path))
