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
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from forward.human_model import SEGMENT_JOINT, ModelParameters, build_human_model
from ioc.errors import IocError
from ioc.mocap.ik import AxisTargets, MarkerIK, PointTargets
from ioc.mocap.marker_map import marker_set

SIDES = (("right", "R"), ("left", "L"))
# Joints that no marker of this set observes: held at their neutral value.
LOCKED_JOINTS = ("middle_cervical_Z", "middle_cervical_X", "middle_cervical_Y")
_AXIS_WEIGHT = 0.01  # 1 rad of axis error weighs like 0.1 m of joint-centre error
_FLOOR_Z_M = 0.0


class SparseMarkerSetError(IocError):
    """The markers of a trial cannot determine a segment."""


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _mid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 0.5 * (a + b)


class _Landmarks:
    """Static-trial marker positions with errors that name the missing marker and segment."""

    def __init__(self, markers: dict[str, np.ndarray], source: str) -> None:
        self.markers = {k: np.asarray(v, float) for k, v in markers.items() if np.isfinite(v).all()}
        self.source = source

    def __call__(self, name: str, segment: str) -> np.ndarray:
        if name not in self.markers:
            raise SparseMarkerSetError(
                f"{self.source}: marker {name!r} is missing, so segment {segment!r} cannot be "
                "scaled; the static trial must show every marker of models/marker_set.json"
            )
        return self.markers[name]


