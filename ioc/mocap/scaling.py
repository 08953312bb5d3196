"""Scale the human model to a subject and calibrate its markers on the static trial.

1. Joint centres from landmarks: hips by Harrington et al. (2007), knees, ankles, elbows and
   wrists at the midpoints of their epicondyles / malleoli / styloids, shoulders 17 % of the
   acromion-elbow distance below the acromion (Rab et al. 2002), the cervical joint between C7
   and the jugular notch.
2. Segment lengths from those centres scale HumanLoader's model (height, mass, gender).
3. The static pose: a weighted IK on the joint centres and on the anatomical axes of the
   segments (knee, ankle and elbow axes, foot flat, pelvic and thoracic frames).
4. Each marker's offset in its segment is its position in that segment at the static pose; the
   heel and toe contact points sit on the floor under the heel and metatarsal-head markers.

A trunk or arm whose landmarks the static trial lacks is held (`SubjectModel.held_segments`): its
joints stay at `ioc.mocap.held.held_posture()` in the static pose and out of the IK, its segments
keep HumanLoader's proportions for the subject's height, and markers on it are not calibrated.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from forward.human_model import SEGMENT_JOINT, ModelParameters, build_human_model
from ioc.mocap.held import held_posture
from ioc.mocap.ik import AxisTargets, MarkerIK, PointTargets
from ioc.mocap.landmarks import (SIDES, Landmarks, SparseMarkerSetError, estimated_landmarks, hip_centres, mid,
                                 pelvic_frame, thorax_axes, unit)
from ioc.mocap.marker_map import held_groups, held_joints, marker_set, upper_body_group

__all__ = ["LOCKED_JOINTS", "SparseMarkerSetError", "SubjectModel", "calibrate"]

# Joints that no marker of this set observes: held at their neutral value.
LOCKED_JOINTS = ("middle_cervical_Z", "middle_cervical_X", "middle_cervical_Y")
_AXIS_WEIGHT = 0.01  # 1 rad of axis error weighs like 0.1 m of joint-centre error
_FLOOR_Z_M = 0.0


def joint_centres(lm: Landmarks, held: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Every joint centre the markers determine, keyed by the model joint at that centre."""
    centres: dict[str, np.ndarray] = {}
    hips = hip_centres(lm)
    for side, s in SIDES:
        centres[f"{side}_hip_Z"] = hips[side]
        centres[f"{side}_knee_Z"] = mid(lm(f"{s}_FLE", f"{side}_thigh"), lm(f"{s}_FME", f"{side}_thigh"))
        centres[f"{side}_ankle_Z"] = mid(lm(f"{s}_FAL", f"{side}_shank"), lm(f"{s}_TAM", f"{side}_shank"))
        if f"{side}_arm" in held:
            continue
        elbow = mid(lm(f"{s}_HLE", f"{side}_upperarm"), lm(f"{s}_HME", f"{side}_upperarm"))
        acromion = lm(f"{s}_SAE", f"{side}_clavicle")
        centres[f"{side}_elbow_Z"] = elbow
        centres[f"{side}_shoulder_Z"] = acromion + np.array([0, 0, -0.17 * np.linalg.norm(acromion - elbow)])
        centres[f"{side}_wrist_Z"] = mid(lm(f"{s}_RSP", f"{side}_forearm"), lm(f"{s}_UHE", f"{side}_forearm"))
    if "trunk" not in held:
        centres["middle_cervical_Z"] = mid(lm("CV7", "thorax"), lm("SJN", "thorax"))
    return centres


def _segment_lengths(model: pin.Model) -> dict[str, float]:
    """Lengths of the model's long segments (norm of the child joint's translation)."""
    def length(joint: str) -> float:
        return float(np.linalg.norm(model.jointPlacements[model.getJointId(joint)].translation))

    out = {}
    for side, _ in SIDES:
        out[f"{side}_thigh"] = length(f"{side}_knee_Z")
        out[f"{side}_shank"] = length(f"{side}_ankle_Z")
        out[f"{side}_upperarm"] = length(f"{side}_elbow_Z")
        out[f"{side}_forearm"] = length(f"{side}_wrist_Z")
    out["trunk"] = length("middle_thoracic_Z") + length("middle_cervical_Z")
    out["shoulder_half_width"] = abs(model.jointPlacements[model.getJointId("right_shoulder_Z")].translation[2])
    return out


