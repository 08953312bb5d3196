"""Tests of ioc.mocap.ik: recovery of a known walking-like motion on s02's calibrated model.

The model markers of a synthetic motion (pelvis travelling along x at 1.3 m/s, legs and arms
swinging within their joint limits, cervical joints at 0) are computed from the calibrated
offsets, then tracked by the IK from the static pose moved onto the first frame, as the
pipeline does. Noise-free, the motion must come back exactly, also with markers missing. With
2 mm of noise on every marker the error is that of the noise itself: each frame's solution fits
the markers at least as well as the true pose does, and the joint-angle RMS matches the one a
first-order propagation of the noise through the least-squares problem predicts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from forward.angles import TABLE_I, joint_angle_map
from ioc.mocap.filtering import butter_zero_lag, filter_configurations
from ioc.mocap.ik import IkResult, MarkerIK, PointTargets, rigidity_outliers
from ioc.mocap.c3d import PELVIS_MARKERS, read_trial
from ioc.mocap.reference import ReferenceOptions
from ioc.mocap.scaling import LOCKED_JOINTS, SubjectModel, calibrate
from ioc.mocap.subjects import get_subject

N_FRAMES = 50
RATE_HZ = 50.0
STRIDE_S = 1.0  # one gait cycle in the 50 frames
SPEED_M_S = 1.3
NOISE_M = 0.002  # standard deviation on each coordinate of each marker
ALWAYS_MISSING = ("R_FME", "L_FME", "R_TAM", "L_TAM")  # absent from the trials of s07 and s18
DROPPED_PER_FRAME = 5
LIMIT_ATOL = 1e-9
# A random drop may leave a segment underdetermined (both hand markers gone, say): no IK can
# recover the pose there, so such draws are redrawn. Smallest singular value of the weighted
# Jacobian at the true pose (m/rad); with every marker present it is ~0.05.
MIN_SINGULAR_VALUE = 1e-3
# The noisy RMS may exceed the first-order prediction by sampling (50 frames) and nonlinearity.
PREDICTION_MARGIN = 1.15


@dataclass
class Synthetic:
    """s02's calibrated model, the synthetic motion and its exact model markers."""

    sm: SubjectModel
    model: pin.Model
    names: list[str]
    points: PointTargets
    truth_q: np.ndarray  # (T, nq)
    markers_m: np.ndarray  # (T, M, 3)
    static_markers_m: np.ndarray  # (M, 3): the model markers at the static pose
    revolute_q: np.ndarray  # q indices of the non-locked 1-DoF joints
    revolute_names: list[str]


def _q_index(model: pin.Model, joint: str) -> int:
    return model.idx_qs[model.getJointId(joint)]


def _walking_motion(
    model: pin.Model, static_q: np.ndarray, n_frames: int = N_FRAMES, rate_hz: float = RATE_HZ
) -> np.ndarray:
    """A smooth gait-like motion: sinusoids about the static posture, one stride per STRIDE_S."""
    static_rpy = pin.rpy.matrixToRpy(pin.Quaternion(static_q[3:7]).toRotationMatrix())
    qs = np.tile(static_q, (n_frames, 1))
    for k, q in enumerate(qs):
        phase = 2.0 * np.pi * (k / rate_hz) / STRIDE_S
        q[:3] = [SPEED_M_S * k / rate_hz, 0.02 * np.sin(phase), 0.95 + 0.015 * np.cos(2.0 * phase)]
        rpy = [0.05 * np.sin(phase), static_rpy[1] + 0.03 * np.sin(2.0 * phase), 0.08 * np.sin(phase + 0.3)]
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(np.array(rpy))).coeffs()

        def set_(joint: str, value: float) -> None:
            q[_q_index(model, joint)] = value

        def around_static(joint: str, amplitude: float, ph: float) -> None:
            set_(joint, static_q[_q_index(model, joint)] + amplitude * np.sin(ph))

        for side, offset in (("right", 0.0), ("left", np.pi)):
            p = phase + offset
            set_(f"{side}_hip_Z", 0.2 + 0.45 * np.sin(p))  # -15..+37 degrees
            set_(f"{side}_hip_X", 0.03 + 0.05 * np.sin(p + 1.0))
            set_(f"{side}_hip_Y", 0.05 + 0.08 * np.sin(p - 0.5))
            # 0..57 degrees: the knee comes back to full extension, its lower limit.
            set_(f"{side}_knee_Z", 0.5 - 0.5 * np.cos(p + 0.6))
            set_(f"{side}_ankle_Z", 0.05 + 0.2 * np.sin(p - 1.2))
            set_(f"{side}_ankle_X", 0.03 + 0.06 * np.sin(p + 0.4))
            around_static(f"{side}_clavicle_joint_X", 0.03, 2.0 * p)
            around_static(f"{side}_shoulder_Z", -0.3, p)  # arms swing against the legs
            around_static(f"{side}_shoulder_X", 0.05, p)
            around_static(f"{side}_shoulder_Y", 0.05, p + 0.5)
            set_(f"{side}_elbow_Z", 0.45 + 0.2 * np.sin(p - 0.5))
            around_static(f"{side}_elbow_Y", 0.1, p)
            around_static(f"{side}_wrist_Z", 0.1, p + 1.0)
            around_static(f"{side}_wrist_X", 0.05, p)
        around_static("middle_lumbar_Z", 0.03, 2.0 * phase)
        around_static("middle_lumbar_X", 0.03, phase)
        around_static("middle_thoracic_Z", 0.02, 2.0 * phase + 1.0)
        around_static("middle_thoracic_X", 0.02, phase + 1.0)
        around_static("middle_thoracic_Y", -0.06, phase)  # thorax counter-rotates the pelvis
        for joint in LOCKED_JOINTS:
            set_(joint, 0.0)
    return qs