def pelvic_frame(lm: _Landmarks) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Mid-ASIS origin, rotation (columns: forward, left, up), pelvis width and depth in metres."""
    r_ias, l_ias = lm("R_IAS", "pelvis"), lm("L_IAS", "pelvis")
    mid_ips = _mid(lm("R_IPS", "pelvis"), lm("L_IPS", "pelvis"))
    origin = _mid(r_ias, l_ias)
    left = _unit(l_ias - r_ias)
    forward = _unit((origin - mid_ips) - np.dot(origin - mid_ips, left) * left)
    up = np.cross(forward, left)
    width = float(np.linalg.norm(r_ias - l_ias))
    depth = float(np.linalg.norm(origin - mid_ips))
    return origin, np.column_stack([forward, left, up]), width, depth


def hip_centres(lm: _Landmarks) -> dict[str, np.ndarray]:
    """Hip joint centres by Harrington et al. (2007), from pelvis width and depth."""
    origin, rot, width, depth = pelvic_frame(lm)
    x = -0.24 * depth - 0.0099
    z = -0.30 * width - 0.0109
    y = 0.33 * width + 0.0073
    return {"right": origin + rot @ [x, -y, z], "left": origin + rot @ [x, y, z]}


def joint_centres(lm: _Landmarks) -> dict[str, np.ndarray]:
    """Every joint centre the markers determine, keyed by the model joint at that centre."""
    centres: dict[str, np.ndarray] = {}
    hips = hip_centres(lm)
    for side, s in SIDES:
        centres[f"{side}_hip_Z"] = hips[side]
        centres[f"{side}_knee_Z"] = _mid(lm(f"{s}_FLE", f"{side}_thigh"), lm(f"{s}_FME", f"{side}_thigh"))
        centres[f"{side}_ankle_Z"] = _mid(lm(f"{s}_FAL", f"{side}_shank"), lm(f"{s}_TAM", f"{side}_shank"))
        elbow = _mid(lm(f"{s}_HLE", f"{side}_upperarm"), lm(f"{s}_HME", f"{side}_upperarm"))
        acromion = lm(f"{s}_SAE", f"{side}_clavicle")
        centres[f"{side}_elbow_Z"] = elbow
        centres[f"{side}_shoulder_Z"] = acromion + np.array([0, 0, -0.17 * np.linalg.norm(acromion - elbow)])
        centres[f"{side}_wrist_Z"] = _mid(lm(f"{s}_RSP", f"{side}_forearm"), lm(f"{s}_UHE", f"{side}_forearm"))
    centres["middle_cervical_Z"] = _mid(lm("CV7", "thorax"), lm("SJN", "thorax"))
    return centres


def thorax_axes(lm: _Landmarks) -> tuple[np.ndarray, np.ndarray]:
    """ISB thorax axes (up, right) from C7, jugular notch, xiphoid and T10."""
    upper = _mid(lm("SJN", "thorax"), lm("CV7", "thorax"))
    lower = _mid(lm("SXS", "thorax"), lm("TV10", "thorax"))
    up = _unit(upper - lower)
    right = _unit(np.cross(lower - upper, lm("SJN", "thorax") - upper))
    right = _unit(right - np.dot(right, up) * up)
    return up, right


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


def scale_parameters(height_m: float, mass_kg: float, gender: str, lm: _Landmarks) -> ModelParameters:
    """Segment scales and hip placements that put the model's joint centres at the measured ones."""
    generic = build_human_model(ModelParameters(height_m, mass_kg, gender))
    lengths = _segment_lengths(generic)
    centres = joint_centres(lm)
    scales: dict[str, list[float]] = {}
    for side, _ in SIDES:
        pairs = {
            "thigh": ("hip_Z", "knee_Z"),
            "shank": ("knee_Z", "ankle_Z"),
            "upperarm": ("shoulder_Z", "elbow_Z"),
            "forearm": ("elbow_Z", "wrist_Z"),
        }
        for seg, (a, b) in pairs.items():
            measured = np.linalg.norm(centres[f"{side}_{a}"] - centres[f"{side}_{b}"])
            scales[f"{side}_{seg}"] = [float(measured / lengths[f"{side}_{seg}"])] * 3
    hip_r = generic.jointPlacements[generic.getJointId("right_hip_Z")].translation
    _, rot, _, _ = pelvic_frame(lm)
    half_width = 0.5 * float(np.dot(centres["left_hip_Z"] - centres["right_hip_Z"], rot[:, 1]))
    lumbar = _mid(centres["right_hip_Z"], centres["left_hip_Z"]) - rot @ [hip_r[0], 0.0, hip_r[2]]
    trunk = float(np.linalg.norm(centres["middle_cervical_Z"] - lumbar))
    scales["abdomen"] = scales["thorax"] = [trunk / lengths["trunk"]] * 3
    shoulders = np.linalg.norm(centres["right_shoulder_Z"] - centres["left_shoulder_Z"])
    clavicle = 0.5 * shoulders / (lengths["shoulder_half_width"] * scales["thorax"][0])
    scales["right_clavicle"] = scales["left_clavicle"] = [1.0, 1.0, float(clavicle)]
    hips = {
        "right_hip_Z": [float(hip_r[0]), -half_width, float(hip_r[2])],
        "left_hip_Z": [float(hip_r[0]), half_width, float(hip_r[2])],
    }
    return ModelParameters(height_m, mass_kg, gender, scales, hips, {})


