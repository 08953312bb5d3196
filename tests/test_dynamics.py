"""Tests of ioc.mocap.inverse_dynamics: synthetic motions with known ground wrenches, and s02's real trial."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.signal import butter, filtfilt

from forward.human_model import (
    ModelParameters,
    build_human_model,
    default_contact_points,
)
from ioc.mocap.inverse_dynamics import (
    FEET,
    FootLoad,
    assign_plates,
    foot_joint,
    inverse_dynamics,
    plate_delay_s,
    torque_nm_per_kg,
    total_mass,
)
from ioc.mocap.c3d import ForcePlate, read_trial
from ioc.mocap.subjects import get_subject

DT = 0.01
N_FRAMES = 30
G = 9.81


@pytest.fixture(scope="module")
def model() -> pin.Model:
    """The subject-sized model with the generic contact points."""
    return build_human_model(ModelParameters(1.77, 72.5, "m", contact_points_m=default_contact_points(1.77)))


def _rot_x(angle: float) -> np.ndarray:
    """Rotation about x."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    """Rotation about z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _state(model: pin.Model, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, v, a at time t of a walking-like motion: pelvis travelling, swaying, yawing and rolling."""
    w = 2.0 * np.pi
    pos = np.array([1.2 * t, 0.03 * np.sin(w * t), 1.0 + 0.02 * np.sin(2 * w * t)])
    dpos = np.array([1.2, 0.03 * w * np.cos(w * t), 0.04 * w * np.cos(2 * w * t)])
    ddpos = np.array([0.0, -0.03 * w**2 * np.sin(w * t), -0.08 * w**2 * np.sin(2 * w * t)])
    yaw, dyaw, ddyaw = 0.1 * np.sin(w * t), 0.1 * w * np.cos(w * t), -0.1 * w**2 * np.sin(w * t)
    roll, droll, ddroll = 0.05 * np.sin(w * t + 1), 0.05 * w * np.cos(w * t + 1), -0.05 * w**2 * np.sin(w * t + 1)
    rot = _rot_z(yaw) @ _rot_x(roll)
    ex, ez = np.eye(3)[0], np.eye(3)[2]
    z_local = _rot_x(roll).T @ ez
    omega = z_local * dyaw + ex * droll
    domega = -droll * np.cross(ex, z_local) * dyaw + z_local * ddyaw + ex * ddroll
    lin = rot.T @ dpos
    # Pinocchio's free-flyer acceleration is d/dt of the LOCAL velocity, not the classical one.
    dlin = rot.T @ ddpos - np.cross(omega, lin)

    q = pin.neutral(model)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    q[:3] = pos
    q[3:7] = pin.Quaternion(rot).coeffs()
    v[:6] = np.concatenate([lin, omega])
    a[:6] = np.concatenate([dlin, domega])
    joints = {
        "right_hip_Z": (0.4, 0.0), "left_hip_Z": (0.4, np.pi), "right_knee_Z": (0.3, 1.0),
        "left_knee_Z": (0.3, 1.0 + np.pi), "right_ankle_Z": (0.2, 0.5), "left_ankle_X": (0.1, 2.0),
        "middle_lumbar_X": (0.05, 0.3), "right_shoulder_Z": (0.3, np.pi), "left_elbow_Z": (0.4, 0.2),
    }
    for k, (name, (amplitude, phase)) in enumerate(joints.items()):
        i_q, i_v = model.idx_qs[model.getJointId(name)], model.idx_vs[model.getJointId(name)]
        omega_j = w * (1.0 + 0.1 * k)
        q[i_q] = 0.1 + amplitude * np.sin(omega_j * t + phase)
        v[i_v] = amplitude * omega_j * np.cos(omega_j * t + phase)
        a[i_v] = -amplitude * omega_j**2 * np.sin(omega_j * t + phase)
    return q, v, a


def _motion(model: pin.Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, v, a (T, ·) of the synthetic motion sampled every DT."""
    states = [_state(model, k * DT) for k in range(N_FRAMES)]
    return tuple(np.array(x) for x in zip(*states))


def _fext(model: pin.Model, data: pin.Data, wrenches: dict[str, tuple[np.ndarray, np.ndarray]]) -> list[pin.Force]:
    """External forces from world wrenches (force, moment about the world origin) on the feet."""
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for side, (force, moment) in wrenches.items():
        j = foot_joint(model, side)
        fext[j] = data.oMi[j].actInv(pin.Force(force, moment))
    return fext


def _foot_centre(model: pin.Model, data: pin.Data, side: str) -> np.ndarray:
    """Midpoint of a foot's heel and toe contact points, after forwardKinematics."""
    ids = [model.getFrameId(f"{side}_{part}") for part in ("heel", "toe")]
    points = [pin.updateFramePlacement(model, data, i).translation for i in ids]
    return np.mean(points, axis=0)


@pytest.fixture(scope="module")
def balanced(model: pin.Model):
    """The motion with a chosen left-foot wrench and the right-foot wrench that zeroes the residual."""
    q, v, a = _motion(model)
    data = model.createData()
    left_cop, left_force, left_free = np.empty((N_FRAMES, 3)), np.empty((N_FRAMES, 3)), np.zeros((N_FRAMES, 3))
    right_force, right_moment = np.empty((N_FRAMES, 3)), np.empty((N_FRAMES, 3))
    right_centre, tau = np.empty((N_FRAMES, 3)), np.empty((N_FRAMES, model.nv))
    for t in range(N_FRAMES):
        pin.forwardKinematics(model, data, q[t])
        left_cop[t] = _foot_centre(model, data, "left") + [0.02 * np.sin(t), 0.01, 0.0]
        left_force[t] = [40.0 * np.cos(0.3 * t), -15.0, 300.0 + 10.0 * t]
        left_free[t, 2] = 1.5 * np.sin(0.2 * t)
        left_wrench = (left_force[t], np.cross(left_cop[t], left_force[t]) + left_free[t])
        base_tau = pin.rnea(model, data, q[t], v[t], a[t], _fext(model, data, {"left": left_wrench}))[:6]
        base = data.oMi[1]
        # The right foot supplies exactly what the free-flyer would: the residual then vanishes.
        right_force[t] = base.rotation @ base_tau[:3]
        right_moment[t] = base.rotation @ base_tau[3:] + np.cross(base.translation, right_force[t])
        right_centre[t] = _foot_centre(model, data, "right")
        both = {"left": left_wrench, "right": (right_force[t], right_moment[t])}
        tau[t] = pin.rnea(model, data, q[t], v[t], a[t], _fext(model, data, both))
    left = FootLoad(left_force, left_cop, left_free, np.ones(N_FRAMES, bool))
    right = FootLoad(
        right_force, right_centre, right_moment - np.cross(right_centre, right_force), np.ones(N_FRAMES, bool)
    )
    return q, v, a, left, right, tau


def _moments_about_origin(load: FootLoad) -> np.ndarray:
    """Per-frame moments of a load about the world origin."""
    return np.array([load.moment_about_origin(t) for t in range(len(load.force_n))])


def test_synthetic_velocities_and_accelerations_are_consistent(model: pin.Model) -> None:
    """v and a are the derivatives of q(t) (central differences in the tangent space)."""
    h = 1e-5
    for t in (0.013, 0.21):
        q, v, a = _state(model, t)
        (q_minus, v_minus, _), (q_plus, v_plus, _) = _state(model, t - h), _state(model, t + h)
        fd_v = (pin.difference(model, q, q_plus) - pin.difference(model, q, q_minus)) / (2 * h)
        np.testing.assert_allclose(fd_v, v, atol=1e-6)
        np.testing.assert_allclose((v_plus - v_minus) / (2 * h), a, atol=1e-5)


def test_both_feet_measured_leaves_no_residual(model: pin.Model, balanced) -> None:
    """Applying both known wrenches reproduces the RNEA torques and a zero residual."""
    q, v, a, left, right, tau = balanced
    contact = {side: np.ones(N_FRAMES, bool) for side in FEET}
    result = inverse_dynamics(model, q, v, a, {"left": left, "right": right}, contact)
    assert result.all_measured.all()
    np.testing.assert_allclose(result.residual_force_n, 0.0, atol=1e-8)
    np.testing.assert_allclose(result.residual_moment_nm, 0.0, atol=1e-8)
    np.testing.assert_allclose(result.tau, tau, atol=1e-8)


def test_unmeasured_foot_in_contact_gets_the_residual(model: pin.Model, balanced) -> None:
    """With only the left foot measured, the right foot's wrench is recovered from the residual."""
    q, v, a, left, right, tau = balanced
    contact = {side: np.ones(N_FRAMES, bool) for side in FEET}
    result = inverse_dynamics(model, q, v, a, {"left": left, "right": FootLoad.zeros(N_FRAMES)}, contact)
    estimate = result.loads["right"]
    assert not result.all_measured.any() and not estimate.measured.any()
    np.testing.assert_allclose(estimate.force_n, right.force_n, atol=1e-8)
    np.testing.assert_allclose(_moments_about_origin(estimate), _moments_about_origin(right), atol=1e-8)
    np.testing.assert_allclose(result.tau, tau, atol=1e-8)
    # Where it bears weight, the estimate is a COP on the foot's floor with a vertical free moment.
    bearing = estimate.force_n[:, 2] > 10.0
    assert bearing.any()
    np.testing.assert_allclose(estimate.cop_m[bearing, 2], right.cop_m[bearing, 2], atol=1e-12)
    np.testing.assert_allclose(estimate.free_moment_nm[bearing, :2], 0.0, atol=1e-8)
    assert np.isfinite(estimate.cop_m).all()


def test_input_loads_are_not_modified(model: pin.Model, balanced) -> None:
    """The estimate goes into the returned loads, not into the caller's."""
    q, v, a, left, _, _ = balanced
    empty = FootLoad.zeros(N_FRAMES)
    contact = {side: np.ones(N_FRAMES, bool) for side in FEET}
    inverse_dynamics(model, q, v, a, {"left": left, "right": empty}, contact)
    assert np.isnan(empty.cop_m).all() and not empty.force_n.any()


def test_flight_residual_is_the_momentum_rate(model: pin.Model, balanced) -> None:
    """With no foot in contact the residual force is m (a_com - g), in the world frame."""
    q, v, a, *_ = balanced
    contact = {side: np.zeros(N_FRAMES, bool) for side in FEET}
    loads = {side: FootLoad.zeros(N_FRAMES) for side in FEET}
    result = inverse_dynamics(model, q, v, a, loads, contact)
    assert result.all_measured.all()
    data = model.createData()
    mass = total_mass(model)
    for t in range(N_FRAMES):
        pin.centerOfMass(model, data, q[t], v[t], a[t])
        np.testing.assert_allclose(result.residual_force_n[t], mass * (data.acom[0] - model.gravity.linear), atol=1e-8)


def test_two_unmeasured_feet_are_not_estimated(model: pin.Model, balanced) -> None:
    """Two unknown wrenches cannot be told apart: the residual stays on the free-flyer."""
    q, v, a, left, right, _ = balanced
    contact = {side: np.ones(N_FRAMES, bool) for side in FEET}
    loads = {side: FootLoad.zeros(N_FRAMES) for side in FEET}
    result = inverse_dynamics(model, q, v, a, loads, contact)
    assert not result.all_measured.any()
    for side in FEET:
        assert np.isnan(result.loads[side].cop_m).all()
    np.testing.assert_allclose(result.residual_force_n, left.force_n + right.force_n, atol=1e-8)


def test_torque_per_kg_and_mass(model: pin.Model) -> None:
    """Normalised torques drop the free-flyer rows; the total mass is the sum of the bodies'."""
    tau = np.arange(2 * model.nv, dtype=float).reshape(2, model.nv)
    np.testing.assert_allclose(torque_nm_per_kg(tau, 2.0), tau[:, 6:] / 2.0)
    assert total_mass(model) == pytest.approx(sum(inertia.mass for inertia in model.inertias))


def test_bad_shapes_are_rejected(model: pin.Model, balanced) -> None:
    """Mismatched q, v, a lengths raise a ValueError that gives the expected shapes."""
    q, v, a, left, right, _ = balanced
    contact = {side: np.ones(N_FRAMES, bool) for side in FEET}
    with pytest.raises(ValueError, match="must be"):
        inverse_dynamics(model, q, v[:-1], a, {"left": left, "right": right}, contact)


def _plate(cop: np.ndarray, force: np.ndarray, free: np.ndarray) -> ForcePlate:
    """A force plate with the given COP, force and free moment (corners are irrelevant here)."""
    corners = np.array([[0.3, 0.2, 0.0], [-0.3, 0.2, 0.0], [-0.3, -0.2, 0.0], [0.3, -0.2, 0.0]])
    return ForcePlate(force_n=force, free_moment_nm=free, cop_m=cop, corners_m=corners)


def test_assign_plates_picks_the_nearest_foot_in_contact(model: pin.Model, balanced) -> None:
    """Plates go to the foot nearest their COP among the feet in contact; loads add up per foot."""
    q = balanced[0]
    data = model.createData()
    centres = {side: np.empty((N_FRAMES, 3)) for side in FEET}
    for t in range(N_FRAMES):
        pin.forwardKinematics(model, data, q[t])
        for side in FEET:
            centres[side][t] = _foot_centre(model, data, side)
    force = np.tile([10.0, 5.0, 400.0], (N_FRAMES, 1))
    free = np.tile([0.0, 0.0, 1.0], (N_FRAMES, 1))
    under_right = _plate(centres["right"] + [0.03, 0.0, 0.0], force, free)
    # A second plate under the right heel on the first half; unloaded (below threshold) after.
    heel_force = force.copy()
    heel_force[N_FRAMES // 2 :] = [0.0, 0.0, 15.0]
    under_heel = _plate(centres["right"] - [0.06, 0.0, 0.0], heel_force, 0.5 * free)
    contact = {"right": np.ones(N_FRAMES, bool), "left": np.ones(N_FRAMES, bool)}
    contact["right"][:5] = False  # flagged in the air, yet the plate is under it

    loads = assign_plates(model, q, [under_right, under_heel], contact)
    right, left = loads["right"], loads["left"]
    assert right.measured.all() and not left.measured.any()
    assert np.isnan(left.cop_m).all() and not left.force_n.any()
    half = slice(0, N_FRAMES // 2)
    np.testing.assert_allclose(right.force_n[half], 2 * force[half])
    np.testing.assert_allclose(right.free_moment_nm[half], 1.5 * free[half], atol=1e-9)
    np.testing.assert_allclose(right.cop_m[half], centres["right"][half] - [0.015, 0.0, 0.0], atol=1e-12)
    rest = slice(N_FRAMES // 2, None)
    np.testing.assert_allclose(right.force_n[rest], force[rest])
    np.testing.assert_allclose(right.cop_m[rest], under_right.cop_m[rest])

    # Within reach, a foot in contact is preferred to a nearer foot in the air.
    loads = assign_plates(model, q, [under_right], contact, reach_m=1.0)
    np.testing.assert_array_equal(loads["left"].measured, ~contact["right"])
    np.testing.assert_allclose(loads["left"].force_n[:5], force[:5])


# --- Real data: s02's normal walking trial, IK on the calibrated model --------------------------


def _contact_from_events(trial, side: str) -> np.ndarray:
    """Stance frames of one foot, from its strike and off events."""
    events = [e for e in trial.events if e.side == side[0]]
    stance = np.zeros(len(trial.time_s), bool)
    state, start = events[0].kind == "off", 0
    for event in events:
        frame = int(round(event.time_s * trial.rate_hz))
        stance[start:frame] = state
        state, start = event.kind == "strike", frame
    stance[start:] = state
    return stance


@pytest.fixture(scope="module")
def s02_walk():
    """s02's calibrated model, the IK of its (6 Hz low-passed) normal trial and its stance phases."""
    from ioc.mocap.ik import MarkerIK
    from ioc.mocap.scaling import LOCKED_JOINTS, calibrate

    subject = get_subject("s02")
    static = read_trial(subject.trial_path("static"), require_events=False)
    static_markers = {name: np.nanmean(xyz, axis=0) for name, xyz in static.markers.items()}
    calibrated = calibrate(subject.id, subject.height_m, subject.mass_kg, subject.gender, static_markers, "s02 static")
    model = calibrated.build()
    trial = read_trial(subject.trial_path("normal"))
    names = [name for name in calibrated.markers if name in trial.markers]
    markers = np.stack([trial.markers[name] for name in names], axis=1)
    if not np.isfinite(markers).all():
        pytest.skip("s02 normal has marker gaps; this test filters complete trajectories only")
    b, a = butter(2, 6.0 / (0.5 * trial.rate_hz))
    markers = filtfilt(b, a, markers, axis=0)
    pelvis = ("R_IAS", "L_IAS", "R_IPS", "L_IPS")
    q0 = np.array(calibrated.static_q)
    # Start from the static pose carried to where the pelvis is at the first frame.
    first = markers[0, [names.index(n) for n in pelvis]].mean(axis=0)
    q0[:3] += first - np.mean([static_markers[n] for n in pelvis], axis=0)
    ik = MarkerIK(model, calibrated.point_targets(model, names), locked_joints=LOCKED_JOINTS)
    q = ik.solve_trial(q0, markers).q
    contact = {side: _contact_from_events(trial, side) for side in FEET}
    return model, trial, q, contact


def test_s02_plates_go_to_the_stance_foot(s02_walk) -> None:
    """Each plate's whole load goes to one foot, in stance, and the two plates to different feet."""
    model, trial, q, contact = s02_walk
    loads = assign_plates(model, q, trial.plates, contact)
    feet = []
    for plate in trial.plates:
        loaded = plate.force_n[:, 2] > 20.0
        (side,) = [s for s in FEET if np.allclose(loads[s].force_n[loaded], plate.force_n[loaded])]
        assert loads[side].measured[loaded].all() and contact[side][loaded].all()
        np.testing.assert_allclose(loads[side].cop_m[loaded], plate.cop_m[loaded])
        np.testing.assert_allclose(loads[side].free_moment_nm[loaded], plate.free_moment_nm[loaded], atol=1e-9)
        feet.append(side)
    assert sorted(feet) == ["left", "right"]


def test_s02_residual_is_small_where_measured(s02_walk) -> None:
    """Where every stance foot is on a plate the residual is a few % of body weight (vs ~100 %)."""
    model, trial, q, contact = s02_walk
    n = len(q)
    v = np.zeros((n, model.nv))
    for t in range(1, n - 1):
        v[t] = pin.difference(model, q[t - 1], q[t + 1]) * (0.5 * trial.rate_hz)
    a = np.zeros_like(v)
    a[1:-1] = (v[2:] - v[:-2]) * (0.5 * trial.rate_hz)
    loads = assign_plates(model, q, trial.plates, contact)
    result = inverse_dynamics(model, q, v, a, loads, contact)
    weight = total_mass(model) * G
    inner = np.zeros(n, bool)
    inner[2:-2] = True  # the end frames have no central differences
    measured = result.all_measured & inner
    assert measured.sum() > 50
    assert np.median(np.linalg.norm(result.residual_force_n[measured], axis=1)) < 0.05 * weight
    # Single support off the plates: the estimated foot carries about the body weight.
    single = inner & (contact["right"] ^ contact["left"]) & ~result.all_measured
    estimated_fz = np.concatenate([result.loads[s].force_n[single & contact[s], 2] for s in FEET])
    assert single.sum() > 20 and 0.8 < np.median(estimated_fz) / weight < 1.2


def test_s02_plate_delay_is_found_and_follows_a_known_shift(s02_walk) -> None:
    """s02's plates lag its markers by ~12 ms; reading them 10 ms earlier adds 10 ms to the estimate."""
    from ioc.mocap.filtering import configuration_derivatives, filter_plate

    model, trial, q, contact = s02_walk
    v, a = configuration_derivatives(model, q, trial.rate_hz)
    plates = [filter_plate(p, trial.rate_hz) for p in trial.plates]
    base = plate_delay_s(model, q, v, a, plates, contact, trial.rate_hz)
    assert 0.005 <= base <= 0.025
    earlier = [filter_plate(p, trial.rate_hz, delay_s=-0.010) for p in trial.plates]
    assert plate_delay_s(model, q, v, a, earlier, contact, trial.rate_hz) == pytest.approx(base + 0.010, abs=0.002)
