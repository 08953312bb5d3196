"""The 42-DoF human of example-robot-data, rebased to z-up and scaled per segment.

A subject's model is described by plain data (`ModelParameters`): HumanLoader's anthropometric
start (height, mass, gender), a per-axis scale for each segment, joint-centre overrides and the
heel/toe contact points. `build_human_model` turns that data into a `pin.Model`, so the same
subject model can be rebuilt anywhere (forward solver, IK, tests) from a JSON file.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

# Segment (inertial body) -> the joint that carries it. Scaling a segment scales the translations
# of its child joints, its centre of mass and its inertia.
SEGMENT_JOINT = {
    "pelvis": "root_joint",
    "right_thigh": "right_hip_Y",
    "right_shank": "right_knee_Z",
    "right_foot": "right_ankle_X",
    "left_thigh": "left_hip_Y",
    "left_shank": "left_knee_Z",
    "left_foot": "left_ankle_X",
    "abdomen": "middle_lumbar_X",
    "thorax": "middle_thoracic_Y",
    "head": "middle_cervical_Y",
    "right_clavicle": "right_clavicle_joint_X",
    "right_upperarm": "right_shoulder_Y",
    "right_forearm": "right_elbow_Y",
    "right_hand": "right_wrist_X",
    "left_clavicle": "left_clavicle_joint_X",
    "left_upperarm": "left_shoulder_Y",
    "left_forearm": "left_elbow_Y",
    "left_hand": "left_wrist_X",
}

# The joints placed in a segment's frame (each is the first joint of the next chain).
SEGMENT_CHILD_JOINTS = {
    "pelvis": ["right_hip_Z", "left_hip_Z", "middle_lumbar_Z"],
    "right_thigh": ["right_knee_Z"],
    "right_shank": ["right_ankle_Z"],
    "right_foot": [],
    "left_thigh": ["left_knee_Z"],
    "left_shank": ["left_ankle_Z"],
    "left_foot": [],
    "abdomen": ["middle_thoracic_Z"],
    "thorax": ["middle_cervical_Z", "right_clavicle_joint_X", "left_clavicle_joint_X"],
    "head": [],
    "right_clavicle": ["right_shoulder_Z"],
    "right_upperarm": ["right_elbow_Z"],
    "right_forearm": ["right_wrist_Z"],
    "right_hand": [],
    "left_clavicle": ["left_shoulder_Z"],
    "left_upperarm": ["left_elbow_Z"],
    "left_forearm": ["left_wrist_Z"],
    "left_hand": [],
}

CONTACT_POINTS = ("right_heel", "right_toe", "left_heel", "left_toe")

# HumanLoader's root placement: the URDF is Y-up (x forward, y up, z right).
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_ROOT_TRANSLATION_LIMIT_M = 100.0


@dataclass
class ModelParameters:
    """Everything that makes the generic human model one subject's model (JSON-serialisable)."""

    height_m: float
    mass_kg: float
    gender: str = "m"
    segment_scales: dict[str, list[float]] = field(default_factory=dict)
    joint_translations_m: dict[str, list[float]] = field(default_factory=dict)
    contact_points_m: dict[str, list[float]] = field(default_factory=dict)

    def to_json(self, path: Path) -> None:
        """Write the parameters as readable JSON (via a temporary file, then rename)."""
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(asdict(self), indent=2))
        tmp.replace(path)

    @classmethod
    def from_json(cls, path: Path) -> ModelParameters:
        """Read parameters written by `to_json`."""
        return cls(**json.loads(Path(path).read_text()))


def load_human_y_up(height_m: float, mass_kg: float, gender: str = "m") -> pin.Model:
    """HumanLoader's model scaled to height and mass, as shipped (Y-up root placement)."""
    from example_robot_data.robots_loader import HumanLoader

    if gender not in ("m", "f"):
        raise ValueError(f"gender must be 'm' or 'f', got {gender!r}")
    return HumanLoader(height=height_m, weight=mass_kg, gender=gender).robot.model


def rebase_z_up(model: pin.Model) -> pin.Model:
    """Move the root's fixed Y-up rotation into the pelvis body so q[0:3] is world-aligned.

    The dynamics are unchanged: a body frame rotated by R0 carries the pelvis inertia and its
    children's placements rotated by R0, so q_new = (R0 p, R0 R R0^T) for q_old = (p, R).
    """
    model = model.copy()
    root = model.getJointId("root_joint")
    r0 = pin.SE3(model.jointPlacements[root].rotation.copy(), np.zeros(3))
    model.jointPlacements[root] = pin.SE3.Identity()
    model.inertias[root] = r0.act(model.inertias[root])
    for j in range(root + 1, model.njoints):
        if model.parents[j] == root:
            model.jointPlacements[j] = r0 * model.jointPlacements[j]
    for frame in model.frames:
        if frame.parentJoint == root and frame.type != pin.FrameType.JOINT:
            frame.placement = r0 * frame.placement
    idx = model.idx_qs[root]
    model.lowerPositionLimit[idx : idx + 3] = -_ROOT_TRANSLATION_LIMIT_M
    model.upperPositionLimit[idx : idx + 3] = _ROOT_TRANSLATION_LIMIT_M
    return model


