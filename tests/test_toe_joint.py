"""The toe joint (`--model human-toes`): the same body split at the metatarsal heads, a passive
spring-damper hinge, and a stance foot whose heel rises over its toes."""

from __future__ import annotations

import subprocess
import sys

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from forward.gait_solver import GaitSolver
from forward.phase_plan import with_contacts
from forward.toes import (
    MTP_DAMPING_NM_S_PER_RAD,
    MTP_STIFFNESS_NM_PER_RAD,
    TOE_PAD_FRACTION,
    PassiveToesActuation,
    lift_configuration,
    lift_plan,
    lift_state,
    mtp_joint,
    with_toes,
)
from ioc.assets import load_weights
from ioc.simulation.simulate import gait_problem

MU = 0.8


@pytest.fixture(scope="module")
def toes(s02):
    return with_toes(s02[0])


def test_the_toes_split_the_foot_without_changing_the_body(s02, toes) -> None:
    model = s02[0]
    assert (toes.nq, toes.nv) == (model.nq + 2, model.nv + 2)
    assert pin.computeTotalMass(toes) == pytest.approx(pin.computeTotalMass(model), rel=1e-12)
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(model)
    q[:3] = rng.normal(size=3)
    lifted = lift_configuration(toes, q)
    data, tdata = model.createData(), toes.createData()
    np.testing.assert_allclose(pin.centerOfMass(toes, tdata, lifted), pin.centerOfMass(model, data, q), atol=1e-12)
    pin.framesForwardKinematics(model, data, q)
    pin.framesForwardKinematics(toes, tdata, lifted)
    # Joints inserted in depth-first order: CRBA's mass matrix is the one RNEA's accelerations give.
    mass = pin.crba(toes, tdata, lifted)
    mass = np.triu(mass) + np.triu(mass, 1).T
    zero = np.zeros(toes.nv)
    bias = pin.rnea(toes, tdata, lifted, zero, zero).copy()
    from_rnea = np.column_stack([pin.rnea(toes, tdata, lifted, zero, e) - bias for e in np.eye(toes.nv)])
    np.testing.assert_allclose(mass, from_rnea, atol=1e-9)
    for frame in model.frames:
        placement = tdata.oMf[toes.getFrameId(frame.name)]
        assert placement.isApprox(data.oMf[model.getFrameId(frame.name)], 1e-10), frame.name
    for side in ("right", "left"):
        toe, heel = (tdata.oMf[toes.getFrameId(f"{side}_{p}")] for p in ("toe", "heel"))
        pad = tdata.oMf[toes.getFrameId(f"{side}_toes")]
        forward = tdata.oMi[toes.getJointId(f"{side}_ankle_X")].rotation[:, 0]  # the foot frame's x
        length = np.linalg.norm(toe.translation - heel.translation)
        # At zero toe angle: ahead of the metatarsal heads along the foot, axes as the toe point's.
        np.testing.assert_allclose(pad.translation - toe.translation, TOE_PAD_FRACTION * length * forward, atol=1e-12)
        np.testing.assert_allclose(pad.rotation, toe.rotation, atol=1e-12)


def test_the_toe_joint_is_a_passive_spring_and_damper(toes) -> None:
    state = crocoddyl.StateMultibody(toes)
    actuation = PassiveToesActuation(state)
    data = actuation.createData()
    rng = np.random.default_rng(1)
    x = np.concatenate([pin.randomConfiguration(toes), rng.normal(size=toes.nv)])
    u = rng.normal(size=actuation.nu)
    actuation.calc(data, x, u)
    toe_v = [toes.idx_vs[toes.getJointId(mtp_joint(side))] for side in ("right", "left")]
    toe_q = [toes.idx_qs[toes.getJointId(mtp_joint(side))] for side in ("right", "left")]
    expected = -MTP_STIFFNESS_NM_PER_RAD * x[toe_q] - MTP_DAMPING_NM_S_PER_RAD * x[toes.nq + np.array(toe_v)]
    np.testing.assert_allclose(data.tau[toe_v], expected, rtol=1e-12)
    others = [i for i in range(6, toes.nv) if i not in toe_v]
    np.testing.assert_allclose(data.tau[others], u[np.array(others) - 6])
    np.testing.assert_array_equal(data.tau[:6], 0.0)
    # A toe's control entry drives nothing: the joint is passive.
    pushed = u.copy()
    pushed[np.array(toe_v) - 6] += 100.0
    tau = data.tau.copy()
    actuation.calc(data, x, pushed)
    np.testing.assert_array_equal(data.tau, tau)
    # The derivatives are the finite differences of calc.
    actuation.calcDiff(data, x, u)
    dx = np.zeros(state.ndx)
    numeric = np.zeros((toes.nv, state.ndx))
    for i in range(state.ndx):
        dx[:] = 0.0
        dx[i] = 1e-7
        actuation.calc(data, state.integrate(x, dx), u)
        hi = data.tau.copy()
        actuation.calc(data, state.integrate(x, -dx), u)
        numeric[:, i] = (hi - data.tau) / 2e-7
    actuation.calcDiff(data, x, u)
    np.testing.assert_allclose(data.dtau_dx, numeric, atol=1e-6)


