"""Joint angles named as in the paper's Table I, in degrees with the clinical signs.

Signs (checked against known poses in tests/test_angles.py): flexion, abduction, internal
rotation, dorsiflexion and eversion positive; pelvis anterior tilt, obliquity (right side up)
and rotation (towards the left) from the base orientation in the world frame.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

# Table I's 12 rotations, the comparison of every report.
TABLE_I = (
    "hip_r_flexion", "hip_r_abduction", "hip_r_rotation", "knee_r_flexion",
    "ankle_r_dorsiflexion", "ankle_r_eversion",
    "hip_l_flexion", "hip_l_abduction", "hip_l_rotation", "knee_l_flexion",
    "ankle_l_dorsiflexion", "ankle_l_eversion",
)

# angle name -> (model joint, sign). The URDF's joint axes already follow the clinical signs
# except the subtalar one, whose positive direction is inversion on both sides.
_JOINT_ANGLES = {
    "hip_{s}_flexion": ("{side}_hip_Z", 1.0),
    "hip_{s}_abduction": ("{side}_hip_X", 1.0),
    "hip_{s}_rotation": ("{side}_hip_Y", 1.0),
    "knee_{s}_flexion": ("{side}_knee_Z", 1.0),
    "ankle_{s}_dorsiflexion": ("{side}_ankle_Z", 1.0),
    "ankle_{s}_eversion": ("{side}_ankle_X", -1.0),
    "shoulder_{s}_elevation": ("{side}_clavicle_joint_X", 1.0),
    "shoulder_{s}_flexion": ("{side}_shoulder_Z", 1.0),
    "shoulder_{s}_abduction": ("{side}_shoulder_X", 1.0),
    "shoulder_{s}_rotation": ("{side}_shoulder_Y", 1.0),
    "elbow_{s}_flexion": ("{side}_elbow_Z", 1.0),
    "elbow_{s}_pronation": ("{side}_elbow_Y", 1.0),
    "wrist_{s}_flexion": ("{side}_wrist_Z", 1.0),
}
_TRUNK_ANGLES = {
    "lumbar_flexion": ("middle_lumbar_Z", 1.0),
    "lumbar_bending": ("middle_lumbar_X", 1.0),
    "thorax_flexion": ("middle_thoracic_Z", 1.0),
    "thorax_bending": ("middle_thoracic_X", 1.0),
    "thorax_rotation": ("middle_thoracic_Y", 1.0),
}
PELVIS_ANGLES = ("pelvis_tilt", "pelvis_obliquity", "pelvis_rotation")


def joint_angle_map() -> dict[str, tuple[str, float]]:
    """Every named angle of a model joint -> (joint name, sign)."""
    out = {}
    for side, s in (("right", "r"), ("left", "l")):
        for name, (joint, sign) in _JOINT_ANGLES.items():
            out[name.format(s=s)] = (joint.format(side=side), sign)
    out.update(_TRUNK_ANGLES)
    return out


def moment_names(model: pin.Model) -> dict[str, tuple[str, float]]:
    """Each 1-DoF joint -> (its moment's name, sign): `hip_r_flexion_moment` where the joint is a named angle's
    (the sign makes a positive moment turn the angle positive, as the angle's own sign), else `<joint>_moment`."""
    by_joint = {joint: (name, sign) for name, (joint, sign) in joint_angle_map().items()}
    out = {}
    for j in range(2, model.njoints):
        if model.nvs[j] != 1:
            continue
        angle, sign = by_joint.get(model.names[j], (model.names[j], 1.0))
        out[model.names[j]] = (f"{angle}_moment", sign)
    return out


def angle_names() -> list[str]:
    """All angle names, Table I's first, then pelvis, trunk and upper limbs."""
    rest = [n for n in joint_angle_map() if n not in TABLE_I]
    return list(TABLE_I) + list(PELVIS_ANGLES) + rest


def angles_deg(model: pin.Model, q: np.ndarray) -> dict[str, np.ndarray]:
    """Named angles (degrees) of configurations q (T, nq)."""
    q = np.atleast_2d(q)
    out = {}
    mapping = joint_angle_map()
    for name in angle_names():
        if name in PELVIS_ANGLES:
            continue
        joint, sign = mapping[name]
        out[name] = sign * np.degrees(q[:, model.idx_qs[model.getJointId(joint)]])
    rpy = np.array([pin.rpy.matrixToRpy(pin.Quaternion(qt[3:7]).toRotationMatrix()) for qt in q])
    # Walking along +x the base yaw is small; unwrap so a half-turn does not jump by 360 degrees.
    out["pelvis_tilt"] = np.degrees(rpy[:, 1])
    out["pelvis_obliquity"] = -np.degrees(rpy[:, 0])
    out["pelvis_rotation"] = np.degrees(np.unwrap(rpy[:, 2]))
    return {name: out[name] for name in angle_names()}
