"""A simulated gait against its human reference: Table I's ROM, angle RMSE, CoM and stride."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from forward.angles import PELVIS_ANGLES, TABLE_I
from forward.limits import JointLimits
from forward.phase_plan import PhasePlan
from forward.solution import Solution
from forward.toes import toe_torques_nm
from ioc.mocap.reference import Reference
from ioc.simulation.stance import stance_metrics

CYCLE_SAMPLES = 101  # 0, 1, ..., 100 % of the cycle
TRUNK_ANGLES = ("lumbar_flexion", "lumbar_bending", "thorax_flexion", "thorax_bending", "thorax_rotation")
# The ROMs reported: Table I's, and the pelvis and trunk that carry them.
ROM_ANGLES = TABLE_I + PELVIS_ANGLES + TRUNK_ANGLES
# The curves a gait's figures and summaries carry: the pelvis's, then Table I's.
CURVE_ANGLES = PELVIS_ANGLES + TABLE_I


def cycle_percent(n: int = CYCLE_SAMPLES) -> np.ndarray:
    """The common gait-cycle axis in percent."""
    return np.linspace(0.0, 100.0, n)


def simulated_angles(solution: Solution, model: pin.Model) -> dict[str, np.ndarray]:
    """Each named angle of the simulation on the cycle axis (impulse knots dropped)."""
    keep = solution.mask("running", "terminal")
    pct = solution.cycle_percent()[keep]
    return {n: np.interp(cycle_percent(), pct, a[keep]) for n, a in solution.angles_deg(model).items()}


def reference_angles(reference: Reference) -> dict[str, np.ndarray]:
    """Each named angle of the reference's cycle on the cycle axis."""
    idx, pct = reference.cycle_frames()
    return {n: np.interp(cycle_percent(), pct, a[idx]) for n, a in reference.angles_deg.items()}


def rom_deg(angles: dict[str, np.ndarray]) -> dict[str, float]:
    """Range of motion (max - min) of Table I's rotations, the pelvis's and the trunk's."""
    return {n: float(np.ptp(angles[n])) for n in ROM_ANGLES}


def max_angle_jump_deg(solution: Solution, model: pin.Model) -> float:
    """The largest change of any Table I angle from one knot to the next (a max-min ROM needs a smooth gait)."""
    keep = solution.mask("running", "terminal")
    angles = solution.angles_deg(model)
    return float(max(np.max(np.abs(np.diff(angles[n][keep]))) for n in TABLE_I))


def limit_ratios(solution: Solution, limits: JointLimits) -> dict[str, float]:
    """The largest |velocity| / limit and |torque| / limit over the knots and joints (the paper's (4b), (4c))."""
    v = solution.xs[:, solution.nq + 6:]
    run = solution.mask("running")
    velocity, torque = limits.ratios(v, solution.us[run])
    return {"max_velocity_limit_ratio": float(np.max(velocity)), "max_torque_limit_ratio": float(np.max(torque))}


def contact_checks(solution: Solution, model: pin.Model) -> dict:
    """How far the contacts move within their phases: the largest slide (mm; in all, along the floor) and 6D-frame rotation (deg)."""
    motion = solution.contact_motion(model)
    return {"max_contact_slide_mm": 1e3 * max(m["slide_m"] for m in motion),
            "max_contact_floor_slide_mm": 1e3 * max(m["floor_slide_m"] for m in motion),
            "max_contact_rotation_deg": float(np.degrees(max(m["rotation_rad"] for m in motion))),
            "contact_motion": motion}


def angle_residuals_deg(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> np.ndarray:
    """a - b over the cycle and Table I's 12 rotations, scaled so that their norm is `rmse_deg`."""
    r = np.concatenate([a[n] - b[n] for n in TABLE_I])
    return r / np.sqrt(r.size)


def rmse_deg(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    """RMS difference over the cycle and Table I's 12 rotations."""
    return float(np.linalg.norm(angle_residuals_deg(a, b)))


def phase_end_com_errors_m(solution: Solution, model: pin.Model, plan: PhasePlan) -> list[float]:
    """Distance of the simulated CoM to each phase's target CoM at the phase's end."""
    data = model.createData()
    q = solution.q()
    errors = []
    for i, phase in enumerate(plan.phases):
        after = np.flatnonzero(solution.phase_index > i)
        # The end of a phase is the first knot of the next (its impulse knot, if any: same q).
        k = int(after[0]) if after.size else len(q) - 1
        errors.append(float(np.linalg.norm(pin.centerOfMass(model, data, q[k]) - phase.com_m)))
    return errors


def stride_lengths_m(solution: Solution, model: pin.Model, reference: Reference) -> dict[str, float]:
    """Forward travel of the first foot's heel over the cycle, simulated and in the reference."""
    heel = f"{reference.cycle['first_side']}_heel"
    sim = solution.point_paths_m(model)[heel]
    idx, _ = reference.cycle_frames()
    ref = reference.contact_points_m[heel]
    return {"sim": float(sim[-1, 0] - sim[0, 0]), "ref": float(ref[idx[-1], 0] - ref[idx[0], 0])}


def evaluate(solution: Solution, reference: Reference, model: pin.Model, plan: PhasePlan,
             mu: float, limits: JointLimits) -> dict:
    """Every number `ioc simulate` reports about a solution, as plain JSON-able data."""
    sim, ref = simulated_angles(solution, model), reference_angles(reference)
    rom_sim, rom_ref = rom_deg(sim), rom_deg(ref)
    com = phase_end_com_errors_m(solution, model, plan)
    carriers = PELVIS_ANGLES + TRUNK_ANGLES
    return {
        "converged": solution.converged,
        "reason": solution.reason,
        "iterations": solution.iterations,
        "solve_time_s": solution.solve_time_s,
        "cached_at": solution.cached_at,
        "stop": solution.stop,
        "dynamics_gap_max": solution.dynamics_gap_max,
        "rom_sim_deg": rom_sim,
        "rom_ref_deg": rom_ref,
        "rom_diff_deg": {n: rom_sim[n] - rom_ref[n] for n in ROM_ANGLES},
        "mean_abs_rom_diff_deg": float(np.mean([abs(rom_sim[n] - rom_ref[n]) for n in TABLE_I])),
        "pelvis_trunk_rom_diff_deg": float(max(abs(rom_sim[n] - rom_ref[n]) for n in carriers)),
        "rmse_deg": rmse_deg(sim, ref),
        "max_angle_jump_deg": max_angle_jump_deg(solution, model),
        **solution.physics(model, mu),
        **limit_ratios(solution, limits),
        **contact_checks(solution, model),
        "com_error_m": {"max": max(com), "per_phase": com},
        "stride_length_m": stride_lengths_m(solution, model, reference),
        **stance_metrics(solution, reference, model, plan, sim, ref, cycle_percent()),
        "toes": toe_joint_report(solution, model),
        "cost_terms": solution.cost_terms,
    }


def toe_joint_report(solution: Solution, model: pin.Model) -> dict[str, dict[str, float]]:
    """Per toe joint (none on the human model): its range (deg, toes up positive) and largest passive torque (N m)."""
    xs = solution.xs[solution.mask("running", "terminal")]
    out = {}
    for j, torque in toe_torques_nm(model, xs).items():
        q = xs[:, model.idx_qs[j]]
        out[model.names[j].split("_")[0]] = {
            "min_angle_deg": float(np.degrees(q.min())), "max_angle_deg": float(np.degrees(q.max())),
            "max_abs_passive_torque_nm": float(np.max(np.abs(torque)))}
    return out
