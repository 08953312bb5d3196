"""Tests of forward.human_model: the z-up rebasing, segment scaling and the subject's model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from forward.human_model import (
    CONTACT_POINTS,
    SEGMENT_CHILD_JOINTS,
    SEGMENT_JOINT,
    ModelParameters,
    build_human_model,
    default_contact_points,
    load_human_y_up,
    rebase_z_up,
    scale_segment,
)

HEIGHT_M, MASS_KG = 1.77, 72.5


@pytest.fixture(scope="module")
def y_up() -> pin.Model:
    """HumanLoader's model as shipped."""
    return load_human_y_up(HEIGHT_M, MASS_KG, "m")


@pytest.fixture(scope="module")
def z_up(y_up: pin.Model) -> pin.Model:
    """The same model rebased to z-up."""
    return rebase_z_up(y_up)


def _random_state(model: pin.Model, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random base pose, joint angles, velocities and accelerations."""
    q = pin.neutral(model)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    q[3:7] = pin.Quaternion(rng.normal(size=4)).normalized().coeffs()
    q[7:] = rng.uniform(-1.0, 1.0, model.nq - 7)
    return q, rng.normal(size=model.nv), rng.normal(size=model.nv)


def _to_z_up(r0: np.ndarray, q: np.ndarray, v: np.ndarray, a: np.ndarray):
    """The same motion in the rebased model's coordinates: base pose (R0 p, R0 R R0^T), base rates R0 ·."""
    q_new, v_new, a_new = q.copy(), v.copy(), a.copy()
    rot = pin.Quaternion(q[3:7]).toRotationMatrix()
    q_new[:3] = r0 @ q[:3]
    q_new[3:7] = pin.Quaternion(r0 @ rot @ r0.T).coeffs()
    for x_new, x in ((v_new, v), (a_new, a)):
        x_new[:3], x_new[3:6] = r0 @ x[:3], r0 @ x[3:6]
    return q_new, v_new, a_new


def test_rebase_keeps_the_dynamics(y_up: pin.Model, z_up: pin.Model) -> None:
    """RNEA, ABA, CoM and the bodies' world poses agree once the base coordinates are mapped."""
    r0 = y_up.jointPlacements[1].rotation
    assert not np.allclose(r0, np.eye(3)) and np.allclose(z_up.jointPlacements[1].rotation, np.eye(3))
    d_old, d_new = y_up.createData(), z_up.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v, a = _random_state(y_up, rng)
        q_new, v_new, a_new = _to_z_up(r0, q, v, a)

        tau = pin.rnea(y_up, d_old, q, v, a).copy()
        tau_new = pin.rnea(z_up, d_new, q_new, v_new, a_new).copy()
        np.testing.assert_allclose(tau_new[6:], tau[6:], atol=1e-9)
        np.testing.assert_allclose(tau_new[:3], r0 @ tau[:3], atol=1e-9)
        np.testing.assert_allclose(tau_new[3:6], r0 @ tau[3:6], atol=1e-9)
        for j in range(2, y_up.njoints):
            assert d_new.oMi[j].isApprox(d_old.oMi[j], 1e-12)

        np.testing.assert_allclose(pin.centerOfMass(z_up, d_new, q_new), pin.centerOfMass(y_up, d_old, q), atol=1e-12)

        ddq = pin.aba(y_up, d_old, q, v, tau).copy()
        ddq_new = pin.aba(z_up, d_new, q_new, v_new, tau_new).copy()
        np.testing.assert_allclose(ddq_new, _to_z_up(r0, q, v, ddq)[2], atol=1e-9)
        np.testing.assert_allclose(ddq, a, atol=1e-8)


def test_rebase_puts_the_standing_model_upright(z_up: pin.Model) -> None:
    """At the neutral pose the head is above the pelvis and the feet below it, along world z."""
    data = z_up.createData()
    pin.forwardKinematics(z_up, data, pin.neutral(z_up))
    height = {name: data.oMi[z_up.getJointId(name)].translation[2] for name in ("middle_cervical_Z", "right_ankle_X")}
    assert height["middle_cervical_Z"] > 0.3 and height["right_ankle_X"] < -0.8
    assert np.all(z_up.upperPositionLimit[:3] == 100.0) and np.all(z_up.lowerPositionLimit[:3] == -100.0)


def test_rebase_does_not_modify_its_input(y_up: pin.Model) -> None:
    """rebase_z_up works on a copy."""
    before = y_up.jointPlacements[1].copy()
    rebase_z_up(y_up)
    assert y_up.jointPlacements[1].isApprox(before)


def test_scale_segment_keeps_mass_and_scales_children(z_up: pin.Model) -> None:
    """A segment's scale stretches its child joints' offsets and centre of mass, not its mass."""
    model = z_up.copy()
    scale = np.array([1.1, 0.8, 1.3])
    joint = model.getJointId(SEGMENT_JOINT["right_thigh"])
    (child,) = SEGMENT_CHILD_JOINTS["right_thigh"]
    child_before = model.jointPlacements[model.getJointId(child)].copy()
    inertia_before = model.inertias[joint].copy()
    mass_before = pin.computeTotalMass(model)
    scale_segment(model, "right_thigh", scale)
    assert pin.computeTotalMass(model) == pytest.approx(mass_before, rel=1e-14)
    child_after = model.jointPlacements[model.getJointId(child)]
    np.testing.assert_allclose(child_after.translation, scale * child_before.translation)
    np.testing.assert_allclose(child_after.rotation, child_before.rotation)
    np.testing.assert_allclose(model.inertias[joint].lever, scale * inertia_before.lever)
    assert model.inertias[joint].mass == inertia_before.mass


def test_isotropic_scale_multiplies_the_inertia_by_s_squared(z_up: pin.Model) -> None:
    """An isotropic scale s multiplies the inertia about the centre of mass by s²."""
    model = z_up.copy()
    for segment in ("pelvis", "left_forearm", "head"):
        joint = model.getJointId(SEGMENT_JOINT[segment])
        before = model.inertias[joint].inertia.copy()
        scale_segment(model, segment, np.full(3, 1.25))
        np.testing.assert_allclose(model.inertias[joint].inertia, 1.25**2 * before, rtol=1e-12)


def test_anisotropic_scale_matches_a_scaled_point_cloud(z_up: pin.Model) -> None:
    """Scaling a body of point masses along its axes gives the inertia that scale_segment predicts."""
    rng = np.random.default_rng(1)
    points = rng.normal(size=(50, 3)) * [0.05, 0.2, 0.04] + [0.0, -0.2, 0.0]
    masses = rng.uniform(0.1, 0.3, 50)

    def cloud_inertia(p: np.ndarray) -> pin.Inertia:
        """Inertia of the point masses at positions p."""
        com = masses @ p / masses.sum()
        r = p - com
        outer = r[:, :, None] * r[:, None, :]
        rot = np.einsum("i,ijk->jk", masses, np.trace(outer, axis1=1, axis2=2)[:, None, None] * np.eye(3) - outer)
        return pin.Inertia(masses.sum(), com, rot)

    model = z_up.copy()
    joint = model.getJointId(SEGMENT_JOINT["left_shank"])
    model.inertias[joint] = cloud_inertia(points)
    scale = np.array([1.2, 0.7, 1.5])
    scale_segment(model, "left_shank", scale)
    expected = cloud_inertia(points * scale)
    np.testing.assert_allclose(model.inertias[joint].inertia, expected.inertia, atol=1e-14)
    np.testing.assert_allclose(model.inertias[joint].lever, expected.lever, atol=1e-14)


def test_build_adds_world_aligned_contact_frames_below_the_ankles() -> None:
    """The four contact frames ride on the feet, world-aligned at q0, under and around the ankles."""
    params = ModelParameters(HEIGHT_M, MASS_KG, "m", contact_points_m=default_contact_points(HEIGHT_M))
    model = build_human_model(params)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    for name in CONTACT_POINTS:
        side, part = name.split("_")
        assert model.existFrame(name)
        frame = model.frames[model.getFrameId(name)]
        assert frame.parentJoint == model.getJointId(f"{side}_ankle_X")
        placement = data.oMf[model.getFrameId(name)]
        np.testing.assert_allclose(placement.rotation, np.eye(3), atol=1e-12)
        ankle = data.oMi[frame.parentJoint].translation
        below = ankle[2] - placement.translation[2]
        assert 0.05 < below < 0.1
        ahead = placement.translation[0] - ankle[0]
        assert (ahead < -0.03) if part == "heel" else (ahead > 0.08)
        assert placement.translation[1] == pytest.approx(ankle[1], abs=1e-12)


def test_parameters_round_trip_through_json(tmp_path) -> None:
    """Parameters survive to_json/from_json and their joint overrides reach the model."""
    params = ModelParameters(
        HEIGHT_M, MASS_KG, "f", {"right_thigh": [1.1, 1.05, 1.0]}, {"left_hip_Z": [0.0, 0.09, -0.07]},
        default_contact_points(HEIGHT_M, "f"),
    )
    path = tmp_path / "model.json"
    params.to_json(path)
    assert ModelParameters.from_json(path) == params
    model = build_human_model(ModelParameters.from_json(path))
    np.testing.assert_allclose(model.jointPlacements[model.getJointId("left_hip_Z")].translation, [0.0, 0.09, -0.07])


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (ModelParameters(HEIGHT_M, MASS_KG, segment_scales={"tail": [1.0, 1.0, 1.0]}), "unknown segments"),
        (ModelParameters(HEIGHT_M, MASS_KG, contact_points_m={"nose": [0.0, 0.0, 0.0]}), "unknown contact point"),
        (ModelParameters(HEIGHT_M, MASS_KG, joint_translations_m={"tail_Z": [0.0, 0.0, 0.0]}), "unknown joint"),
        (ModelParameters(HEIGHT_M, MASS_KG, gender="x"), "gender must be 'm' or 'f'"),
    ],
)
def test_bad_parameters_raise_a_clear_value_error(params: ModelParameters, message: str) -> None:
    """Unknown segments, contact points, joints and genders are named in a ValueError."""
    with pytest.raises(ValueError, match=message):
        build_human_model(params)