def _static_targets(model: pin.Model, lm: _Landmarks):
    """Joint-centre points and anatomical axes that define the static pose."""
    centres = joint_centres(lm)
    origin, pelvis_rot, _, _ = pelvic_frame(lm)
    hip_r = model.jointPlacements[model.getJointId("right_hip_Z")].translation
    centres["root_joint"] = _mid(centres["right_hip_Z"], centres["left_hip_Z"]) - pelvis_rot @ [hip_r[0], 0.0, hip_r[2]]
    names = list(centres)
    points = PointTargets(names, [model.getJointId(n) for n in names], np.zeros((len(names), 3)), np.ones(len(names)))
    up, right = thorax_axes(lm)
    axes: list[tuple[str, list[float], np.ndarray]] = [
        ("root_joint", [1, 0, 0], pelvis_rot[:, 0]),
        ("root_joint", [0, 0, 1], pelvis_rot[:, 2]),
        ("middle_thoracic_Y", [0, 1, 0], up),
        ("middle_thoracic_Y", [0, 0, 1], right),
    ]
    for side, s in SIDES:
        sign = 1.0 if side == "right" else -1.0
        axes += [
            (f"{side}_hip_Y", [0, 0, 1], sign * _unit(lm(f"{s}_FLE", "") - lm(f"{s}_FME", ""))),
            (f"{side}_knee_Z", [0, 0, 1], sign * _unit(lm(f"{s}_FAL", "") - lm(f"{s}_TAM", ""))),
            (f"{side}_shoulder_Y", [0, 0, 1], sign * _unit(lm(f"{s}_HLE", "") - lm(f"{s}_HME", ""))),
            (f"{side}_elbow_Y", [0, 0, 1], sign * _unit(lm(f"{s}_RSP", "") - lm(f"{s}_UHE", ""))),
            (f"{side}_wrist_X", [0, 1, 0], _unit(centres[f"{side}_wrist_Z"] - _mid(lm(f"{s}_HM2", ""), lm(f"{s}_HM5", "")))),
            (f"{side}_ankle_X", [0, 1, 0], np.array([0.0, 0.0, 1.0])),
        ]
        heel_to_toe = _mid(lm(f"{s}_FM1", ""), lm(f"{s}_FM5", "")) - lm(f"{s}_FCC", "")
        heel_to_toe[2] = 0.0
        axes.append((f"{side}_ankle_X", [1, 0, 0], _unit(heel_to_toe)))
    axis_targets = AxisTargets(
        np.array([model.getJointId(j) for j, _, _ in axes]),
        np.array([a for _, a, _ in axes], float),
        np.full(len(axes), _AXIS_WEIGHT),
    )
    return points, np.array([centres[n] for n in names]), axis_targets, np.array([t for _, _, t in axes])


def _initial_guess(model: pin.Model, root_m: np.ndarray) -> np.ndarray:
    """Neutral pose, elbows and knees slightly flexed, standing over the pelvis target."""
    q = pin.neutral(model)
    q[:3] = root_m
    for name in ("right_knee_Z", "left_knee_Z", "right_elbow_Z", "left_elbow_Z"):
        q[model.idx_qs[model.getJointId(name)]] = 0.1
    return q


@dataclass
class SubjectModel:
    """A subject's model parameters, calibrated markers and static pose (saved as readable JSON)."""

    subject: str
    parameters: ModelParameters
    markers: dict[str, dict]
    static_q: list[float]
    static_joint_centre_rms_mm: float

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


# Distance of each medial landmark from its lateral twin, per metre of height: the means over the
# 36 sides of the shipped static trials (SD in brackets, in mm at 1.75 m).
KNEE_WIDTH_PER_HEIGHT = 0.0769  # FLE-FME (13.6)
ANKLE_WIDTH_PER_HEIGHT = 0.0541  # FAL-TAM (3.6)
ELBOW_WIDTH_PER_HEIGHT = 0.0485  # HLE-HME (10.8)
# Under 10 degrees of elbow flexion the arm's plane is too ill-defined to give the elbow's axis.
_BENT_ARM_SIN = np.sin(np.radians(10.0))


