"""A solved gait: states, torques, contact forces and the value of each cost term, per knot."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from forward.angles import angles_deg
from forward.contacts import contact_frame_name, with_sole_frames
from forward.cost_spec import other_point
from forward.phase_plan import FOOT_POINTS


@dataclass
class Solution:
    """The FDDP solution of a gait problem, on the running knots plus the terminal state."""

    time_s: np.ndarray  # (K+1,) knot times (an impulse knot shares its time with the next)
    xs: np.ndarray  # (K+1, nq+nv)
    us: np.ndarray  # (K+1, nu): joint torques, NaN on impulse and terminal knots
    forces_n: dict[str, np.ndarray]  # point -> (K+1, 3) ground-on-foot force, world frame, 0 off contact
    kinds: list[str]  # "running" | "impulse" | "terminal" per knot
    contacts: list[dict[str, str]]  # the contact set of each knot
    phase_index: np.ndarray  # (K+1,) the phase each knot belongs to
    cost_terms: dict[str, float]  # weighted value of each term over the cycle
    converged: bool
    iterations: int
    stop: float
    solve_time_s: float
    dynamics_gap_max: float
    nq: int
    reason: str = ""  # why it did not converge, when it did not
    finish: str = ""  # what converged it after FDDP stopped short (`forward.ipopt_finish`); empty: FDDP itself
    # Read from a cache: when the solve was written there (its solve_time_s is that solve's); empty: solved now.
    cached_at: str = field(default="", compare=False)

    def mask(self, *kinds: str) -> np.ndarray:
        """Knots of the given kinds ("running", "impulse", "terminal")."""
        return np.array([k in kinds for k in self.kinds])

    def cycle_percent(self) -> np.ndarray:
        """Each knot's time in % of the cycle."""
        return 100.0 * self.time_s / self.time_s[-1]

    def q(self) -> np.ndarray:
        """Configurations (K+1, nq)."""
        return self.xs[:, : self.nq]

    def controls(self) -> list[np.ndarray]:
        """The controls as a ShootingProblem takes them: one per non-terminal knot, empty at impulses."""
        return [np.asarray(u) if kind == "running" else np.zeros(0) for u, kind in zip(self.us[:-1], self.kinds[:-1])]

    def trajectory(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """States and controls as a ShootingProblem takes them, e.g. to start another solve from."""
        return [np.asarray(x) for x in self.xs], self.controls()

    def angles_deg(self, model: pin.Model) -> dict[str, np.ndarray]:
        """The named joint angles (Table I's first), degrees, at every knot."""
        return angles_deg(model, self.q())

    def torque_nm_per_kg(self, mass_kg: float) -> np.ndarray:
        """Joint torques normalised by body mass (K+1, nu), NaN where a knot has no control."""
        return self.us / mass_kg

    def vertical_grf_n(self) -> np.ndarray:
        """Total vertical ground reaction force per knot (both feet)."""
        return sum(f[:, 2] for f in self.forces_n.values())

    @property
    def cost(self) -> float:
        """Total cost (sum of the terms)."""
        return float(sum(self.cost_terms.values()))

    def point_paths_m(self, model: pin.Model, contacts: bool = False) -> dict[str, np.ndarray]:
        """World positions (K+1, 3) of the heel and toe points (with `contacts`, of the frames their 3D contacts act on)."""
        data = model.createData()
        ids = {p: model.getFrameId(contact_frame_name(model, p, "3D") if contacts else p) for p in FOOT_POINTS}
        out = {p: np.zeros((len(self.xs), 3)) for p in FOOT_POINTS}
        for k, q in enumerate(self.q()):
            pin.framesForwardKinematics(model, data, q)
            for p, fid in ids.items():
                out[p][k] = data.oMf[fid].translation
        return out

    def physics(self, model: pin.Model, mu: float) -> dict[str, float]:
        """The checks that make a gait physical: pushing contacts inside the cone, feet above ground."""
        normal, cone = np.inf, -np.inf
        for k in np.flatnonzero(self.mask("running")):
            for point in self.contacts[k]:
                f = self.forces_n[point][k]
                normal = min(normal, f[2])
                cone = max(cone, float(np.hypot(f[0], f[1]) - mu * f[2]))
        paths = self.point_paths_m(model)
        # A point of a foot held flat by a 6D contact cannot move: it stands where the foot does.
        clearance = min(float(paths[p][k, 2]) for k, c in enumerate(self.contacts) for p in FOOT_POINTS
                        if p not in c and c.get(other_point(p)) != "6D")
        mass = float(pin.computeTotalMass(model))
        return {
            "min_normal_force_n": float(normal),
            "max_friction_cone_violation_n": max(float(cone), 0.0),
            "min_swing_clearance_m": clearance,
            "max_abs_torque_nm_per_kg": float(np.nanmax(np.abs(self.us))) / mass,
        }

    def contact_motion(self, model: pin.Model) -> list[dict]:
        """How far each contact moves within each phase: its slide (m; in all, along the floor), a 6D frame's turn (rad).

        A contact is held by velocity-damped constraints, so nothing pins it to where it landed;
        what the integration lets it drift is measured from the phase's first knot. Most of it is
        vertical (the Euler step's second-order term sinks a loaded contact), hence the
        along-the-floor part apart.
        """
        model = with_sole_frames(model)
        data = model.createData()
        out = []
        for phase in np.unique(self.phase_index):
            knots = np.flatnonzero((self.phase_index == phase) & self.mask("running", "terminal"))
            for point, kind in self.contacts[knots[0]].items():
                fid = model.getFrameId(contact_frame_name(model, point, kind))
                placements = []
                for k in knots:
                    pin.framesForwardKinematics(model, data, self.xs[k][: self.nq])
                    placements.append(data.oMf[fid].copy())
                first = placements[0]
                moved = np.array([m.translation - first.translation for m in placements])
                turn = max(float(np.linalg.norm(pin.log3(first.rotation.T @ m.rotation))) for m in placements)
                out.append({"phase": int(phase), "point": point, "kind": kind,
                            "slide_m": float(np.max(np.linalg.norm(moved, axis=1))),
                            "floor_slide_m": float(np.max(np.linalg.norm(moved[:, :2], axis=1))),
                            "rotation_rad": turn if kind == "6D" else 0.0})
        return out
