"""Tables and figures of a simulated gait against its reference (the paper's Fig. 3-12 and more)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from forward.angles import angle_names, joint_angle_map, moment_names
from forward.solution import Solution
from ioc.storage.atomic import write_directory
from ioc.simulation.evaluation import ROM_ANGLES, cycle_percent, reference_angles, simulated_angles
from ioc.outputs.reference import FLOAT_FORMAT, SAGITTAL, SIDES, G, shade_spans

SIM_COLOUR, REF_COLOUR = "#1f6fb4", "0.25"


def write_simulation_outputs(sim, solution: Solution, report: dict, out_dir: Path) -> list[Path]:
    """trajectory.csv, torques.csv, grf.csv, table_i.csv, the figures and the 3D view (gait.html); all files or none."""
    from ioc.outputs.viewer import write_gait_view

    def fill(staging: Path) -> None:
        for name, table in simulation_tables(sim, solution, report).items():
            table.to_csv(staging / name, index=False, float_format=FLOAT_FORMAT)
        _figures(sim, solution, staging)
        write_gait_view(staging / "gait.html", sim.reference, sim.model, solution,
                        f"{report['subject']} {report['trial']}: reference and simulated ({report['weights_name']} weights)")

    return write_directory(out_dir, fill)


def simulation_tables(sim, solution: Solution, report: dict) -> dict[str, pd.DataFrame]:
    """The simulation's tables by file name."""
    keep = solution.mask("running", "terminal")
    names = [sim.plan.phases[i].name for i in solution.phase_index]
    angles = solution.angles_deg(sim.model)
    trajectory = pd.DataFrame({"time_s": solution.time_s, "phase": names,
                               **{f"{n}_deg": angles[n] for n in angle_names()}})[keep]
    run = solution.mask("running")
    mass = sim.reference.body_mass_kg
    torques = {"time_s": solution.time_s[run], "phase": np.array(names)[run]}
    for joint, (moment, sign) in moment_names(sim.model).items():
        column = sim.model.idx_vs[sim.model.getJointId(joint)] - 6
        torques[f"{moment}_nm_per_kg"] = sign * solution.us[run, column] / mass
    grf = {"time_s": solution.time_s[run], "phase": np.array(names)[run]}
    for point, force in solution.forces_n.items():
        for axis, c in zip("xyz", force[run].T):
            grf[f"{point}_f{axis}_n"] = c
    table = pd.DataFrame({"angle": list(ROM_ANGLES),
                          "rom_sim_deg": [report["rom_sim_deg"][n] for n in ROM_ANGLES],
                          "rom_ref_deg": [report["rom_ref_deg"][n] for n in ROM_ANGLES],
                          "rom_diff_deg": [report["rom_diff_deg"][n] for n in ROM_ANGLES]})
    return {"trajectory.csv": trajectory, "torques.csv": pd.DataFrame(torques),
            "grf.csv": pd.DataFrame(grf), "table_i.csv": table}


def _shade(ax, sim) -> None:
    """The plan's phases, shaded and numbered, on the cycle axis."""
    times = sim.plan.phase_times_s()
    total = times[-1][1]
    shade_spans(ax, [(100 * a / total, 100 * b / total) for a, b in times])


def _figures(sim, solution: Solution, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    title = f"{sim.reference.subject} {sim.reference.trial}: simulation (FDDP) vs MoCap reference"
    pct = cycle_percent()
    sim_a, ref_a = simulated_angles(solution, sim.model), reference_angles(sim.reference)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    run = solution.mask("running")
    t_run = solution.cycle_percent()[run]
    ref_pct, ref_tau = _reference_torques(sim)
    for c, (label, template) in enumerate(SAGITTAL):
        name = template.format(s="r")
        ax = axes[0, c]
        _shade(ax, sim)
        ax.plot(pct, ref_a[name], color=REF_COLOUR, lw=1.6, ls="--", label="reference")
        ax.plot(pct, sim_a[name], color=SIM_COLOUR, lw=2.0, label="simulation")
        ax.set_title(f"{label}, right", pad=12)
        ax.set_ylabel("angle (deg)")
        joint = joint_angle_map()[name][0]
        column = sim.model.idx_vs[sim.model.getJointId(joint)] - 6
        ax = axes[1, c]
        _shade(ax, sim)
        ax.plot(ref_pct, ref_tau[:, column], color=REF_COLOUR, lw=1.6, ls="--", label="inverse dynamics")
        ax.plot(t_run, solution.us[run, column] / sim.reference.body_mass_kg, color=SIM_COLOUR, lw=2.0,
                label="simulation")
        ax.set_ylabel("torque (N·m/kg)")
        ax.set_xlabel("gait cycle (%)")
    axes[0, 0].legend(fontsize=8, loc="best")
    axes[1, 0].legend(fontsize=8, loc="best")
    for ax in axes.flat:
        ax.set_xlim(0, 100)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / "right_leg_angles_torques.png", dpi=120)
    plt.close(fig)
    _grf_figure(sim, solution, out, plt, title)
    _stick_figure(sim, solution, out, plt, title)


