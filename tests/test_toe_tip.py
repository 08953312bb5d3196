"""The rigid foot rolling onto its toe tip (`--contacts rolling-tip`): where the tip is, that it starts on
the floor, and that heel and metatarsal heads rise over it while the toes stay out of the floor."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from forward.forefoot import TOE_TIP_REACH, has_toe_tip, with_toe_tip
from forward.gait_problem import contact_levels
from forward.gait_solver import GaitSolver
from ioc.assets import load_weights
from ioc.simulation.simulate import build_simulation, gait_problem

MU = 0.8


@pytest.fixture(scope="module")
def tip_sim():
    """s02's normal trial on the rolling-tip plan (built, not solved)."""
    return build_simulation("s02", "normal", load_weights("paper"), contacts="rolling-tip", nthreads=1)


def test_the_toe_point_moves_to_the_tip_on_the_same_body(s02) -> None:
    model, _ = s02
    tipped = with_toe_tip(model)
    assert has_toe_tip(tipped) and not has_toe_tip(model)
    for side in ("right", "left"):
        heel, toe, tip, metatarsals = (tipped.frames[tipped.getFrameId(f"{side}_{p}")]
                                       for p in ("heel", "toe", "toe", "metatarsals"))
        old = model.frames[model.getFrameId(f"{side}_toe")]
        assert tip.parentJoint == old.parentJoint == metatarsals.parentJoint
        np.testing.assert_allclose(metatarsals.placement.translation, old.placement.translation)
        expected = heel.placement.translation + TOE_TIP_REACH * (old.placement.translation - heel.placement.translation)
        np.testing.assert_allclose(tip.placement.translation, expected)
    assert pin.computeTotalMass(tipped) == pin.computeTotalMass(model)


def test_the_tip_starts_on_the_floor_where_it_lies_with_its_foot_flat(tip_sim) -> None:
    model, plan = tip_sim.model, tip_sim.plan
    levels = contact_levels(plan, toe_tip=True)
    data = model.createData()
    pin.framesForwardKinematics(model, data, plan.x0[: model.nq])
    toes = [p for p in plan.phases[0].contacts if p.endswith("_toe")]
    assert toes, plan.phases[0].contacts
    for point in toes:
        side = point.split("_")[0]
        flat = [p.placements[point][2, 3] for p in plan.phases if p.contacts.get(f"{side}_heel") == "6D"]
        assert levels[point] == pytest.approx(np.median(flat)) and min(flat) > levels[point] - 0.005
        assert data.oMf[model.getFrameId(point)].translation[2] == pytest.approx(levels[point], abs=1e-6)


def test_the_heel_and_metatarsals_rise_over_the_tip(tip_sim) -> None:
    """s02's first three phases: the last rests on the stance foot's toe tip alone."""
    piece = tip_sim.plan.first(3)
    problem = gait_problem(tip_sim.model, piece, load_weights("paper"), pin.computeTotalMass(tip_sim.model))
    solution = GaitSolver(problem, max_iterations=600, nthreads=1).solve()
    assert solution.converged, solution.reason
    assert solution.dynamics_gap_max < 1e-6
    (point, kind), = piece.phases[-1].contacts.items()
    assert kind == "3D" and point.endswith("_toe")
    side = point.split("_")[0]
    knots = np.flatnonzero((solution.phase_index == 2) & solution.mask("running"))
    force = solution.forces_n[point][knots]
    assert np.all(force[:, 2] >= 0.0), force[:, 2].min()
    assert np.all(np.hypot(force[:, 0], force[:, 1]) <= MU * force[:, 2] + 1e-6)
    level = contact_levels(piece, toe_tip=True)[point]
    model, data = problem.model, problem.model.createData()
    names = (f"{side}_heel", f"{side}_metatarsals", point)
    heights = {name: np.zeros(len(knots)) for name in names}
    for i, q in enumerate(solution.q()[knots]):
        pin.framesForwardKinematics(model, data, q)
        for name in names:
            heights[name][i] = data.oMf[model.getFrameId(name)].translation[2]
    assert heights[f"{side}_heel"][-1] > level + 0.01
    assert heights[f"{side}_metatarsals"][-1] > heights[point][-1] + 0.005  # the toes are out of the floor
    assert np.all(heights[point] > level - 0.006)  # the tip holds: it sinks no more than the contacts drift


def test_the_toes_model_refuses_the_tip_plan() -> None:
    result = subprocess.run([sys.executable, "-m", "ioc", "simulate", "--subject", "s02", "--model", "human-toes",
                             "--contacts", "rolling-tip"], capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2, result.stderr
    assert "rigid foot" in result.stderr and "--model human" in result.stderr