def estimated_landmarks(markers: dict[str, np.ndarray], height_m: float, source: str) -> dict[str, np.ndarray]:
    """Medial landmarks a sparse marker set (e.g. Plug-in Gait) lacks, placed from their lateral twins.

    Each is its lateral twin moved medially by the width above along an estimate of the joint's
    medio-lateral axis, made perpendicular to the segment: for the knee, the mean of the pelvis's
    and the foot's (across the heel-to-second-metatarsal line) medio-lateral axes; for the ankle,
    the foot's; for the elbow, the normal of the shoulder-elbow-wrist plane, or the thorax's axis
    when the arm hangs straight. On the 36 sides of the shipped static trials these axes are 5.6,
    8.4 and 11.9 degrees from the epicondyle and malleolus axes on average. Without the first and
    fifth metatarsal heads the second stands for their midpoint; without the fifth metacarpal
    head the second alone gives the hand's axis.
    """
    lm = _Landmarks(markers, source)
    out: dict[str, np.ndarray] = {}
    hips = hip_centres(lm)
    _, pelvis, _, _ = pelvic_frame(lm)
    _, thorax_right = thorax_axes(lm)

    def medial(lateral_name: str, proximal: np.ndarray, axis: np.ndarray, width: float) -> np.ndarray:
        lateral = lm(lateral_name, "")
        along = _unit(lateral - proximal)
        axis = _unit(axis - np.dot(axis, along) * along)
        return lateral - width * height_m * axis

    for side, s in SIDES:
        outward = -pelvis[:, 1] if side == "right" else pelvis[:, 1]
        heel, toe = lm(f"{s}_FCC", f"{side}_foot"), lm(f"{s}_FM2", f"{side}_foot")
        foot = _unit(np.cross((toe - heel) * [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]))
        foot *= np.sign(np.dot(foot, outward))
        if f"{s}_FME" not in lm.markers:
            out[f"{s}_FME"] = medial(f"{s}_FLE", hips[side], outward + foot, KNEE_WIDTH_PER_HEIGHT)
        if f"{s}_TAM" not in lm.markers:
            out[f"{s}_TAM"] = medial(f"{s}_FAL", lm(f"{s}_FLE", f"{side}_thigh"), foot, ANKLE_WIDTH_PER_HEIGHT)
        if f"{s}_FM1" not in lm.markers or f"{s}_FM5" not in lm.markers:
            out[f"{s}_FM1"] = out[f"{s}_FM5"] = toe
        if f"{s}_HME" not in lm.markers:
            shoulder, elbow = lm(f"{s}_SAE", f"{side}_clavicle"), lm(f"{s}_HLE", f"{side}_upperarm")
            wrist = _mid(lm(f"{s}_RSP", f"{side}_forearm"), lm(f"{s}_UHE", f"{side}_forearm"))
            outward_arm = thorax_right if side == "right" else -thorax_right
            normal = np.cross(elbow - shoulder, wrist - elbow)
            bent = np.linalg.norm(normal) > _BENT_ARM_SIN * np.linalg.norm(elbow - shoulder) * np.linalg.norm(wrist - elbow)
            axis = normal * np.sign(np.dot(normal, outward_arm)) if bent else outward_arm
            out[f"{s}_HME"] = medial(f"{s}_HLE", shoulder, axis, ELBOW_WIDTH_PER_HEIGHT)
        if f"{s}_HM5" not in lm.markers:
            out[f"{s}_HM5"] = lm(f"{s}_HM2", f"{side}_hand")
    return out


def calibrate(subject: str, height_m: float, mass_kg: float, gender: str,
              static_markers: dict[str, np.ndarray], source: str) -> SubjectModel:
    """Scale the model to the static trial's markers and calibrate every marker's offset."""
    estimated = estimated_landmarks(static_markers, height_m, source)
    lm = _Landmarks({**static_markers, **estimated}, source)
    params = scale_parameters(height_m, mass_kg, gender, lm)
    model = build_human_model(params)
    points, centre_targets, axes, axis_targets = _static_targets(model, lm)
    ik = MarkerIK(model, points, locked_joints=LOCKED_JOINTS, axes=axes, max_iterations=200, tol=1e-9)
    q, err, _ = ik.solve_frame(_initial_guess(model, centre_targets[points.names.index("root_joint")]),
                               centre_targets, axis_targets)
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    markers = {}
    for name, spec in marker_set().items():
        if name not in lm.markers or name in estimated:
            continue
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
        toe = _mid(lm(f"{s}_FM1", f"{side}_foot"), lm(f"{s}_FM5", f"{side}_foot"))
        heel[2] = toe[2] = _FLOOR_Z_M
        contacts[f"{side}_heel"] = foot.actInv(heel).tolist()
        contacts[f"{side}_toe"] = foot.actInv(toe).tolist()
    params.contact_points_m = contacts
    rms = float(np.sqrt(np.mean(err**2)) * 1e3)
    return SubjectModel(subject, params, markers, q.tolist(), rms)