def _model_markers(model: pin.Model, data: pin.Data, points: PointTargets, q: np.ndarray) -> np.ndarray:
    """World positions of the calibrated markers: oMi[joint] * local offset."""
    pin.forwardKinematics(model, data, q)
    return np.array([data.oMi[int(j)].act(p) for j, p in zip(points.joint_ids, points.local_m)])


@pytest.fixture(scope="module")
def synthetic() -> Synthetic:
    subject = get_subject("s02")
    path = subject.trial_path("static")
    static = read_trial(path, require_events=False)
    static_markers = {name: np.nanmean(xyz, axis=0) for name, xyz in static.markers.items()}
    sm = calibrate(subject.id, subject.height_m, subject.mass_kg, subject.gender, static_markers,
                   f"s02 static trial {path.name}")
    model = sm.build()
    names = list(sm.markers)
    points = sm.point_targets(model, names)
    data = model.createData()
    truth = _walking_motion(model, np.array(sm.static_q))
    markers = np.array([_model_markers(model, data, points, q) for q in truth])
    revolute = [j for j in range(2, model.njoints) if model.nqs[j] == 1 and model.names[j] not in LOCKED_JOINTS]
    return Synthetic(
        sm, model, names, points, truth, markers,
        _model_markers(model, data, points, np.array(sm.static_q)),
        np.array([model.idx_qs[j] for j in revolute]), [model.names[j] for j in revolute],
    )


def _initial_pose(syn: Synthetic, targets_m: np.ndarray) -> np.ndarray:
    """The static pose translated onto the pelvis markers of the first frame (as the pipeline does)."""
    pelvis = [syn.names.index(m) for m in PELVIS_MARKERS]
    q0 = np.array(syn.sm.static_q)
    q0[:3] += np.nanmean(targets_m[0, pelvis], axis=0) - syn.static_markers_m[pelvis].mean(axis=0)
    return q0


def _ik(syn: Synthetic) -> MarkerIK:
    """The IK with the pipeline's default tolerance and iteration budget."""
    options = ReferenceOptions()
    return MarkerIK(syn.model, syn.points, LOCKED_JOINTS, tol=options.ik_tolerance_rad,
                    max_iterations=options.ik_max_iterations)


def _observable(ik: MarkerIK, q: np.ndarray, targets_m: np.ndarray) -> bool:
    _, jac, _ = ik.residuals(q, targets_m)
    return np.linalg.svd(jac[:, ik.free_v], compute_uv=False)[-1] > MIN_SINGULAR_VALUE


def _noisy(syn: Synthetic) -> np.ndarray:
    return syn.markers_m + np.random.default_rng(2019).normal(0.0, NOISE_M, syn.markers_m.shape)