def scale_segment(model: pin.Model, segment: str, scale: np.ndarray) -> None:
    """Scale one segment in place along its joint frame's axes (children, centre of mass, inertia).

    The axes are the joint frame's: for the pelvis (the z-up base) x forward, y left, z up; for
    every other segment the URDF's x forward, y along the segment (proximal), z to the right.
    """
    s = np.asarray(scale, dtype=float).reshape(3)
    joint = model.getJointId(SEGMENT_JOINT[segment])
    for child in SEGMENT_CHILD_JOINTS[segment]:
        cid = model.getJointId(child)
        placement = model.jointPlacements[cid]
        placement.translation = s * placement.translation
        model.jointPlacements[cid] = placement
    model.inertias[joint] = _scaled_inertia(model.inertias[joint], s)
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.OP_FRAME:
            frame.placement.translation = s * frame.placement.translation


def _scaled_inertia(inertia: pin.Inertia, s: np.ndarray) -> pin.Inertia:
    """Inertia of a body whose material points are mapped r -> diag(s) r (mass unchanged)."""
    mass = inertia.mass
    if mass == 0.0:
        return pin.Inertia(0.0, s * inertia.lever, np.zeros((3, 3)))
    rot_inertia = inertia.inertia
    # Second moment about the centre of mass, Sigma = tr(I)/2 * 1 - I, scales as S Sigma S.
    sigma = 0.5 * np.trace(rot_inertia) * np.eye(3) - rot_inertia
    sigma = np.diag(s) @ sigma @ np.diag(s)
    return pin.Inertia(mass, s * inertia.lever, np.trace(sigma) * np.eye(3) - sigma)


def add_point_frame(model: pin.Model, name: str, segment: str, position_m: np.ndarray) -> int:
    """Attach a frame to a segment at a point given in the segment's frame; world-aligned at q=0."""
    joint = model.getJointId(SEGMENT_JOINT[segment])
    parent_frame = model.getFrameId(SEGMENT_JOINT[segment])
    rot = _rotation_to_world_at_neutral(model, joint).T
    frame = pin.Frame(
        name, joint, parent_frame, pin.SE3(rot, np.asarray(position_m, float)), pin.FrameType.OP_FRAME
    )
    return model.addFrame(frame)


def _rotation_to_world_at_neutral(model: pin.Model, joint: int) -> np.ndarray:
    """World rotation of a joint frame in the neutral configuration."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    return data.oMi[joint].rotation.copy()


def build_human_model(params: ModelParameters) -> pin.Model:
    """The subject's z-up model: HumanLoader start, segment scales, joint centres, contact frames."""
    model = rebase_z_up(load_human_y_up(params.height_m, params.mass_kg, params.gender))
    unknown = set(params.segment_scales) - set(SEGMENT_JOINT)
    if unknown:
        raise ValueError(f"unknown segments {sorted(unknown)}; known: {sorted(SEGMENT_JOINT)}")
    for segment, scale in params.segment_scales.items():
        scale_segment(model, segment, np.asarray(scale, float))
    for joint_name, translation in params.joint_translations_m.items():
        jid = model.getJointId(joint_name)
        if jid >= model.njoints:
            raise ValueError(f"unknown joint {joint_name!r} in joint_translations_m")
        placement = model.jointPlacements[jid]
        placement.translation = np.asarray(translation, float)
        model.jointPlacements[jid] = placement
    for name, position in params.contact_points_m.items():
        if name not in CONTACT_POINTS:
            raise ValueError(f"unknown contact point {name!r}; known: {CONTACT_POINTS}")
        add_point_frame(model, name, segment_of_contact(name), np.asarray(position, float))
    return model


def segment_of_contact(name: str) -> str:
    """The foot segment that carries a contact point (`right_heel` -> `right_foot`)."""
    return name.split("_")[0] + "_foot"


def default_contact_points(height_m: float, gender: str = "m") -> dict[str, list[float]]:
    """Heel and toe points from the foot mesh of the 1.80 m model, scaled by foot length.

    In the foot frame (Y-up: x forward, y up, z right): heel x = -0.064 m, metatarsal heads at
    70 % of the heel-to-toe-tip length, sole y = -0.0765 m, for a foot of 0.1497 * 1.80 m.
    """
    foot_ratio = 0.1447 if gender == "f" else 0.1497
    s = foot_ratio * height_m / (0.1497 * 1.80)
    heel = np.array([-0.064, -0.0765, 0.0]) * s
    toe = np.array([-0.064 + 0.7 * (0.207 + 0.064), -0.0765, 0.0]) * s
    return {
        f"{side}_{part}": p.tolist()
        for side in ("right", "left")
        for part, p in (("heel", heel), ("toe", toe))
    }
