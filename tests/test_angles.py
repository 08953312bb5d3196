"""Tests of forward.angles: the clinical sign of every named angle, checked against known poses.

Each check starts from the neutral pose of s02's calibrated model, standing with the base 1 m
above the floor, sets one angle to +0.3 rad (through its model joint and the sign of
`joint_angle_map`, or a base rotation for the pelvis) and looks at where the segments, contact
points and calibrated markers went. `angles_deg` must then report +17.19 degrees for that
angle and 0 for every other one.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from forward.angles import (
    PELVIS_ANGLES,
    TABLE_I,
    angle_names,
    angles_deg,
    joint_angle_map,
)
from forward.human_model import SEGMENT_JOINT
from ioc.mocap.c3d import read_trial
from ioc.mocap.scaling import calibrate
from ioc.mocap.subjects import get_subject

ANGLE_RAD = 0.3
ANGLE_DEG = np.degrees(ANGLE_RAD)  # 17.1887...
BASE_HEIGHT_M = 1.0
SIDES = (("right", "r", "R", -1.0), ("left", "l", "L", 1.0))  # side, angle key, marker prefix, lateral y
EX, EY, EZ = np.eye(3)


class Pose:
    """World positions of the joints, contact points and calibrated markers at one configuration."""

    def __init__(self, model: pin.Model, markers: dict[str, dict], segment_joint: dict[str, str], q: np.ndarray):
        self.model, self.q = model, q
        self.data = model.createData()
        pin.framesForwardKinematics(model, self.data, q)
        self._markers, self._segment_joint = markers, segment_joint

    def joint(self, name: str) -> np.ndarray:
        return self.data.oMi[self.model.getJointId(name)].translation.copy()

    def rotation(self, name: str) -> np.ndarray:
        return self.data.oMi[self.model.getJointId(name)].rotation.copy()

    def frame(self, name: str) -> np.ndarray:
        return self.data.oMf[self.model.getFrameId(name)].translation.copy()

    def marker(self, name: str) -> np.ndarray:
        spec = self._markers[name]
        oMi = self.data.oMi[self.model.getJointId(self._segment_joint[spec["segment"]])]
        return oMi.act(np.asarray(spec["position_m"], float))


@pytest.fixture(scope="module")
def subject_model():
    """s02 calibrated on its static trial, and its pin.Model."""
    subject = get_subject("s02")
    path = subject.trial_path("static")
    static = read_trial(path, require_events=False)
    markers = {name: np.nanmean(xyz, axis=0) for name, xyz in static.markers.items()}
    sm = calibrate(subject.id, subject.height_m, subject.mass_kg, subject.gender, markers, f"s02 {path.name}")
    return sm, sm.build()


@pytest.fixture(scope="module")
def neutral_q(subject_model) -> np.ndarray:
    _, model = subject_model
    q = pin.neutral(model)
    q[2] = BASE_HEIGHT_M
    return q


def _pose(subject_model, q: np.ndarray) -> Pose:
    sm, model = subject_model
    return Pose(model, sm.markers, SEGMENT_JOINT, q)


def _with_angle(subject_model, neutral_q: np.ndarray, angle: str, value_rad: float = ANGLE_RAD) -> np.ndarray:
    """Neutral configuration with one named joint angle set to value_rad (clinical sign)."""
    _, model = subject_model
    joint, sign = joint_angle_map()[angle]
    q = neutral_q.copy()
    i_q = model.idx_qs[model.getJointId(joint)]
    q[i_q] = sign * value_rad
    assert model.lowerPositionLimit[i_q] <= q[i_q] <= model.upperPositionLimit[i_q], (angle, q[i_q])
    return q


def _with_base_rotation(neutral_q: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    q = neutral_q.copy()
    q[3:7] = pin.Quaternion(rotation).coeffs()
    return q


def _assert_only(model: pin.Model, q: np.ndarray, angle: str, expected_deg: float = ANGLE_DEG) -> None:
    """angles_deg reports expected_deg for `angle` and 0 for every other angle."""
    out = angles_deg(model, q)
    assert out[angle].shape == (1,)
    assert out[angle][0] == pytest.approx(expected_deg, abs=1e-9), angle
    others = {name: float(v[0]) for name, v in out.items() if name != angle and abs(v[0]) > 1e-9}
    assert not others, f"setting {angle} also moved {others}"


def test_neutral_pose_reads_zero(subject_model, neutral_q) -> None:
    _, model = subject_model
    out = angles_deg(model, neutral_q)
    assert list(out) == angle_names()
    assert list(out)[:12] == list(TABLE_I) and list(out)[12:15] == list(PELVIS_ANGLES)
    assert all(abs(v[0]) < 1e-12 for v in out.values())


def test_calibrated_markers_are_where_the_anatomy_is(subject_model, neutral_q) -> None:
    """Preconditions of the foot checks: first metatarsal medial to the fifth, heel behind the toe."""
    pose = _pose(subject_model, neutral_q)
    for side, _, m, lateral in SIDES:
        assert lateral * (pose.marker(f"{m}_FM5")[1] - pose.marker(f"{m}_FM1")[1]) > 0.03, side
        assert pose.frame(f"{side}_toe")[0] - pose.frame(f"{side}_heel")[0] > 0.1, side


@pytest.mark.parametrize("side", ["right", "left"])
def test_hip_flexion_moves_the_knee_forward(subject_model, neutral_q, side) -> None:
    s = side[0]
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"hip_{s}_flexion")
    before, after = _pose(subject_model, neutral_q), _pose(subject_model, q)
    thigh = np.linalg.norm(before.joint(f"{side}_knee_Z") - before.joint(f"{side}_hip_Z"))
    dx = after.joint(f"{side}_knee_Z")[0] - before.joint(f"{side}_knee_Z")[0]
    assert dx == pytest.approx(thigh * np.sin(ANGLE_RAD), rel=1e-6)
    _assert_only(model, q, f"hip_{s}_flexion")


@pytest.mark.parametrize("side", ["right", "left"])
def test_knee_flexion_moves_the_ankle_behind_the_thigh_line(subject_model, neutral_q, side) -> None:
    s = side[0]
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"knee_{s}_flexion")
    pose = _pose(subject_model, q)
    hip, knee, ankle = (pose.joint(f"{side}_{j}") for j in ("hip_Z", "knee_Z", "ankle_Z"))
    thigh = (knee - hip) / np.linalg.norm(knee - hip)
    forward = EX - np.dot(EX, thigh) * thigh
    forward /= np.linalg.norm(forward)
    shank = np.linalg.norm(ankle - knee)
    assert np.dot(ankle - knee, forward) == pytest.approx(-shank * np.sin(ANGLE_RAD), rel=1e-6)
    _assert_only(model, q, f"knee_{s}_flexion")


@pytest.mark.parametrize("side", ["right", "left"])
def test_ankle_dorsiflexion_raises_the_toe(subject_model, neutral_q, side) -> None:
    s = side[0]
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"ankle_{s}_dorsiflexion")
    before, after = _pose(subject_model, neutral_q), _pose(subject_model, q)

    def toe_above_heel(pose: Pose) -> float:
        return pose.frame(f"{side}_toe")[2] - pose.frame(f"{side}_heel")[2]

    assert toe_above_heel(after) - toe_above_heel(before) > 0.02
    # The forefoot markers rise with the toe contact point; the shank does not move.
    m = side[0].upper()
    assert after.marker(f"{m}_FM2")[2] > before.marker(f"{m}_FM2")[2] + 0.02
    np.testing.assert_allclose(after.joint(f"{side}_ankle_Z"), before.joint(f"{side}_ankle_Z"), atol=1e-12)
    _assert_only(model, q, f"ankle_{s}_dorsiflexion")


@pytest.mark.parametrize("side, s, m, lateral", SIDES)
def test_hip_abduction_moves_the_knee_laterally(subject_model, neutral_q, side, s, m, lateral) -> None:
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"hip_{s}_abduction")
    before, after = _pose(subject_model, neutral_q), _pose(subject_model, q)
    dy = after.joint(f"{side}_knee_Z")[1] - before.joint(f"{side}_knee_Z")[1]
    assert lateral * dy > 0.1  # right knee to -y, left knee to +y
    _assert_only(model, q, f"hip_{s}_abduction")


@pytest.mark.parametrize("side, s, m, lateral", SIDES)
def test_hip_internal_rotation_turns_the_toes_medially(subject_model, neutral_q, side, s, m, lateral) -> None:
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"hip_{s}_rotation")
    before, after = _pose(subject_model, neutral_q), _pose(subject_model, q)

    def heel_to_toe(pose: Pose) -> np.ndarray:
        return pose.frame(f"{side}_toe") - pose.frame(f"{side}_heel")

    # The medial direction is -lateral: right toe towards +y, left toe towards -y.
    dy = heel_to_toe(after)[1] - heel_to_toe(before)[1]
    assert -lateral * dy > 0.02
    # A rotation about the (vertical) thigh axis: the toe-heel vector turns, its length stays.
    assert np.linalg.norm(heel_to_toe(after)) == pytest.approx(np.linalg.norm(heel_to_toe(before)), rel=1e-9)
    _assert_only(model, q, f"hip_{s}_rotation")


@pytest.mark.parametrize("side, s, m, lateral", SIDES)
def test_ankle_eversion_raises_the_lateral_edge(subject_model, neutral_q, side, s, m, lateral) -> None:
    _, model = subject_model
    q = _with_angle(subject_model, neutral_q, f"ankle_{s}_eversion")
    before, after = _pose(subject_model, neutral_q), _pose(subject_model, q)
    # The fifth metatarsal head (lateral) rises relative to the first (medial).
    lateral_rise = (after.marker(f"{m}_FM5")[2] - after.marker(f"{m}_FM1")[2]) - (
        before.marker(f"{m}_FM5")[2] - before.marker(f"{m}_FM1")[2]
    )
    assert lateral_rise > 0.01
    # The sole's outward normal (-z at neutral) tilts laterally: right foot to -y, left to +y.
    foot = f"{side}_ankle_X"
    sole_normal = after.rotation(foot) @ before.rotation(foot).T @ -EZ
    assert lateral * sole_normal[1] == pytest.approx(np.sin(ANGLE_RAD), rel=1e-9)
    _assert_only(model, q, f"ankle_{s}_eversion")


def test_pelvis_anterior_tilt(subject_model, neutral_q) -> None:
    """Positive tilt = anterior: the pelvis forward axis tips down (a rotation about +y)."""
    _, model = subject_model
    q = _with_base_rotation(neutral_q, pin.exp3(ANGLE_RAD * EY))
    forward = pin.Quaternion(q[3:7]).toRotationMatrix()[:, 0]
    assert forward[2] == pytest.approx(-np.sin(ANGLE_RAD))
    pose = _pose(subject_model, q)
    assert pose.marker("R_IAS")[2] < _pose(subject_model, neutral_q).marker("R_IAS")[2]  # ASIS drops
    _assert_only(model, q, "pelvis_tilt")


def test_pelvis_obliquity_right_side_up(subject_model, neutral_q) -> None:
    """Positive obliquity = right side up, as forward/angles.py documents (a rotation about -x)."""
    _, model = subject_model
    q = _with_base_rotation(neutral_q, pin.exp3(-ANGLE_RAD * EX))
    pose = _pose(subject_model, q)
    assert pose.joint("right_hip_Z")[2] - pose.joint("left_hip_Z")[2] > 0.03
    assert pose.marker("R_IAS")[2] > pose.marker("L_IAS")[2]
    _assert_only(model, q, "pelvis_obliquity")


def test_pelvis_rotation_towards_the_left(subject_model, neutral_q) -> None:
    """Positive rotation = towards the left: yaw about +z, the forward axis turns to +y."""
    _, model = subject_model
    q = _with_base_rotation(neutral_q, pin.exp3(ANGLE_RAD * EZ))
    forward = pin.Quaternion(q[3:7]).toRotationMatrix()[:, 0]
    assert forward[1] == pytest.approx(np.sin(ANGLE_RAD))
    pose = _pose(subject_model, q)
    assert pose.joint("right_hip_Z")[0] > pose.joint("left_hip_Z")[0]  # right side comes forward
    _assert_only(model, q, "pelvis_rotation")


def test_pelvis_angles_of_a_combined_rotation(subject_model, neutral_q) -> None:
    """Tilt, obliquity and rotation together: yaw, then tilt, then obliquity (z-y-x order)."""
    _, model = subject_model
    tilt, obliquity, rotation = 0.1, -0.05, 0.2
    rot = pin.exp3(rotation * EZ) @ pin.exp3(tilt * EY) @ pin.exp3(-obliquity * EX)
    out = angles_deg(model, _with_base_rotation(neutral_q, rot))
    assert out["pelvis_tilt"][0] == pytest.approx(np.degrees(tilt))
    assert out["pelvis_obliquity"][0] == pytest.approx(np.degrees(obliquity))
    assert out["pelvis_rotation"][0] == pytest.approx(np.degrees(rotation))


@pytest.mark.parametrize("side, s, m, lateral", SIDES)
def test_upper_limb_signs(subject_model, neutral_q, side, s, m, lateral) -> None:
    """Shoulder elevation, flexion, abduction and elbow flexion move the arm as their names say."""
    _, model = subject_model
    before = _pose(subject_model, neutral_q)
    checks = {
        f"shoulder_{s}_elevation": (f"{side}_shoulder_Z", EZ),  # shoulder rises
        f"shoulder_{s}_flexion": (f"{side}_elbow_Z", EX),  # elbow forward
        f"shoulder_{s}_abduction": (f"{side}_elbow_Z", lateral * EY),  # elbow out
        f"elbow_{s}_flexion": (f"{side}_wrist_Z", EX),  # wrist forward
    }
    for angle, (joint, direction) in checks.items():
        q = _with_angle(subject_model, neutral_q, angle)
        moved = _pose(subject_model, q).joint(joint) - before.joint(joint)
        assert np.dot(moved, direction) > 0.01, angle
        _assert_only(model, q, angle)


def test_trunk_flexion_and_rotation_signs(subject_model, neutral_q) -> None:
    """Lumbar and thoracic flexion bring the shoulders forward; thorax rotation turns them left."""
    _, model = subject_model
    before = _pose(subject_model, neutral_q)
    for angle in ("lumbar_flexion", "thorax_flexion"):
        q = _with_angle(subject_model, neutral_q, angle)
        assert _pose(subject_model, q).joint("middle_cervical_Z")[0] - before.joint("middle_cervical_Z")[0] > 0.01
        _assert_only(model, q, angle)
    q = _with_angle(subject_model, neutral_q, "thorax_rotation")
    after = _pose(subject_model, q)
    assert after.joint("right_shoulder_Z")[0] > before.joint("right_shoulder_Z")[0] + 0.01
    assert after.joint("left_shoulder_Z")[0] < before.joint("left_shoulder_Z")[0] - 0.01
    _assert_only(model, q, "thorax_rotation")


def test_angles_of_a_trajectory(subject_model, neutral_q) -> None:
    """(T, nq) configurations give (T,) arrays; the pelvis yaw is unwrapped across +-180 degrees."""
    _, model = subject_model
    yaws = np.linspace(2.8, 3.5, 8)  # crosses pi
    q = np.array([_with_base_rotation(neutral_q, pin.exp3(yaw * EZ)) for yaw in yaws])
    knee = model.idx_qs[model.getJointId("right_knee_Z")]
    q[:, knee] = np.linspace(0.0, 1.0, len(yaws))
    out = angles_deg(model, q)
    assert all(v.shape == (len(yaws),) for v in out.values())
    np.testing.assert_allclose(out["knee_r_flexion"], np.degrees(q[:, knee]))
    rotation = out["pelvis_rotation"]
    np.testing.assert_allclose(np.diff(rotation), np.degrees(np.diff(yaws)), atol=1e-9)
    np.testing.assert_allclose(np.mod(rotation, 360.0), np.mod(np.degrees(yaws), 360.0), atol=1e-9)


def test_opensim_coordinates_carry_the_named_angles_and_map_back_to_the_configuration() -> None:
    from forward.human_model import ModelParameters, build_human_model, default_contact_points
    from ioc.osim.model import coordinate_names, coordinate_values, configurations

    model = build_human_model(ModelParameters(1.75, 70.0, contact_points_m=default_contact_points(1.75)))
    rng = np.random.default_rng(0)
    q = np.tile(pin.neutral(model), (5, 1))
    for t in range(5):
        q[t] = pin.randomConfiguration(model, model.lowerPositionLimit, model.upperPositionLimit)
        q[t, :3] = rng.uniform(-1.0, 1.0, 3)
        q[t, 3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.5, 0.5, 3))).coeffs()
    values = coordinate_values(model, q)
    assert list(values) == coordinate_names(model) and len(values) == model.nv
    angles = angles_deg(model, q)
    for name in angle_names():  # a coordinate named after an angle is that angle, with its sign
        assert np.allclose(np.degrees(values[name]), angles[name], atol=1e-9), name
    back = configurations(model, values)
    assert np.allclose(back[:, 7:], q[:, 7:], atol=1e-12) and np.allclose(back[:, :3], q[:, :3], atol=1e-12)
    assert np.allclose(np.abs(np.sum(back[:, 3:7] * q[:, 3:7], axis=1)), 1.0, atol=1e-12)