def _with_missing(syn: Synthetic, markers_m: np.ndarray) -> np.ndarray:
    """FME/TAM missing throughout and DROPPED_PER_FRAME more random markers missing per frame."""
    ik = _ik(syn)
    rng = np.random.default_rng(7)
    always = [syn.names.index(n) for n in ALWAYS_MISSING]
    others = np.setdiff1d(np.arange(len(syn.names)), always)
    out = markers_m.copy()
    out[:, always] = np.nan
    for t in range(N_FRAMES):
        while True:
            frame = out[t].copy()
            frame[rng.choice(others, DROPPED_PER_FRAME, replace=False)] = np.nan
            if _observable(ik, syn.truth_q[t], frame):
                out[t] = frame
                break
    return out


@pytest.fixture(scope="module")
def cases(synthetic: Synthetic) -> dict[str, tuple[np.ndarray, IkResult]]:
    """Targets and IK result of each case, solved once for the module."""
    noisy = _noisy(synthetic)
    targets = {
        "clean": synthetic.markers_m,
        "noisy": noisy,
        "missing": _with_missing(synthetic, synthetic.markers_m),
        "missing_noisy": _with_missing(synthetic, noisy),
    }
    return {name: (tg, _ik(synthetic).solve_trial(_initial_pose(synthetic, tg), tg))
            for name, tg in targets.items()}


def _angle_rms_deg(syn: Synthetic, q: np.ndarray, columns: np.ndarray | None = None) -> float:
    columns = syn.revolute_q if columns is None else columns
    return float(np.degrees(np.sqrt(np.mean((q[:, columns] - syn.truth_q[:, columns]) ** 2))))


def _base_errors(syn: Synthetic, q: np.ndarray) -> tuple[float, float]:
    """Largest base position error (m) and base orientation error (degrees) over the frames."""
    position = np.max(np.linalg.norm(q[:, :3] - syn.truth_q[:, :3], axis=1))
    def rot(qt: np.ndarray) -> np.ndarray:
        return pin.Quaternion(qt[3:7]).toRotationMatrix()

    rotation = max(np.linalg.norm(pin.log3(rot(a).T @ rot(b))) for a, b in zip(q, syn.truth_q))
    return float(position), float(np.degrees(rotation))


def _table_i_columns(syn: Synthetic) -> np.ndarray:
    mapping = joint_angle_map()
    return np.array([_q_index(syn.model, mapping[name][0]) for name in TABLE_I])


def _predicted_rms_deg(syn: Synthetic, targets_m: np.ndarray, columns: np.ndarray | None = None) -> float:
    """Joint-angle RMS that NOISE_M produces to first order in the weighted least-squares IK.

    dq = -(J^T W J)^-1 J^T W e  with  e ~ N(0, sigma^2 I):
    Cov(dq) = sigma^2 (J^T W J)^-1 J^T W^2 J (J^T W J)^-1, J at the true pose of each frame.
    """
    ik = _ik(syn)
    columns = syn.revolute_q if columns is None else columns
    # q index of a 1-DoF joint -> its position among the IK's free velocity coordinates.
    v_of_q = {syn.model.idx_qs[j]: syn.model.idx_vs[j] for j in range(2, syn.model.njoints)}
    k = np.searchsorted(ik.free_v, [v_of_q[c] for c in columns])
    variance = np.zeros(len(columns))
    for t in range(N_FRAMES):
        _, jac_w, _ = ik.residuals(syn.truth_q[t], targets_m[t])  # rows already times sqrt(w)
        ok = np.isfinite(targets_m[t]).all(axis=1)
        w = np.repeat(syn.points.weights[ok], 3)
        jf = jac_w[:, ik.free_v]
        inv = np.linalg.inv(jf.T @ jf)
        cov = NOISE_M**2 * inv @ (jf.T * w) @ jf @ inv
        variance += np.diag(cov)[k]
    return float(np.degrees(np.sqrt(variance.sum() / (N_FRAMES * len(columns)))))


def _assert_fits_at_least_as_well_as_truth(syn: Synthetic, targets_m: np.ndarray, result: IkResult) -> None:
    """The IK reached the least-squares optimum: no frame fits worse than the true pose would."""
    data = syn.model.createData()
    for t in range(N_FRAMES):
        true_m = _model_markers(syn.model, data, syn.points, syn.truth_q[t])
        true_errors = np.linalg.norm(true_m - targets_m[t], axis=1)
        true_cost = np.nansum(syn.points.weights * true_errors**2)
        ik_cost = np.nansum(syn.points.weights * result.errors_m[t] ** 2)
        assert ik_cost <= true_cost * (1.0 + 1e-9) + 1e-14, (t, ik_cost, true_cost)  # m^2


