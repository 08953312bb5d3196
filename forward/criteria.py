"""The library of candidate criteria beyond the paper's six: what each measures, where, and its scale.

Each criterion is declared once here as `CostItem`s of `forward.cost_spec`'s kinds, which both
backends read (Crocoddyl in `forward.costs`, CasADi in `forward.casadi.knot`). A criterion joins a
problem only when its weights' basis names it (`CostWeights.library`), so the paper's basis builds
the paper's OCP item for item. Running-knot values are integrated over dt like the paper's terms.

Every item carries its criterion's `scale` as its multiplier: the factor that makes the criterion's
value on the paper's gait (s02's normal trial at the paper's weights, rolling-tip, 10 ms knots)
equal to the median of the paper's six weighted costs on that gait (4.89), so that a weight of 1 on
any criterion weighs as much as a typical paper term (`library_values` measures them; rounded to
two digits).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from forward.cost_spec import CostItem, PhaseSpec
from forward.weights import LIBRARY_NAMES

# The power criterion's smoothing: sqrt(eps^2 + p^2) is |p| to within eps where |p| >> eps.
POWER_SMOOTHING_W = 1.0
HEAD_FRAME = "middle_head"


@dataclass(frozen=True)
class Criterion:
    """A candidate criterion: its definition, unit (of its value over a cycle), scale and source."""

    name: str
    definition: str
    unit: str
    scale: float
    source: str


LIBRARY = (
    Criterion("joint_acceleration", "0.5 Σ_j q̈_j² over the joints (not the pelvis), integrated over the cycle",
              "rad² s⁻³", 1.0e-4, "joint-acceleration smoothness: Falisse et al. 2019 (PredSim); Veerkamp et al. 2021"),
    Criterion("effort_strength", "0.5 Σ_j (τ_j / τmax_j)², τmax_j the joint's admissible torque (models/joint_limits.csv)",
              "s", 15.0, "effort normalised by strength, a muscle-effort proxy: Ackermann & van den Bogert 2010"),
    Criterion("mechanical_power", "Σ_j √(ε² + (τ_j q̇_j)²), ε = 1 W: smooth absolute joint power",
              "J", 0.016, "mechanical work as a metabolic proxy: Veerkamp et al. 2021; Umberger 2010"),
    Criterion("head_rotation", "0.5 ‖ω_head‖², the head's angular velocity", "rad² s⁻¹", 60.0,
              "head stabilisation: Menz et al. 2003; Veerkamp et al. 2021"),
    Criterion("angular_momentum", "0.5 ‖L_G‖², the whole body's angular momentum about its CoM", "kg² m⁴ s⁻¹", 0.94,
              "whole-body angular momentum regulation: Herr & Popovic 2008"),
    Criterion("landing_impulse", "0.5 ‖Λ‖² of each landing contact's impulse (heel strike, foot flat)", "N² s²", 0.24,
              "foot-ground impact: the paper's proposal 1 (Sec. VII), Veerkamp et al. 2021"),
    Criterion("knee_strike_extension", "0.5 θ_knee² of the landing leg's knee at its heel strike", "rad²", 41.0,
              "the knee's extension at impact: the paper's proposal 3 (Sec. VII)"),
)
assert tuple(c.name for c in LIBRARY) == LIBRARY_NAMES
CRITERIA = {c.name: c for c in LIBRARY}


def running_items(names: tuple[str, ...], nv: int, effort_nm: np.ndarray) -> list[CostItem]:
    """The library items of a running knot, for the criteria in `names`."""
    items = (CostItem("joint_acceleration", "joint_acceleration", weights=np.r_[np.zeros(6), np.ones(nv - 6)]),
             CostItem("effort_strength", "control", weights=1.0 / np.asarray(effort_nm) ** 2),
             CostItem("mechanical_power", "joint_power", target=POWER_SMOOTHING_W),
             CostItem("head_rotation", "point_velocity", HEAD_FRAME, weights=np.r_[np.zeros(3), np.ones(3)]),
             CostItem("angular_momentum", "angular_momentum"))
    return [_scaled(item) for item in items if item.name in names]


def landing_items(names: tuple[str, ...], before: PhaseSpec, now: PhaseSpec, q_ref: np.ndarray,
                  model: pin.Model) -> list[CostItem]:
    """The library items of the impulse knot between phases `before` and `now` (q_ref: any posture)."""
    landing = tuple(p for p, kind in now.contacts.items()
                    if p not in before.contacts or (kind == "6D" and before.contacts[p] == "3D"))
    items = []
    if "landing_impulse" in names and landing:
        items.append(CostItem("landing_impulse", "landing_impulse", points=landing))
    struck = [p for p in landing if p.endswith("_heel") and p not in before.contacts]
    if "knee_strike_extension" in names and struck:
        knee = model.getJointId(f"{struck[0].split('_')[0]}_knee_Z")
        target = np.array(q_ref, dtype=float)
        target[model.idx_qs[knee]] = 0.0
        weights = np.zeros(2 * model.nv)
        weights[model.idx_vs[knee]] = 1.0
        items.append(CostItem("knee_strike_extension", "posture", target=target, weights=weights))
    return [_scaled(item) for item in items]


def _scaled(item: CostItem) -> CostItem:
    return replace(item, multiplier=CRITERIA[item.name].scale)


def library_values(problem, xs: list[np.ndarray], us: list[np.ndarray]) -> dict[str, float]:
    """Each library criterion's value over a trajectory, before its scale (running knots times dt), on a
    `forward.gait_problem.GaitProblem` built with them."""
    shooting = problem.problem
    shooting.calc(xs, us)
    datas = list(shooting.runningDatas) + [shooting.terminalData]
    values = dict.fromkeys(problem.criteria, 0.0)
    for knot, data in zip(problem.knots, datas):
        costs, dt = problem.knot_cost_data(knot, data)
        for item in knot.costs.multipliers:
            if item in values:
                values[item] += dt * float(costs[item].cost)
    return values

