"""The forward problem's phase plan from a subject's reference: phase durations and end targets."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from forward.contacts import at_rest, flatten_foot
from forward.forefoot import has_toe_tip, toe_tip_on_floor
from forward.limits import JointLimits
from forward.phase_plan import DEFAULT_CONTACTS, FOOT_POINTS, PhasePlan, PhaseSpec, knots_for, with_contacts
from ioc.mocap.reference import Reference
from ioc.assets import joint_limits

DEFAULT_DT_S = 0.01


def plan_from_reference(reference: Reference, dt_s: float = DEFAULT_DT_S,
                        limits: JointLimits | None = None, contacts: str = DEFAULT_CONTACTS,
                        model: pin.Model | None = None) -> PhasePlan:
    """The 8 phases of the reference's cycle on a knot grid of dt_s, with a named contact plan, starting from its first state at rest.

    The targets are the points' placements on `model` (the reference's by default; with a toe
    tip, forward.forefoot, the first state also has a tip in contact laid on the floor).

    `limits` (default: the shipped admissible sets) scale how the first state's velocity is
    brought to rest (forward.contacts.at_rest).

    At a foot flat the foot is laid flat: the phases detect a foot flat when the toe comes within
    2 cm of its stance level, when the reference's foot is still up to ~8 deg toe-up, and the 6D
    contact that starts there would hold the simulated foot so for its whole stance. So the
    foot-flat postures (each landing_toes phase's end, and the initial state) get the ankle angles
    that give the foot the orientation it has lying flat later in that stance (the reference's at
    the end of the next phase), and their targets follow from those postures. Every contact plan
    holds a foot flat over the same phases, so this holds for all of them.
    """
    model = model or reference.model()
    phases = [PhaseSpec(name=p["name"], knots=knots_for(p["end_s"] - p["start_s"], dt_s),
                        contacts=dict(p["contacts"]), com_m=np.asarray(p["com_m"], dtype=float),
                        placements={n: np.asarray(m, dtype=float) for n, m in p["placements"].items()},
                        q_end=np.asarray(p["q_end"], dtype=float)) for p in reference.phases]
    if model is not reference.model():  # the reference's placements are of its own model's points
        phases = [_with_posture(model, p, p.q_end) for p in phases]
    flat = _flat_rotations(phases)
    for i, phase in enumerate(phases):
        side = _lands_flat(phase, phases[(i + 1) % len(phases)])
        if side is not None:
            phases[i] = _with_posture(model, phase, flatten_foot(model, phase.q_end, side, flat[side]))
    x0 = initial_state(reference)
    for side in _flat_sides(phases[0]):
        x0[: model.nq] = flatten_foot(model, x0[: model.nq], side, flat[side])
    limits = limits or joint_limits(model, reference.body_mass_kg)
    plan = with_contacts(PhasePlan(x0=x0, dt_s=dt_s, phases=tuple(phases)), contacts)
    if has_toe_tip(model):
        from forward.gait_problem import contact_levels

        level = contact_levels(plan, toe_tip=True)
        for point, kind in plan.phases[0].contacts.items():
            if point.endswith("_toe"):
                x0[: model.nq] = toe_tip_on_floor(model, x0[: model.nq], point.split("_")[0], level[point])
    return replace(plan, x0=at_rest(model, x0, plan.phases[0].contacts, limits.velocity_rad_s))


def contact_plan(plan: PhasePlan) -> list[dict]:
    """The plan's phases as data: name, knots and contacts (what `ioc simulate` and every report print)."""
    return [{"name": p.name, "knots": p.knots, "contacts": dict(p.contacts)} for p in plan.phases]


def initial_state(reference: Reference) -> np.ndarray:
    """The reference state (q, v) at the frame nearest the cycle's start."""
    t = int(np.argmin(np.abs(reference.time_s - reference.cycle["start_s"])))
    return np.concatenate([reference.q[t], reference.v[t]])


def _flat_sides(phase: PhaseSpec) -> list[str]:
    """The feet a phase holds flat (a 6D contact on the heel point: the sole)."""
    return [p.split("_")[0] for p, kind in phase.contacts.items() if kind == "6D" and p.endswith("_heel")]


def _lands_flat(phase: PhaseSpec, after: PhaseSpec) -> str | None:
    """The foot whose heel contact becomes a flat sole at the end of `phase`, if any."""
    for side in _flat_sides(after):
        if phase.contacts.get(f"{side}_heel") == "3D":
            return side
    return None


def _flat_rotations(phases: list[PhaseSpec]) -> dict[str, np.ndarray]:
    """Each foot's orientation lying flat: the reference's at the end of a phase that holds it flat."""
    out = {}
    for phase in phases:
        for side in _flat_sides(phase):
            out.setdefault(side, phase.placements[f"{side}_heel"][:3, :3].copy())
    return out


def _with_posture(model: pin.Model, phase: PhaseSpec, q: np.ndarray) -> PhaseSpec:
    """The phase with another end posture, and the CoM and point placements that follow from it."""
    data = model.createData()
    com = pin.centerOfMass(model, data, q).copy()
    pin.framesForwardKinematics(model, data, q)
    placements = {p: data.oMf[model.getFrameId(p)].homogeneous.copy() for p in FOOT_POINTS}
    return PhaseSpec(phase.name, phase.knots, phase.contacts, com, placements, q)