def test_a_state_lifts_with_the_toes_at_rest(s02, toes) -> None:
    model, plan = s02
    lifted = lift_state(toes, plan.x0)
    for side in ("right", "left"):
        j = toes.getJointId(mtp_joint(side))
        assert lifted[toes.idx_qs[j]] == 0.0 and lifted[toes.nq + toes.idx_vs[j]] == 0.0
    for j in range(1, model.njoints):
        k = toes.getJointId(model.names[j])
        np.testing.assert_array_equal(lifted[toes.nq + toes.idx_vs[k]: toes.nq + toes.idx_vs[k] + toes.nvs[k]],
                                      plan.x0[model.nq + model.idx_vs[j]: model.nq + model.idx_vs[j] + model.nvs[j]])


@pytest.fixture(scope="module")
def heel_off_piece(s02, toes):
    """s02's first three phases on the toes model, the last on the stance foot's toes (6D, the paper's plan)."""
    model, plan = s02
    piece = lift_plan(toes, with_contacts(plan, "paper").first(3))
    problem = gait_problem(toes, piece, load_weights("paper"), pin.computeTotalMass(toes))
    return problem, GaitSolver(problem, max_iterations=600).solve()


def test_on_its_toes_the_heel_rises_and_the_toes_hold(heel_off_piece) -> None:
    problem, solution = heel_off_piece
    assert solution.converged, solution.reason
    assert solution.dynamics_gap_max < 1e-6
    (point, kind), = problem.plan.phases[-1].contacts.items()
    assert kind == "6D" and point.endswith("_toe")
    side = point.split("_")[0]
    knots = np.flatnonzero((solution.phase_index == 2) & solution.mask("running"))
    force = solution.forces_n[point][knots]
    assert np.all(force[:, 2] > 0.0), force[:, 2].min()
    assert np.all(np.hypot(force[:, 0], force[:, 1]) <= MU * force[:, 2] + 1e-6)
    motion = [m for m in solution.contact_motion(problem.model) if m["phase"] == 2]
    assert max(m["slide_m"] for m in motion) < 0.006 and max(m["rotation_rad"] for m in motion) < np.radians(1.0)
    # The foot turns about the metatarsal heads: the heel rises, the toes bend up, the heads stay down.
    paths = solution.point_paths_m(problem.model)
    flat = solution.phase_index == 1
    heel, metatarsal = paths[f"{side}_heel"][:, 2], paths[f"{side}_toe"][:, 2]
    assert heel[-1] > np.median(heel[flat]) + 0.02
    assert abs(metatarsal[-1] - np.median(metatarsal[flat])) < 0.01
    angle = solution.xs[:, problem.model.idx_qs[problem.model.getJointId(mtp_joint(side))]]
    assert angle[-1] > np.radians(10.0) and abs(np.median(angle[flat])) < np.radians(2.0)


def test_an_unknown_model_on_the_command_line_exits_2() -> None:
    result = subprocess.run([sys.executable, "-m", "ioc", "simulate", "--subject", "s02", "--model", "toes"],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert "human-toes" in result.stderr


def test_casadi_reads_the_toes_as_crocoddyl_does(heel_off_piece) -> None:
    from forward.casadi.problem import CasadiGaitProblem

    problem, solution = heel_off_piece
    at = CasadiGaitProblem(problem, "soft").evaluate(solution)
    for term, value in solution.cost_terms.items():
        assert at.solution.cost_terms[term] == pytest.approx(value, rel=1e-7, abs=1e-10), term
    # FDDP's states, controls and forces close the NLP's dynamics: the same spring, damper and rotor inertia.
    assert at.constraint_violation_max < 1e-6
