"""The contact plans: the rolling foot's forefoot pivot holds and lets the heel rise; the paper's plan is kept exactly."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from forward.gait_problem import interpolated_guess
from forward.gait_solver import GaitSolver
from forward.phase_plan import CONTACT_PLANS, phase_contacts, with_contacts
from ioc.assets import load_weights
from ioc.simulation.simulate import build_simulation, gait_problem

MU = 0.8
# s02's problem at the paper's weights and plan, its cost at the interpolated guess and quasi-static
# controls, as main d47634d built it (before the contact plans existed).
PAPER_PLAN_GUESS_COST = 3511620.8338380316


def test_the_plans_differ_only_where_the_stance_foot_rolls(s02) -> None:
    _, plan = s02
    paper, rolling = with_contacts(plan, "paper"), with_contacts(plan, "rolling")
    for a, b in zip(paper.phases, rolling.phases):
        if a.kind == "landing_heel":
            stance = "left" if a.swing_side == "right" else "right"
            assert a.contacts == {f"{stance}_toe": "6D"} and b.contacts == {f"{stance}_toe": "3D"}
        else:
            assert a.contacts == b.contacts
        assert (a.knots, a.name) == (b.knots, b.name)
        np.testing.assert_array_equal(a.q_end, b.q_end)


def test_the_reference_records_the_papers_contacts() -> None:
    from ioc.mocap.pipeline import build_reference

    for phase in build_reference("s02", "normal").phases:
        kind, suffix = phase["name"].rsplit("_", 1)
        assert phase["contacts"] == phase_contacts("paper", kind, {"LF": "left", "RF": "right"}[suffix])


def test_an_unknown_plan_is_refused_with_the_choices() -> None:
    with pytest.raises(ValueError, match="paper, rolling, rolling-tip"):
        phase_contacts("flat", "flexing", "left")
    assert set(CONTACT_PLANS) == {"paper", "rolling", "rolling-tip"}


def test_the_papers_plan_reproduces_its_cost() -> None:
    sim = build_simulation("s02", "normal", load_weights("paper"), contacts="paper")
    shooting = sim.problem.problem
    xs = interpolated_guess(sim.problem.model, sim.plan, shooting)
    assert shooting.calc(xs, list(shooting.quasiStatic(xs[:-1]))) == pytest.approx(PAPER_PLAN_GUESS_COST, rel=1e-8)


@pytest.fixture(scope="module")
def forefoot_piece(s02):
    """s02's first three phases on the rolling plan: the last rests on the stance forefoot point alone."""
    model, plan = s02
    piece = with_contacts(plan, "rolling").first(3)
    problem = gait_problem(model, piece, load_weights("paper"), pin.computeTotalMass(model))
    return problem, GaitSolver(problem, max_iterations=600).solve()


def test_the_forefoot_point_holds_pushes_and_stays_in_its_pyramid(s02, forefoot_piece) -> None:
    problem, solution = forefoot_piece
    assert solution.converged, solution.reason
    assert solution.dynamics_gap_max < 1e-6
    phase = problem.plan.phases[-1]
    (point, kind), = phase.contacts.items()
    assert kind == "3D" and point.endswith("_toe")
    knots = np.flatnonzero((solution.phase_index == 2) & solution.mask("running"))
    force = solution.forces_n[point][knots]
    assert np.all(force[:, 2] >= 0.0), force[:, 2].min()
    assert np.all(np.hypot(force[:, 0], force[:, 1]) <= MU * force[:, 2] + 1e-6)
    # Held by velocity damping only: it drifts no more than a pivoting toe does on the full cycle.
    motion = [m for m in solution.contact_motion(s02[0]) if m["phase"] == 2]
    assert max(m["slide_m"] for m in motion) < 0.006, motion


def test_the_heel_rises_over_the_forefoot(s02, forefoot_piece) -> None:
    problem, solution = forefoot_piece
    stance = "right" if problem.plan.phases[-1].swing_side == "left" else "left"
    heel = solution.point_paths_m(s02[0])[f"{stance}_heel"][:, 2]
    flat = heel[solution.phase_index == 1]
    assert heel[-1] > np.median(flat) + 0.01, (heel[-1], np.median(flat))


@pytest.mark.slow
def test_on_a_full_cycle_the_rolling_heel_rises_on_time_and_the_papers_late() -> None:
    reports = {}
    for contacts in ("rolling", "rolling-tip", "paper"):
        sim = build_simulation("s02", "normal", load_weights("paper"), contacts=contacts)
        solution = sim.solve()
        assert solution.converged, (contacts, solution.reason)
        reports[contacts] = sim.report(solution)
    cycle = sim.reference.cycle
    for side, plan in itertools.product(("right", "left"), ("rolling", "rolling-tip")):
        rolling, paper = reports[plan]["stance"][side], reports["paper"]["stance"][side]
        # It rises while the foot rests on its forefoot point alone (the other foot swinging).
        swing = {"right": "LF", "left": "RF"}[side]
        forefoot = next(p for p in sim.reference.phases if p["name"] == f"landing_heel_{swing}")
        start, end = (100 * (forefoot[k] - cycle["start_s"]) / (cycle["end_s"] - cycle["start_s"])
                      for k in ("start_s", "end_s"))
        assert start <= rolling["heel_off_sim_pct"] <= end, (side, plan, rolling, start, end)
        # The paper's flat foot rises only as the other heel lands; the rolling one over its forefoot.
        assert abs(rolling["heel_off_error_pct"]) < abs(paper["heel_off_error_pct"]), (side, plan)
        assert abs(rolling["heel_off_error_pct"]) < 8.0, (side, plan, rolling)
        assert reports[plan]["rmse_deg"] < reports["paper"]["rmse_deg"], plan
    for side in ("right", "left"):
        # Rolling onto the toe tip, the foot leaves the floor as steep as the person's (s02: 12.8 deg too
        # plantarflexed on its metatarsal heads, 1.3 on its tip).
        tip, metatarsals = (abs(reports[p]["stance"][side]["toe_off_ankle_diff_deg"]) for p in ("rolling-tip", "rolling"))
        assert tip < 8.0 and tip < metatarsals - 5.0, (side, tip, metatarsals)


def test_ioc_reference_prints_the_contact_plan() -> None:
    out = subprocess.run([sys.executable, "-m", "ioc", "reference", "--subject", "s02"], capture_output=True,
                         text=True, timeout=300, check=True).stdout
    assert "contact plan rolling-tip" in out
    landing = next(line for line in out.splitlines() if "landing_heel_LF" in line)
    assert "right_toe 3D" in landing
    paper = subprocess.run([sys.executable, "-m", "ioc", "reference", "--subject", "s02", "--contacts", "paper"],
                           capture_output=True, text=True, timeout=300, check=True).stdout
    assert "right_toe 6D" in next(line for line in paper.splitlines() if "landing_heel_LF" in line)


def test_an_unknown_contact_plan_on_the_command_line_exits_2() -> None:
    result = subprocess.run([sys.executable, "-m", "ioc", "simulate", "--subject", "s02", "--contacts", "flat"],
                            capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 2
    assert "paper" in result.stderr and "rolling" in result.stderr