def test_synthetic_motion_is_within_the_limits(synthetic: Synthetic) -> None:
    model, q = synthetic.model, synthetic.truth_q
    limited = np.array([model.idx_qs[j] for j in range(2, model.njoints)])
    assert np.all(q[:, limited] >= model.lowerPositionLimit[limited])
    assert np.all(q[:, limited] <= model.upperPositionLimit[limited])
    for joint in LOCKED_JOINTS:
        assert np.all(q[:, _q_index(model, joint)] == 0.0)
    assert len(synthetic.revolute_q) == model.njoints - 2 - len(LOCKED_JOINTS)
    speed = (q[-1, 0] - q[0, 0]) / ((N_FRAMES - 1) / RATE_HZ)
    assert speed == pytest.approx(SPEED_M_S)
    # The start is a real one: the static pose is far from the first frame.
    assert np.degrees(np.max(np.abs(synthetic.truth_q[0, 7:] - np.array(synthetic.sm.static_q)[7:]))) > 10.0


def test_noise_free_recovery(synthetic: Synthetic, cases) -> None:
    targets, result = cases["clean"]
    rms = _angle_rms_deg(synthetic, result.q)
    position_m, rotation_deg = _base_errors(synthetic, result.q)
    assert rms < 0.05, rms
    assert position_m < 1e-4, position_m
    assert rotation_deg < 0.05, rotation_deg
    assert np.max(result.errors_m) < 1e-4
    _assert_fits_at_least_as_well_as_truth(synthetic, targets, result)


def test_noisy_recovery_is_limited_by_the_noise_only(synthetic: Synthetic, cases) -> None:
    """2 mm per coordinate: the RMS is the first-order propagated noise (~0.9 deg over all joints).

    The small segments (forearm pronation between styloids ~5 cm apart, wrist, subtalar joint)
    dominate; Table I's lower-limb angles come out at ~0.65 deg.
    """
    targets, result = cases["noisy"]
    _assert_fits_at_least_as_well_as_truth(synthetic, targets, result)
    table_i = _table_i_columns(synthetic)
    for columns, ceiling in ((None, 1.1), (table_i, 0.8)):
        rms = _angle_rms_deg(synthetic, result.q, columns)
        predicted = _predicted_rms_deg(synthetic, targets, columns)
        assert rms < PREDICTION_MARGIN * predicted, (rms, predicted)
        assert rms < ceiling, rms
    position_m, rotation_deg = _base_errors(synthetic, result.q)
    assert position_m < 3 * np.sqrt(3) * NOISE_M and rotation_deg < 3.0


def test_pipeline_recovery_of_a_noisy_trial(synthetic: Synthetic) -> None:
    """As the reference pipeline runs: 2 strides at the trials' 100 Hz with 2 mm noise, markers
    filtered at 6 Hz, IK, angles filtered at 6 Hz. The filter removes most of the white noise
    (its band is ~6 of 50 Hz) and keeps the gait harmonics: < 0.5 deg RMS on every joint."""
    rate_hz, n_frames = 100.0, 200
    truth = _walking_motion(synthetic.model, np.array(synthetic.sm.static_q), n_frames, rate_hz)
    data = synthetic.model.createData()
    markers = np.array([_model_markers(synthetic.model, data, synthetic.points, q) for q in truth])
    noisy = markers + np.random.default_rng(2020).normal(0.0, NOISE_M, markers.shape)
    targets = butter_zero_lag(noisy, rate_hz)
    q = _ik(synthetic).solve_trial(_initial_pose(synthetic, targets), targets).q
    q = filter_configurations(synthetic.model, q, rate_hz)
    for columns in (synthetic.revolute_q, _table_i_columns(synthetic)):
        rms = float(np.degrees(np.sqrt(np.mean((q[:, columns] - truth[:, columns]) ** 2))))
        assert rms < 0.5, rms


