"""A gait to explain with the forward problem's costs: states and torques on the problem's knots.

The inverse problems never see a c3d: they see a `Demonstration`, the built forward problem of a
subject's trial together with a trajectory on its knots (the MoCap reference resampled there, or
a forward solution for the synthetic check) and the angles the bilevel loss compares with. It
holds no solver: each estimator builds its own on the problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from forward.toes import has_toes, lift_configuration, lift_tangent
from ioc.errors import IocError

if TYPE_CHECKING:
    from forward.gait_problem import GaitProblem
    from forward.solution import Solution
    from ioc.mocap.reference import Reference
    from ioc.simulation.simulate import Simulation


class DemonstrationError(IocError):
    """A trajectory that does not fit the forward problem it is meant to explain."""


@dataclass
class Demonstration:
    """States (and torques) on every knot of a built forward problem, plus the angles to match."""

    problem: GaitProblem
    xs: list[np.ndarray]  # one per knot, terminal included; xs[0] is the problem's initial state
    us: list[np.ndarray]  # one per non-terminal knot (empty for impulse knots)
    angles_deg: dict[str, np.ndarray]  # on the 0..100 % cycle axis of ioc.simulation.evaluation
    label: str

    def __post_init__(self) -> None:
        shooting = self.problem.problem
        if len(self.xs) != shooting.T + 1 or len(self.us) != shooting.T:
            raise DemonstrationError(
                f"{self.label}: {len(self.xs)} states and {len(self.us)} controls for a problem of "
                f"{shooting.T} knots; the trajectory must come from the same phase plan")
        for k, (u, model) in enumerate(zip(self.us, shooting.runningModels)):
            if len(u) != model.nu:
                raise DemonstrationError(f"{self.label}: knot {k} has {len(u)} controls, its model {model.nu}")


def knot_times_s(simulation: Simulation) -> np.ndarray:
    """The reference time of every knot: each phase's knots spread evenly over its MoCap duration.

    Phase durations are rounded to whole knots, so the knot grid and the reference clock agree
    at every phase boundary rather than drifting apart over the cycle.
    """
    phases, plan = simulation.reference.phases, simulation.plan
    times = np.empty(len(simulation.problem.knots))
    seen: dict[int, int] = {}
    for i, knot in enumerate(simulation.problem.knots):
        start, end = phases[knot.phase]["start_s"], phases[knot.phase]["end_s"]
        if knot.kind == "running":
            j = seen[knot.phase] = seen.get(knot.phase, -1) + 1
            times[i] = start + (end - start) * j / plan.phases[knot.phase].knots
        else:  # an impulse opens its phase; the terminal knot closes the last one
            times[i] = start if knot.kind == "impulse" else end
    return times


def _state_at(model: pin.Model, reference: Reference, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The reference state (q, v) and joint torques at a time between frames (interpolated), on `model`.

    On a model with toes the IK's states and torques are lifted, the toes at rest (forward.toes).
    """
    f = (t_s - reference.time_s[0]) * reference.rate_hz
    i = int(np.clip(np.floor(f), 0, len(reference.time_s) - 2))
    alpha = float(np.clip(f - i, 0.0, 1.0))
    q, v, tau = reference.q[i: i + 2], reference.v[i: i + 2], reference.tau[i: i + 2]
    if has_toes(model):
        q, v, tau = lift_configuration(model, q), lift_tangent(model, v), lift_tangent(model, tau)
    q = pin.interpolate(model, q[0], q[1], alpha)
    return np.concatenate([q, (1 - alpha) * v[0] + alpha * v[1]]), (1 - alpha) * tau[0, 6:] + alpha * tau[1, 6:]


def from_reference(simulation: Simulation) -> Demonstration:
    """The subject's MoCap reference (IK states, inverse-dynamics torques) on the problem's knots."""
    from ioc.simulation.evaluation import reference_angles

    reference, model = simulation.reference, simulation.model
    xs, us = [], []
    for knot, t in zip(simulation.problem.knots, knot_times_s(simulation)):
        x, tau = _state_at(model, reference, t)
        xs.append(x)
        if knot.kind != "terminal":
            us.append(tau if knot.kind == "running" else np.zeros(0))
    xs[0] = np.asarray(simulation.plan.x0, dtype=float)
    label = f"{reference.subject} {reference.trial} MoCap reference"
    return Demonstration(simulation.problem, xs, us, reference_angles(reference), label)


def from_solution(simulation: Simulation, solution: Solution, label: str) -> Demonstration:
    """A forward solution of the same problem as the gait to explain (the synthetic check)."""
    from ioc.simulation.evaluation import simulated_angles

    xs, us = solution.trajectory()
    return Demonstration(simulation.problem, xs, us, simulated_angles(solution, simulation.model), label)


def angle_residuals(solution: Solution, demonstration: Demonstration) -> np.ndarray:
    """Simulated minus demonstrated Table I angles (degrees) over the cycle, scaled so their norm is the RMSE."""
    from ioc.simulation.evaluation import angle_residuals_deg, simulated_angles

    return angle_residuals_deg(simulated_angles(solution, demonstration.problem.model), demonstration.angles_deg)


def gait_loss(solution: Solution, demonstration: Demonstration) -> float:
    """The loss of a forward solution (bilevel, single-level): its Table I angle RMSE (deg) against the demonstration."""
    return float(np.linalg.norm(angle_residuals(solution, demonstration)))
