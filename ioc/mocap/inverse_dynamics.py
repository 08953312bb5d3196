"""Inverse dynamics of a trial: Pinocchio's RNEA with the force plates' loads on the feet.

The plates' wrenches (ground on body, world frame) are first given to the feet they lie under
(`assign_plates`), then applied as external forces on the foot segments (`inverse_dynamics`).
What the free-flyer would still have to supply is the residual wrench: zero for a perfect model
and motion, so its size measures how consistent the kinematics and the plates are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from forward.human_model import SEGMENT_JOINT
from ioc.mocap.c3d import COP_MIN_FORCE_N, ForcePlate

FEET = ("right", "left")
_ROOT = 1  # the free-flyer: joint 1, velocity rows 0:6


@dataclass
class FootLoad:
    """One foot's ground reaction in the world frame at the marker rate (ground on body)."""

    force_n: np.ndarray  # (T, 3)
    cop_m: np.ndarray  # (T, 3), NaN where unloaded
    free_moment_nm: np.ndarray  # (T, 3), about the COP
    measured: np.ndarray  # (T,) bool: a plate measured this foot's load

    @classmethod
    def zeros(cls, n_frames: int) -> FootLoad:
        """No load at any frame."""
        return cls(
            np.zeros((n_frames, 3)), np.full((n_frames, 3), np.nan), np.zeros((n_frames, 3)),
            np.zeros(n_frames, dtype=bool),
        )

    def copy(self) -> FootLoad:
        """An independent copy (the arrays are copied)."""
        return FootLoad(self.force_n.copy(), self.cop_m.copy(), self.free_moment_nm.copy(), self.measured.copy())

    def moment_about_origin(self, t: int) -> np.ndarray:
        """The frame's moment about the world origin (zero where unloaded)."""
        if not np.isfinite(self.cop_m[t]).all():
            return np.zeros(3)
        return np.cross(self.cop_m[t], self.force_n[t]) + self.free_moment_nm[t]


@dataclass
class InverseDynamics:
    """Joint torques of a trial and the residual wrench on the pelvis."""

    tau: np.ndarray  # (T, nv) N·m; rows 0:6 are the residual wrench in the base frame
    residual_force_n: np.ndarray  # (T, 3) world frame
    residual_moment_nm: np.ndarray  # (T, 3) world frame, about the pelvis origin
    all_measured: np.ndarray  # (T,) bool: every foot in contact is on a plate
    loads: dict[str, FootLoad]  # the loads applied, estimated feet included (measured=False)


def total_mass(model: pin.Model) -> float:
    """The model's total mass in kg."""
    return float(pin.computeTotalMass(model))


def torque_nm_per_kg(tau: np.ndarray, mass_kg: float) -> np.ndarray:
    """The actuated joint torques (T, nv - 6) normalised by body mass, N·m/kg."""
    return np.asarray(tau)[:, 6:] / mass_kg


def foot_joint(model: pin.Model, side: str) -> int:
    """The joint that carries a foot segment ('right' -> right_ankle_X)."""
    return model.getJointId(SEGMENT_JOINT[f"{side}_foot"])


def _contact_frames(model: pin.Model, side: str) -> list[int]:
    """Frame ids of a foot's heel and toe contact points, or a ValueError naming the missing one."""
    ids = []
    for part in ("heel", "toe"):
        name = f"{side}_{part}"
        if not model.existFrame(name):
            raise ValueError(f"the model has no contact frame {name!r}; build it with contact_points_m")
        ids.append(model.getFrameId(name))
    return ids


def _contact_points(model: pin.Model, data: pin.Data, side: str) -> np.ndarray:
    """World heel and toe (2, 3) of a foot, after forwardKinematics on data."""
    return np.array([pin.updateFramePlacement(model, data, f).translation for f in _contact_frames(model, side)])