def test_missing_markers_recovery(synthetic: Synthetic, cases) -> None:
    """FME/TAM absent throughout and 5 random markers missing per frame: still an exact recovery."""
    targets, result = cases["missing"]
    assert np.isnan(targets).any(axis=2).sum() == N_FRAMES * (len(ALWAYS_MISSING) + DROPPED_PER_FRAME)
    rms = _angle_rms_deg(synthetic, result.q)
    position_m, rotation_deg = _base_errors(synthetic, result.q)
    assert rms < 0.05, rms
    assert position_m < 1e-4 and rotation_deg < 0.05
    _assert_fits_at_least_as_well_as_truth(synthetic, targets, result)


def test_missing_noisy_markers_recovery(synthetic: Synthetic, cases) -> None:
    """With 2 mm noise too, the fewer markers cost only what the propagated noise predicts."""
    targets, result = cases["missing_noisy"]
    _assert_fits_at_least_as_well_as_truth(synthetic, targets, result)
    rms = _angle_rms_deg(synthetic, result.q)
    predicted = _predicted_rms_deg(synthetic, targets)
    assert rms < PREDICTION_MARGIN * predicted, (rms, predicted)
    assert rms < 1.3, rms
    table_i = _table_i_columns(synthetic)
    assert _angle_rms_deg(synthetic, result.q, table_i) < 1.0


@pytest.mark.parametrize("case", ["clean", "noisy", "missing", "missing_noisy"])
def test_solutions_respect_the_joint_limits(synthetic: Synthetic, cases, case: str) -> None:
    _, result = cases[case]
    model = synthetic.model
    limited = np.array([model.idx_qs[j] for j in range(2, model.njoints) if model.nqs[j] == 1])
    q = result.q[:, limited]
    assert np.all(q >= model.lowerPositionLimit[limited] - LIMIT_ATOL)
    assert np.all(q <= model.upperPositionLimit[limited] + LIMIT_ATOL)
    np.testing.assert_allclose(np.linalg.norm(result.q[:, 3:7], axis=1), 1.0, atol=1e-9)
    for joint in LOCKED_JOINTS:
        assert np.all(result.q[:, _q_index(model, joint)] == 0.0)


def test_noise_pushes_the_extended_knee_onto_its_limit(synthetic: Synthetic, cases) -> None:
    """The limit checks are not vacuous: near full extension, noise drives the knee to its stop."""
    _, result = cases["noisy"]
    model = synthetic.model
    knees = [_q_index(model, f"{side}_knee_Z") for side in ("right", "left")]
    at_limit = np.abs(result.q[:, knees] - model.lowerPositionLimit[knees]) <= LIMIT_ATOL
    assert at_limit.any()


@pytest.mark.parametrize("case", ["clean", "noisy", "missing", "missing_noisy"])
def test_errors_are_nan_exactly_where_targets_are(cases, case: str) -> None:
    targets, result = cases[case]
    assert result.errors_m.shape == targets.shape[:2]
    np.testing.assert_array_equal(np.isnan(result.errors_m), ~np.isfinite(targets).all(axis=2))
    assert result.q.shape[0] == result.iterations.shape[0] == N_FRAMES
    assert np.all(result.iterations >= 1)


def test_rigidity_outliers_flag_a_displaced_marker(synthetic: Synthetic) -> None:
    """A marker moved 5 cm away from its segment mates is flagged in those frames, nothing else."""
    names = synthetic.names
    segments = [synthetic.sm.markers[n]["segment"] for n in names]
    anchors = np.array([synthetic.sm.markers[n]["weight"] >= 0.5 for n in names])
    trial = _noisy(synthetic)
    expected = np.zeros(trial.shape[:2], dtype=bool)
    for marker, frames in (("R_FCC", slice(10, 20)), ("L_IAS", slice(30, 33))):
        i = names.index(marker)
        mates = [k for k, s in enumerate(segments) if s == segments[i] and k != i and anchors[k]]
        away = trial[frames, i] - trial[frames][:, mates].mean(axis=1)
        trial[frames, i] += 0.05 * away / np.linalg.norm(away, axis=1, keepdims=True)
        expected[frames, i] = True
    flagged = rigidity_outliers(trial, synthetic.static_markers_m, segments, 0.03, anchors)
    np.testing.assert_array_equal(flagged, expected)
    # Clean (noisy but rigid) frames: nothing flagged, with or without the anchor selection.
    clean = _noisy(synthetic)
    assert not rigidity_outliers(clean, synthetic.static_markers_m, segments, 0.03, anchors).any()
    assert not rigidity_outliers(clean, synthetic.static_markers_m, segments).any()