def _reference_torques(sim) -> tuple[np.ndarray, np.ndarray]:
    """The reference cycle's joint torques (N·m/kg) and their % of the cycle."""
    idx, pct = sim.reference.cycle_frames()
    return pct, sim.reference.tau[idx, 6:] / sim.reference.body_mass_kg


def _grf_figure(sim, solution: Solution, out: Path, plt, title: str) -> None:
    """Vertical GRF per foot (body weights), simulated vs force plates."""
    ref = sim.reference
    weight = ref.body_mass_kg * G
    idx, ref_pct = ref.cycle_frames()
    run = solution.mask("running")
    pct = solution.cycle_percent()[run]
    fig, ax = plt.subplots(figsize=(10, 4.2))
    _shade(ax, sim)
    for side, colour in zip(SIDES, ("#1f6fb4", "#d1462f")):
        fz = sum(solution.forces_n[f"{side}_{part}"][run, 2] for part in ("heel", "toe"))
        ax.plot(pct, fz / weight, color=colour, lw=2.0, label=f"{side} foot, simulation")
        load = ref.grf[side]
        measured = np.where(load["measured"][idx], load["force_n"][idx, 2], np.nan)
        ax.plot(ref_pct, measured / weight, color=colour, lw=1.4, ls="--", label=f"{side} foot, force plate")
    ax.set_xlim(0, 100)
    ax.set_xlabel("gait cycle (%)")
    ax.set_ylabel("vertical GRF (body weights)")
    ax.legend(fontsize=8, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / "grf.png", dpi=120)
    plt.close(fig)


_SEGMENTS = (("right_hip_Z", "right_knee_Z"), ("right_knee_Z", "right_ankle_Z"), ("left_hip_Z", "left_knee_Z"),
             ("left_knee_Z", "left_ankle_Z"), ("middle_lumbar_Z", "middle_cervical_Z"),
             ("right_shoulder_Z", "right_elbow_Z"), ("right_elbow_Z", "right_wrist_Z"),
             ("left_shoulder_Z", "left_elbow_Z"), ("left_elbow_Z", "left_wrist_Z"))


def _stick_figure(sim, solution: Solution, out: Path, plt, title: str, frames: int = 9) -> None:
    """A sagittal strip of the cycle: simulated (blue) over reference (grey) stick figures."""
    import pinocchio as pin

    model, data = sim.model, sim.model.createData()
    ids = {n: model.getJointId(n) for pair in _SEGMENTS for n in pair}
    feet = [(f"{s}_ankle_Z", f"{s}_heel", f"{s}_toe") for s in SIDES]
    ref = sim.reference
    ref_idx, _ = ref.cycle_frames()
    keep = np.flatnonzero(solution.mask("running", "terminal"))
    fig, ax = plt.subplots(figsize=(13, 3.6))
    for j in range(frames):
        f = j / (frames - 1)
        for q, colour, lw in ((ref.q[ref_idx[round(f * (len(ref_idx) - 1))]], "0.6", 1.4),
                              (solution.q()[keep[round(f * (len(keep) - 1))]], SIM_COLOUR, 1.8)):
            pin.framesForwardKinematics(model, data, q)
            shift = 0.9 * j - q[0]
            for a, b in _SEGMENTS:
                pa, pb = data.oMi[ids[a]].translation, data.oMi[ids[b]].translation
                ax.plot([pa[0] + shift, pb[0] + shift], [pa[2], pb[2]], color=colour, lw=lw)
            for ankle, heel, toe in feet:
                pts = [data.oMi[model.getJointId(ankle)].translation,
                       data.oMf[model.getFrameId(heel)].translation, data.oMf[model.getFrameId(toe)].translation]
                ax.plot([p[0] + shift for p in pts + pts[:1]], [p[2] for p in pts + pts[:1]], color=colour, lw=lw)
    ax.axhline(0, color="0.4", lw=0.8)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(title + " (blue: simulation, grey: reference; 0-100 % of the cycle)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "stick_figure.png", dpi=120)
    plt.close(fig)