def _distance_to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (T,) from points p to segments [a, b], all (T, k)."""
    ab = b - a
    s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def assign_plates(
    model: pin.Model,
    q: np.ndarray,
    plates: list[ForcePlate],
    in_contact: dict[str, np.ndarray],
    threshold_n: float = 20.0,
    reach_m: float = 0.1,
) -> dict[str, FootLoad]:
    """Each loaded plate's wrench, per frame, goes to the foot in contact nearest its COP.

    Distances are horizontal, from the COP to the foot's heel-toe segment. If no foot in contact
    is within reach_m of the COP, the nearest foot takes the load all the same: contact flags
    from gait events can be a frame late or early, and the load is real. Plates under the same
    foot add up (combined COP and free moment); a foot with no loaded plate under it has
    measured=False and no load.
    """
    q = np.asarray(q, dtype=float)
    n_frames = q.shape[0]
    data = model.createData()
    points = {side: np.empty((n_frames, 2, 3)) for side in FEET}
    for t in range(n_frames):
        pin.forwardKinematics(model, data, q[t])
        for side in FEET:
            points[side][t] = _contact_points(model, data, side)
    contact = np.stack([np.asarray(in_contact[side], dtype=bool) for side in FEET], axis=1)

    force = np.zeros((2, n_frames, 3))
    moment = np.zeros((2, n_frames, 3))  # about the world origin
    weighted_cop = np.zeros((2, n_frames, 3))
    vertical = np.zeros((2, n_frames))
    for plate in plates:
        loaded = (plate.force_n[:, 2] > threshold_n) & np.isfinite(plate.cop_m).all(axis=1)
        cop = np.where(loaded[:, None], plate.cop_m, 0.0)
        dist = np.stack(
            [_distance_to_segment(cop[:, :2], points[s][:, 0, :2], points[s][:, 1, :2]) for s in FEET], axis=1
        )
        dist_in_contact = np.where(contact, dist, np.inf)
        foot = np.where(
            dist_in_contact.min(axis=1) <= reach_m, dist_in_contact.argmin(axis=1), dist.argmin(axis=1)
        )
        for k in range(len(FEET)):
            on = loaded & (foot == k)
            force[k, on] += plate.force_n[on]
            moment[k, on] += np.cross(cop[on], plate.force_n[on]) + plate.free_moment_nm[on]
            weighted_cop[k, on] += plate.force_n[on, 2, None] * cop[on]
            vertical[k, on] += plate.force_n[on, 2]

    loads = {}
    for k, side in enumerate(FEET):
        load = FootLoad.zeros(n_frames)
        on = vertical[k] > 0.0
        load.measured[:] = on
        load.force_n[on] = force[k, on]
        # The vertical-force-weighted COP cancels the horizontal moments of coplanar plates.
        load.cop_m[on] = weighted_cop[k, on] / vertical[k, on, None]
        load.free_moment_nm[on] = moment[k, on] - np.cross(load.cop_m[on], force[k, on])
        loads[side] = load
    return loads


def _external_forces(model: pin.Model, data: pin.Data, loads: dict[str, FootLoad], t: int) -> list[pin.Force]:
    """Per-joint external forces (joint LOCAL frames) of the feet's loads at frame t."""
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for side, load in loads.items():
        if np.isfinite(load.cop_m[t]).all():
            j = foot_joint(model, side)
            world = pin.Force(load.force_n[t], load.moment_about_origin(t))
            fext[j] = fext[j] + data.oMi[j].actInv(world)
    return fext


def _set_wrench_at_foot(
    load: FootLoad, t: int, force: np.ndarray, moment_o: np.ndarray, points: np.ndarray
) -> None:
    """Store a world wrench (moment about the origin) as a COP on the floor under the foot.

    The floor is the horizontal plane through the foot's contact points; the COP is where the
    horizontal moment vanishes. Below COP_MIN_FORCE_N of vertical force that point is
    ill-defined, so the foot's centre is used and the free moment keeps all three components.
    """
    height = points[:, 2].mean()
    if force[2] > COP_MIN_FORCE_N:
        cop = np.array(
            [(height * force[0] - moment_o[1]) / force[2], (moment_o[0] + height * force[1]) / force[2], height]
        )
    else:
        cop = points.mean(axis=0)
    load.force_n[t] = force
    load.cop_m[t] = cop
    load.free_moment_nm[t] = moment_o - np.cross(cop, force)


