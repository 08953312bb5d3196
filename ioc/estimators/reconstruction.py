"""The MoCap reference projected onto the model's contact dynamics, for the KKT fit.

IK states and inverse-dynamics torques on the knots do not satisfy the forward problem's contact
dynamics (the model is not the person, the plates and the point contacts differ): their
dynamics gaps are large. The KKT conditions of a trajectory the model cannot follow mix that
mismatch into every gradient, so the fit is given the nearest trajectory the model can follow:
the solution of a tracking problem on the same knots, contacts and physical terms (FDDP), whose
tracking error is reported. FDDP starts from a forward solution of the same problem, not from
the reference itself: from the reference's gaps (17-78 in the tangent space on paper9) its line
search found no step on five of the nine subjects and returned the reference unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from forward.weights import COST_NAMES, CostWeights
from ioc.estimators.demonstration import Demonstration

if TYPE_CHECKING:
    from forward.solution import Solution

# Positions (rad, m) weigh 1e4 per knot-second against a torque regulariser of 1e-4 per N²m²s:
# at 1 degree per joint the tracking still outweighs 100 N·m of torque.
TRACKING_WEIGHT = 1e4
TORQUE_REGULARISER = 1e-4


@dataclass
class Reconstruction:
    """The dynamically consistent reference and how far it is from the MoCap one."""

    demonstration: Demonstration
    raw_dynamics_gap: float  # largest gap of the IK/ID reference on the knots
    dynamics_gap: float  # largest gap left in the reconstruction (0 once FDDP has closed them)
    angle_rmse_deg: float  # reconstructed vs MoCap, Table I rotations over the cycle
    converged: bool
    iterations: int
    solve_time_s: float


def reconstruct(raw: Demonstration, start: Solution, max_iterations: int = 200, nthreads: int = 2) -> Reconstruction:
    """Track a MoCap demonstration (`from_reference`) with the model's dynamics, from `start`.

    start: a dynamically feasible trajectory on the same knots (a forward solution of the
    demonstration's problem, e.g. with the paper's weights).
    """
    from forward.gait_problem import GaitProblem
    from forward.gait_solver import GaitSolver
    from ioc.simulation.evaluation import rmse_deg, simulated_angles
    from ioc.estimators.stationarity import dynamics_gap

    built = raw.problem
    gap = dynamics_gap(built, raw.xs, raw.us)
    weights = CostWeights(**{n: (TORQUE_REGULARISER if n == "a5_torque" else 0.0) for n in COST_NAMES})
    problem = GaitProblem(built.model, built.plan, weights, built.physical, built.posture_final_factor,
                          posture=built.posture, limits=built.limits, tracking_xs=raw.xs,
                          tracking_weight=TRACKING_WEIGHT)
    solver = GaitSolver(problem, max_iterations=max_iterations, nthreads=nthreads)
    solver.warm_th_stop = solver.th_stop  # a new problem started from a solution, not a re-weighting
    solution = solver.solve(warm=start)
    xs, us = solution.trajectory()
    label = f"{raw.label}, reconstructed on the model's dynamics"
    demonstration = Demonstration(built, xs, us, raw.angles_deg, label)
    error = rmse_deg(simulated_angles(solution, built.model), raw.angles_deg)
    return Reconstruction(demonstration, gap, solution.dynamics_gap_max, error, solution.converged, solution.iterations, solution.solve_time_s)