def scale_parameters(height_m: float, mass_kg: float, gender: str, lm: Landmarks,
                     held: tuple[str, ...] = ()) -> ModelParameters:
    """Segment scales and hip placements that put the model's joint centres at the measured ones.

    A held segment keeps HumanLoader's proportions for the subject's height."""
    generic = build_human_model(ModelParameters(height_m, mass_kg, gender))
    lengths = _segment_lengths(generic)
    centres = joint_centres(lm, held)
    scales: dict[str, list[float]] = {}
    for side, _ in SIDES:
        pairs = {
            "thigh": ("hip_Z", "knee_Z"),
            "shank": ("knee_Z", "ankle_Z"),
            "upperarm": ("shoulder_Z", "elbow_Z"),
            "forearm": ("elbow_Z", "wrist_Z"),
        }
        for seg, (a, b) in pairs.items():
            if f"{side}_{b}" in centres and f"{side}_{a}" in centres:
                measured = np.linalg.norm(centres[f"{side}_{a}"] - centres[f"{side}_{b}"])
                scales[f"{side}_{seg}"] = [float(measured / lengths[f"{side}_{seg}"])] * 3
    hip_r = generic.jointPlacements[generic.getJointId("right_hip_Z")].translation
    _, rot, _, _ = pelvic_frame(lm)
    half_width = 0.5 * float(np.dot(centres["left_hip_Z"] - centres["right_hip_Z"], rot[:, 1]))
    if "trunk" not in held:
        lumbar = mid(centres["right_hip_Z"], centres["left_hip_Z"]) - rot @ [hip_r[0], 0.0, hip_r[2]]
        trunk = float(np.linalg.norm(centres["middle_cervical_Z"] - lumbar))
        scales["abdomen"] = scales["thorax"] = [trunk / lengths["trunk"]] * 3
    if not {"right_arm", "left_arm"} & set(held):
        shoulders = np.linalg.norm(centres["right_shoulder_Z"] - centres["left_shoulder_Z"])
        clavicle = 0.5 * shoulders / (lengths["shoulder_half_width"] * scales["thorax"][0])
        scales["right_clavicle"] = scales["left_clavicle"] = [1.0, 1.0, float(clavicle)]
    hips = {
        "right_hip_Z": [float(hip_r[0]), -half_width, float(hip_r[2])],
        "left_hip_Z": [float(hip_r[0]), half_width, float(hip_r[2])],
    }
    return ModelParameters(height_m, mass_kg, gender, scales, hips, {})


def _static_targets(model: pin.Model, lm: Landmarks, held: tuple[str, ...]):
    """Joint-centre points and anatomical axes that define the static pose (of the observed segments)."""
    centres = joint_centres(lm, held)
    origin, pelvis_rot, _, _ = pelvic_frame(lm)
    hip_r = model.jointPlacements[model.getJointId("right_hip_Z")].translation
    centres["root_joint"] = mid(centres["right_hip_Z"], centres["left_hip_Z"]) - pelvis_rot @ [hip_r[0], 0.0, hip_r[2]]
    names = list(centres)
    points = PointTargets(names, [model.getJointId(n) for n in names], np.zeros((len(names), 3)), np.ones(len(names)))
    axes: list[tuple[str, list[float], np.ndarray]] = [
        ("root_joint", [1, 0, 0], pelvis_rot[:, 0]),
        ("root_joint", [0, 0, 1], pelvis_rot[:, 2]),
    ]
    if "trunk" not in held:
        up, right = thorax_axes(lm)
        axes += [("middle_thoracic_Y", [0, 1, 0], up), ("middle_thoracic_Y", [0, 0, 1], right)]
    for side, s in SIDES:
        sign = 1.0 if side == "right" else -1.0
        axes += [
            (f"{side}_hip_Y", [0, 0, 1], sign * unit(lm(f"{s}_FLE", "") - lm(f"{s}_FME", ""))),
            (f"{side}_knee_Z", [0, 0, 1], sign * unit(lm(f"{s}_FAL", "") - lm(f"{s}_TAM", ""))),
        ]
        # In this order (the arms' between the knee's and the foot's): the same sums as before there
        # were held arms, so a full marker set keeps its static pose to the last bit.
        if f"{side}_arm" not in held:
            axes += [
                (f"{side}_shoulder_Y", [0, 0, 1], sign * unit(lm(f"{s}_HLE", "") - lm(f"{s}_HME", ""))),
                (f"{side}_elbow_Y", [0, 0, 1], sign * unit(lm(f"{s}_RSP", "") - lm(f"{s}_UHE", ""))),
                (f"{side}_wrist_X", [0, 1, 0],
                 unit(centres[f"{side}_wrist_Z"] - mid(lm(f"{s}_HM2", ""), lm(f"{s}_HM5", "")))),
            ]
        axes.append((f"{side}_ankle_X", [0, 1, 0], np.array([0.0, 0.0, 1.0])))
        heel_to_toe = mid(lm(f"{s}_FM1", ""), lm(f"{s}_FM5", "")) - lm(f"{s}_FCC", "")
        heel_to_toe[2] = 0.0
        axes.append((f"{side}_ankle_X", [1, 0, 0], unit(heel_to_toe)))
    axis_targets = AxisTargets(
        np.array([model.getJointId(j) for j, _, _ in axes]),
        np.array([a for _, a, _ in axes], float),
        np.full(len(axes), _AXIS_WEIGHT),
    )
    return points, np.array([centres[n] for n in names]), axis_targets, np.array([t for _, _, t in axes])


