"""`ioc report`: Table I over a cohort, simulated vs reference ROM with the paper's statistics."""

from __future__ import annotations

import numpy as np
import pandas as pd

from forward.angles import TABLE_I
from forward.model_variants import DEFAULT_MODEL
from forward.phase_plan import DEFAULT_CONTACTS
from forward.weights import CostWeights

# What makes a simulated gait physical and comparable with its person: check -> (column, test).
CHECKS = {
    "dynamics gaps < 1e-6": ("dynamics_gap_max", lambda x: x < 1e-6),
    "normal forces >= -1 N": ("min_normal_force_n", lambda x: x >= -1.0),
    "cone violated by < 1 N": ("max_friction_cone_violation_n", lambda x: x < 1.0),
    "feet >= -5 mm": ("min_swing_clearance_m", lambda x: x >= -0.005),
    "CoM within 3 cm at phase ends": ("com_error_max_m", lambda x: x <= 0.03),
    "stride within 10 %": ("stride_error", lambda x: x <= 0.10),
    "torques < 4 N m/kg": ("max_abs_torque_nm_per_kg", lambda x: x < 4.0),
    "contacts slide < 5 mm": ("max_contact_slide_mm", lambda x: x < 5.0),
    "6D contacts turn < 2 deg": ("max_contact_rotation_deg", lambda x: x < 2.0),
    "velocities within limits": ("max_velocity_limit_ratio", lambda x: x <= 1.0),
    "torques within limits": ("max_torque_limit_ratio", lambda x: x <= 1.0),
    "no one-knot jump >= 10 deg": ("max_angle_jump_deg", lambda x: x < 10.0),
    "pelvis/trunk ROM within 10 deg": ("pelvis_trunk_rom_diff_deg", lambda x: x <= 10.0),
}


STANCE_COLUMNS = ("heel_off_error_pct", "stance_knee_min_diff_deg", "toe_off_ankle_diff_deg")


def _simulate_one(subject_id: str, trial: str, weights: dict, dt_s: float, max_iterations: int,
                  contacts: str = DEFAULT_CONTACTS, model_name: str = DEFAULT_MODEL) -> dict:
    """One subject's report, its curves and phases (runs in a worker process, one thread)."""
    from ioc.simulation.evaluation import CURVE_ANGLES, reference_angles, simulated_angles
    from ioc.simulation.simulate import simulate

    sim, solution = simulate(subject_id, trial, CostWeights(**weights), dt_s, max_iterations, nthreads=1,
                             contacts=contacts, model_name=model_name)
    report = sim.report(solution)
    sim_a, ref_a = simulated_angles(solution, sim.model), reference_angles(sim.reference)
    report["curves"] = {n: {"sim": sim_a[n].tolist(), "ref": ref_a[n].tolist()} for n in CURVE_ANGLES}
    report["phases"] = sim.plan.phase_spans_pct()
    report["subject"] = subject_id
    return report


def run_cohort(subject_ids: list[str], trial: str, weights: CostWeights, dt_s: float = 0.01,
               max_iterations: int = 1000, workers: int = 2, scheduler: str | None = None,
               contacts: str = DEFAULT_CONTACTS, model_name: str = DEFAULT_MODEL) -> list[dict]:
    """Simulate every subject (a named contact plan and model) as a Dask task (a local cluster of `workers`, or `scheduler`'s), in subject order."""
    from ioc.study.parallel import map_subjects

    return map_subjects(_simulate_one, subject_ids, workers, scheduler, trial=trial, weights=weights.as_dict(),
                        dt_s=dt_s, max_iterations=max_iterations, contacts=contacts,
                        model_name=model_name)


def subject_row(report: dict) -> dict:
    """One subject's line of the cohort: convergence and every physical check, flat and in SI units."""
    row = {k: report[k] for k in ("subject", "converged", "reason", "iterations", "solve_time_s", "dynamics_gap_max",
                                  "rmse_deg", "mean_abs_rom_diff_deg", "pelvis_trunk_rom_diff_deg")}
    row["com_error_max_m"] = report["com_error_m"]["max"]
    row.update({k: report[k] for k in ("min_normal_force_n", "max_friction_cone_violation_n",
                                       "min_swing_clearance_m", "max_abs_torque_nm_per_kg", "max_contact_slide_mm",
                                       "max_contact_floor_slide_mm", "max_contact_rotation_deg", "max_velocity_limit_ratio",
                                       "max_torque_limit_ratio", "max_angle_jump_deg")})
    # The stance foot's roll-over against the person's (ioc.simulation.stance).
    row.update({k: report[k] for k in STANCE_COLUMNS})
    row["stride_sim_m"], row["stride_ref_m"] = report["stride_length_m"]["sim"], report["stride_length_m"]["ref"]
    row["stride_error"] = abs(row["stride_sim_m"] - row["stride_ref_m"]) / row["stride_ref_m"]
    row["checks_failed"] = "; ".join(failed_checks(row))
    return row


def failed_checks(row: dict) -> list[str]:
    """The CHECKS a subject's row fails (convergence is its own column)."""
    return [name for name, (column, passes) in CHECKS.items() if not passes(row[column])]


def table_i_metrics(table: pd.DataFrame) -> dict[str, float]:
    """Both summaries of Table I: the paper's (|mean sim - mean ref| per rotation) and the per-subject one.

    The paper's "Difference" compares the cohort's mean ROMs, so errors of opposite sign between
    subjects cancel; the mean over subjects of |sim - ref| never comes out smaller.
    """
    return {"table_i_difference_deg": float(np.mean(np.abs(table["diff_mean_deg"]))),
            "mean_abs_rom_diff_deg": float(table["abs_diff_mean_deg"].mean())}


def table_i(reports: list[dict]) -> pd.DataFrame:
    """Table I: ROM mean and SD, simulated and reference, the difference and the paper's tests."""
    from scipy import stats

    rows = []
    for name in TABLE_I:
        sim = np.array([r["rom_sim_deg"][name] for r in reports])
        ref = np.array([r["rom_ref_deg"][name] for r in reports])
        diff = sim - ref
        enough = len(reports) >= 3
        rows.append({
            "rotation": name,
            "sim_mean_deg": sim.mean(), "sim_sd_deg": sim.std(ddof=1) if len(sim) > 1 else np.nan,
            "ref_mean_deg": ref.mean(), "ref_sd_deg": ref.std(ddof=1) if len(ref) > 1 else np.nan,
            "diff_mean_deg": diff.mean(), "abs_diff_mean_deg": np.abs(diff).mean(),
            "t_test_p": float(stats.ttest_rel(sim, ref).pvalue) if enough else np.nan,
            "shapiro_p": float(stats.shapiro(diff).pvalue) if enough else np.nan,
        })
    return pd.DataFrame(rows)
