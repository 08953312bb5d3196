"""forward.casadi.dynamics against Pinocchio on subject-scaled models (one with toes) and random states."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from forward.casadi.dynamics import SymbolicModel
from forward.toes import with_toes
from ioc.mocap.pipeline import build_reference

TOL = 1e-9
SEEDS = (0, 1, 2, 3)
FRAMES = ("right_heel", "left_toe", "left_hand", "right_toes")
REFERENCES = {"local": pin.LOCAL, "local_world_aligned": pin.LOCAL_WORLD_ALIGNED}


def _max_abs(a, b) -> float:
    """Max absolute difference of two arrays (after flattening CasADi column vectors)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a.reshape(b.shape) - b)))


def _bounds(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    """Finite configuration bounds: the root translation within 1 m, other infinite limits at pi."""
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lo[:3], hi[:3] = np.maximum(lo[:3], -1.0), np.minimum(hi[:3], 1.0)
    return np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)


class Case:
    """One subject's model, its SymbolicModel and compiled CasADi functions of every method."""

    def __init__(self, subject: str) -> None:
        """Build the model and the ca.Functions once (they are shared by the module's tests); `sNN-toes` with toe joints."""
        self.model = build_reference(subject.split("-")[0], "normal").model()
        if subject.endswith("-toes"):
            self.model = with_toes(self.model)
        self.sym = SymbolicModel(self.model)
        self.lo, self.hi = _bounds(self.model)
        q, q1 = ca.SX.sym("q", self.sym.nq), ca.SX.sym("q1", self.sym.nq)
        v, a, dv = (ca.SX.sym(n, self.sym.nv) for n in ("v", "a", "dv"))
        self.rnea = ca.Function("rnea", [q, v, a], [self.sym.rnea(q, v, a)])
        self.com = ca.Function("com", [q], [self.sym.com(q)])
        self.integrate = ca.Function("integrate", [q, dv], [self.sym.integrate(q, dv)])
        self.difference = ca.Function("difference", [q, q1], [self.sym.difference(q, q1)])
        self.frames = {}
        for name in filter(self.model.existFrame, FRAMES):
            fid = self.model.getFrameId(name)
            r, p = self.sym.frame_placement(q, fid)
            outs = [r, p, self.sym.frame_classical_acceleration(q, v, a, fid)]
            for ref in REFERENCES:
                outs += [self.sym.frame_velocity(q, v, fid, ref), self.sym.frame_jacobian(q, fid, ref)]
            self.frames[name] = (fid, ca.Function(f"frame_{name}", [q, v, a], outs))

    def state(self, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A random (q, v, a) from a fixed seed."""
        pin.seed(seed)
        rng = np.random.default_rng(seed)
        q = pin.randomConfiguration(self.model, self.lo, self.hi)
        return q, rng.normal(size=self.sym.nv), rng.normal(size=self.sym.nv)


@pytest.fixture(scope="module", params=["s02", "s07", "s02-toes"])
def case(request: pytest.FixtureRequest) -> Case:
    """A subject-scaled model with its compiled symbolic functions."""
    return Case(request.param)


def test_rnea_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    for seed in SEEDS:
        q, v, a = case.state(seed)
        assert _max_abs(case.rnea(q, v, a), pin.rnea(case.model, data, q, v, a)) <= TOL


def test_rnea_gravity_only_is_static_torque(case: Case) -> None:
    q, _, _ = case.state(7)
    zero = np.zeros(case.sym.nv)
    expected = pin.computeGeneralizedGravity(case.model, case.model.createData(), q)
    assert _max_abs(case.rnea(q, zero, zero), expected) <= TOL


def test_com_matches_pinocchio(case: Case) -> None:
    data = case.model.createData()
    for seed in SEEDS:
        q, _, _ = case.state(seed)
        assert _max_abs(case.com(q), pin.centerOfMass(case.model, data, q)) <= TOL


@pytest.mark.parametrize("frame", FRAMES)
def test_frame_quantities_match_pinocchio(case: Case, frame: str) -> None:
    if frame not in case.frames:
        pytest.skip(f"{frame} is on the toes model only")
    fid, fn = case.frames[frame]
    data = case.model.createData()
    for seed in SEEDS:
        q, v, a = case.state(seed)
        pin.forwardKinematics(case.model, data, q, v, a)
        pin.updateFramePlacements(case.model, data)
        r, p, acc, *per_reference = fn(q, v, a)
        assert _max_abs(r, data.oMf[fid].rotation) <= TOL
        assert _max_abs(p, data.oMf[fid].translation) <= TOL
        expected_acc = pin.getFrameClassicalAcceleration(case.model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        assert _max_abs(acc, expected_acc.linear) <= TOL
        for (vel, jac), ref in zip(zip(per_reference[::2], per_reference[1::2]), REFERENCES.values()):
            assert _max_abs(vel, pin.getFrameVelocity(case.model, data, fid, ref).vector) <= TOL
            expected_jac = pin.computeFrameJacobian(case.model, case.model.createData(), q, fid, ref)
            assert _max_abs(jac, expected_jac) <= TOL


def test_integrate_matches_pinocchio(case: Case) -> None:
    for seed in SEEDS:
        q, dv, _ = case.state(seed)
        assert _max_abs(case.integrate(q, dv), pin.integrate(case.model, q, dv)) <= TOL


def test_difference_matches_pinocchio(case: Case) -> None:
    for seed in SEEDS:
        q0, _, _ = case.state(seed)
        q1, _, _ = case.state(seed + 100)
        assert _max_abs(case.difference(q0, q1), pin.difference(case.model, q0, q1)) <= TOL


@pytest.mark.parametrize("scale", [1.0, 1e-3, 1e-8, 0.0])
def test_difference_inverts_integrate(case: Case, scale: float) -> None:
    for seed in SEEDS:
        q, dv, _ = case.state(seed)
        dv = scale * dv
        # The SE3 log returns a rotation angle in [0, pi], so the round trip holds only below pi.
        dv[3:6] *= min(1.0, 2.5 / max(np.linalg.norm(dv[3:6]), 1e-300))
        q1 = np.asarray(case.integrate(q, dv)).ravel()
        assert _max_abs(case.difference(q, q1), dv) <= TOL
        expected = pin.difference(case.model, q, pin.integrate(case.model, q, dv))
        assert _max_abs(case.difference(q, q1), expected) <= TOL


def test_autodiff_translation_jacobian_matches_pinocchio(case: Case) -> None:
    """d p_frame(q (+) dv) / d dv at dv = 0 is Pinocchio's LOCAL_WORLD_ALIGNED translational Jacobian."""
    fid = case.model.getFrameId("right_heel")
    q, dv = ca.SX.sym("q", case.sym.nq), ca.SX.sym("dv", case.sym.nv)
    _, p = case.sym.frame_placement(case.sym.integrate(q, dv), fid)
    fn = ca.Function("dp", [q, dv], [ca.jacobian(p, dv)])
    for seed in SEEDS:
        qn, _, _ = case.state(seed)
        jac = np.asarray(fn(qn, np.zeros(case.sym.nv)))
        expected = pin.computeFrameJacobian(case.model, case.model.createData(), qn, fid, pin.LOCAL_WORLD_ALIGNED)
        assert np.isfinite(jac).all()
        assert _max_abs(jac, expected[:3]) <= TOL


def test_velocity_is_jacobian_times_v(case: Case) -> None:
    fid = case.model.getFrameId("left_toe")
    q, v = ca.SX.sym("q", case.sym.nq), ca.SX.sym("v", case.sym.nv)
    fn = ca.Function("dv", [q], [ca.jacobian(case.sym.frame_velocity(q, v, fid, "local"), v)])
    jac = ca.Function("frame_jac", [q], [case.sym.frame_jacobian(q, fid, "local")])
    qn, _, _ = case.state(5)
    assert _max_abs(fn(qn), np.asarray(jac(qn))) <= TOL


def test_rnea_derivatives_are_finite_at_rest(case: Case) -> None:
    q, v, a = (ca.SX.sym(n, k) for n, k in (("q", case.sym.nq), ("v", case.sym.nv), ("a", case.sym.nv)))
    fn = ca.Function("drnea", [q, v, a], [ca.jacobian(case.sym.rnea(q, v, a), ca.vertcat(q, v, a))])
    qn, _, _ = case.state(0)
    assert np.isfinite(np.asarray(fn(qn, np.zeros(case.sym.nv), np.zeros(case.sym.nv)))).all()


def test_unsupported_joint_is_named() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slider")
    with pytest.raises(ValueError, match="slider.*JointModelPX"):
        SymbolicModel(model)


def test_unknown_reference_is_rejected(case: Case) -> None:
    q, v = ca.SX.sym("q", case.sym.nq), ca.SX.sym("v", case.sym.nv)
    with pytest.raises(ValueError, match="reference"):
        case.sym.frame_velocity(q, v, case.model.getFrameId("left_toe"), "world")