def _initial_guess(model: pin.Model, root_m: np.ndarray, held: tuple[str, ...]) -> np.ndarray:
    """Neutral pose, elbows and knees slightly flexed, standing over the pelvis target; held joints at their posture."""
    q = pin.neutral(model)
    q[:3] = root_m
    for name in ("right_knee_Z", "left_knee_Z", "right_elbow_Z", "left_elbow_Z"):
        q[model.idx_qs[model.getJointId(name)]] = 0.1
    posture = held_posture()
    for name in held_joints(held):
        q[model.idx_qs[model.getJointId(name)]] = posture[name]
    return q


@dataclass
class SubjectModel:
    """A subject's model parameters, calibrated markers and static pose (saved as readable JSON)."""

    subject: str
    parameters: ModelParameters
    markers: dict[str, dict]
    static_q: list[float]
    static_joint_centre_rms_mm: float
    # The upper-body groups (marker_map.UPPER_BODY_GROUPS) no marker observed: held, not tracked.
    held_segments: list[str] = field(default_factory=list)

    @property
    def locked_joints(self) -> tuple[str, ...]:
        """The joints the IK leaves at their static value: the neck, and the held segments' joints."""
        return LOCKED_JOINTS + held_joints(self.held_segments)

    def build(self) -> pin.Model:
        """The subject's pin.Model with its contact frames."""
        return build_human_model(self.parameters)

    def point_targets(self, model: pin.Model, names: list[str]) -> PointTargets:
        """The IK point targets of the given markers on this subject's model."""
        segs = [self.markers[n]["segment"] for n in names]
        return PointTargets(
            list(names),
            [model.getJointId(SEGMENT_JOINT[s]) for s in segs],
            [self.markers[n]["position_m"] for n in names],
            [self.markers[n]["weight"] for n in names],
        )

    def to_json(self, path: Path) -> None:
        """Write the subject model via a temporary file, then rename."""
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(json.dumps(asdict(self), indent=1))
        tmp.replace(path)

    @classmethod
    def from_dict(cls, raw: dict) -> SubjectModel:
        """A subject model from its `dataclasses.asdict` form."""
        return cls(**{**raw, "parameters": ModelParameters(**raw["parameters"])})

    @classmethod
    def from_json(cls, path: Path) -> SubjectModel:
        """Read a subject model written by `to_json`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


def calibrate(subject: str, height_m: float, mass_kg: float, gender: str,
              static_markers: dict[str, np.ndarray], source: str) -> SubjectModel:
    """Scale the model to the static trial's markers and calibrate every marker's offset."""
    estimated = estimated_landmarks(static_markers, height_m, source)
    lm = Landmarks({**static_markers, **estimated}, source)
    held = held_groups(lm.markers)
    params = scale_parameters(height_m, mass_kg, gender, lm, held)
    model = build_human_model(params)
    points, centre_targets, axes, axis_targets = _static_targets(model, lm, held)
    ik = MarkerIK(model, points, locked_joints=LOCKED_JOINTS + held_joints(held), axes=axes, max_iterations=200,
                  tol=1e-9)
    q, err, _ = ik.solve_frame(_initial_guess(model, centre_targets[points.names.index("root_joint")], held),
                               centre_targets, axis_targets)
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    markers = {}
    for name, spec in marker_set().items():
        if name not in lm.markers or name in estimated or upper_body_group(spec["segment"]) in held:
            continue  # a marker on a held segment would pull the observed ones towards the held posture
        oMi = data.oMi[model.getJointId(SEGMENT_JOINT[spec["segment"]])]
        markers[name] = {
            "segment": spec["segment"],
            "position_m": (oMi.actInv(lm.markers[name])).tolist(),
            "weight": spec["weight"],
        }
    contacts = {}
    for side, s in SIDES:
        foot = data.oMi[model.getJointId(SEGMENT_JOINT[f"{side}_foot"])]
        heel = lm(f"{s}_FCC", f"{side}_foot").copy()
        toe = mid(lm(f"{s}_FM1", f"{side}_foot"), lm(f"{s}_FM5", f"{side}_foot"))
        heel[2] = toe[2] = _FLOOR_Z_M
        contacts[f"{side}_heel"] = foot.actInv(heel).tolist()
        contacts[f"{side}_toe"] = foot.actInv(toe).tolist()
    params.contact_points_m = contacts
    rms = float(np.sqrt(np.mean(err**2)) * 1e3)
    return SubjectModel(subject, params, markers, q.tolist(), rms, list(held))