def _rnea(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, a: np.ndarray,
          loads: dict[str, FootLoad], t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torques at frame t and the residual force and moment (about the pelvis) in the world frame."""
    pin.forwardKinematics(model, data, q)  # the external forces are mapped with this frame's oMi
    tau = pin.rnea(model, data, q, v, a, _external_forces(model, data, loads, t))
    rotation = data.oMi[_ROOT].rotation
    return tau, rotation @ tau[:3], rotation @ tau[3:6]


def inverse_dynamics(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    loads: dict[str, FootLoad],
    in_contact: dict[str, np.ndarray],
) -> InverseDynamics:
    """RNEA torques with the feet's loads applied; the free-flyer rows are the residual wrench.

    Where exactly one foot in contact has no measured load, the residual is taken as that foot's
    wrench (applied on the floor under it, see `_set_wrench_at_foot`), so the torques of the
    whole body are consistent; `all_measured` stays False there.
    """
    q, v, a = (np.asarray(x, dtype=float) for x in (q, v, a))
    n_frames = q.shape[0]
    if v.shape != (n_frames, model.nv) or a.shape != (n_frames, model.nv) or q.shape[1] != model.nq:
        raise ValueError(
            f"q, v, a must be (T, {model.nq}), (T, {model.nv}), (T, {model.nv}); "
            f"got {q.shape}, {v.shape}, {a.shape}"
        )
    loads = {side: loads[side].copy() for side in FEET}
    unmeasured = np.stack([np.asarray(in_contact[s], dtype=bool) & ~loads[s].measured for s in FEET], axis=1)
    data = model.createData()
    tau = np.empty((n_frames, model.nv))
    residual_force = np.empty((n_frames, 3))
    residual_moment = np.empty((n_frames, 3))
    for t in range(n_frames):
        tau[t], residual_force[t], residual_moment[t] = _rnea(model, data, q[t], v[t], a[t], loads, t)
        if unmeasured[t].sum() == 1:
            side = FEET[int(np.argmax(unmeasured[t]))]
            moment_o = residual_moment[t] + np.cross(data.oMi[_ROOT].translation, residual_force[t])
            _set_wrench_at_foot(loads[side], t, residual_force[t], moment_o, _contact_points(model, data, side))
            tau[t], residual_force[t], residual_moment[t] = _rnea(model, data, q[t], v[t], a[t], loads, t)
    return InverseDynamics(tau, residual_force, residual_moment, ~unmeasured.any(axis=1), loads)


def plate_delay_s(
    model: pin.Model,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    plates: list[ForcePlate],
    in_contact: dict[str, np.ndarray],
    rate_hz: float,
    max_delay_s: float = 0.03,
) -> float:
    """How long the plates lag the markers: the shift that best matches force to momentum.

    Where every foot in contact is on a plate, the plates' total vertical force must equal the
    rate of the body's vertical momentum plus its weight. Most sessions of the shipped data
    have their analog channels 11-17 ms behind the markers (three sessions within 4 ms), which alone
    doubles some trials' pelvis residual; the delay is found on a 1 ms grid within
    ±max_delay_s (0 when fewer than 20 frames qualify).
    """
    loads = assign_plates(model, q, plates, in_contact)
    frames = np.flatnonzero(
        np.all([~np.asarray(in_contact[s], dtype=bool) | loads[s].measured for s in FEET], axis=0)
        & np.any([loads[s].measured for s in FEET], axis=0)
    )
    if len(frames) < 20:
        return 0.0
    data = model.createData()
    mass = total_mass(model)
    momentum_rate = np.empty(len(frames))
    for i, t in enumerate(frames):
        pin.centerOfMass(model, data, q[t], v[t], a[t])
        momentum_rate[i] = mass * (data.acom[0][2] - model.gravity.linear[2])
    vertical = sum(plate.force_n[:, 2] for plate in plates)
    candidates = np.arange(-max_delay_s, max_delay_s + 1e-9, 1e-3)
    index = np.arange(len(vertical), dtype=float)
    errors = [np.mean((np.interp(frames + d * rate_hz, index, vertical) - momentum_rate) ** 2) for d in candidates]
    return float(np.round(candidates[int(np.argmin(errors))], 3))
