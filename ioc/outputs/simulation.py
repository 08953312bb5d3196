"""Tables and figures of a simulated gait against its reference (the paper's Fig. 3-12 and more)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from forward.angles import angle_names, joint_angle_map, moment_names
from forward.solution import Solution
from ioc.storage.atomic import write_directory
from ioc.simulation.evaluation import ROM_ANGLES, cycle_percent, reference_angles, simulated_angles
from ioc.outputs.figures import (ANGLE_PANEL, DEFAULT_FIGURE_FORMAT, MOMENT_PANEL, SIDE_COLOURS, Series, figure,
                                 legend_handles, phase_key, plot_panel, save_figure, shade_phases, style_handles)
from ioc.outputs.reference import FLOAT_FORMAT, SIDES, G, grf_directions

SIM_COLOUR = "#1f6fb4"


def write_simulation_outputs(sim, solution: Solution, report: dict, out_dir: Path,
                             figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """trajectory.csv, torques.csv, grf.csv, table_i.csv, the figures and the 3D view (gait.html); all files or none."""
    from ioc.outputs.viewer import write_gait_view

    def fill(staging: Path) -> None:
        for name, table in simulation_tables(sim, solution, report).items():
            table.to_csv(staging / name, index=False, float_format=FLOAT_FORMAT)
        _figures(sim, solution, staging, backend_label(report, solution), figure_format)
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


def backend_label(report: dict, solution: Solution) -> str:
    """The solver that produced the gait, as titles name it."""
    label = "CasADi + IPOPT" if report.get("backend") == "casadi" else "Crocoddyl FDDP"
    return label + (f", finished by {solution.finish}" if solution.finish else "")


def _phase_spans(sim) -> list[tuple[float, float]]:
    """The plan's phases in % of the cycle."""
    return [(p["start_pct"], p["end_pct"]) for p in sim.plan.phase_spans_pct()]


def signed_moments(model, torques: np.ndarray) -> dict[str, np.ndarray]:
    """Joint torques (columns of the actuated joints) by angle name, with the angle's sign."""
    return {angle: sign * torques[:, model.idx_vs[model.getJointId(joint)] - 6]
            for angle, (joint, sign) in joint_angle_map().items() if model.existJointName(joint)}


def _figures(sim, solution: Solution, out: Path, backend: str, figure_format: str) -> None:
    """angles, torques, grf and stick_figure, in one format."""
    title = f"{sim.reference.subject} {sim.reference.trial}: simulation ({backend}) against the MoCap reference"
    names = [p.name for p in sim.plan.phases]
    spans = _phase_spans(sim)
    pct = cycle_percent()
    series = (Series("reference (MoCap IK)", pct, reference_angles(sim.reference), "--", 1.4),
              Series(f"simulation ({backend})", pct, simulated_angles(solution, sim.model), "-", 2.0))
    with figure(12, 9.5) as fig:
        plot_panel(fig, ANGLE_PANEL, series, spans, "angle (deg)")
        phase_key(fig, names, style_handles(series))
        fig.suptitle(title + ": joint angles")
        save_figure(fig, out, "angles", figure_format)
    run = solution.mask("running")
    mass = sim.reference.body_mass_kg
    idx, ref_pct = sim.reference.cycle_frames()
    series = (Series("inverse dynamics (MoCap, plates)", ref_pct,
                     signed_moments(sim.model, sim.reference.tau[idx, 6:] / mass), "--", 1.4),
              Series(f"simulation ({backend})", solution.cycle_percent()[run],
                     signed_moments(sim.model, solution.us[run] / mass), "-", 2.0))
    with figure(12, 6.8) as fig:
        plot_panel(fig, MOMENT_PANEL, series, spans, "moment (N·m/kg)")
        phase_key(fig, names, style_handles(series))
        fig.suptitle(title + ": joint moments, + in the angle's + direction")
        save_figure(fig, out, "torques", figure_format)
    _grf_figure(sim, solution, out, title, backend, figure_format)
    _stick_figure(sim, solution, out, title, figure_format)


def _grf_figure(sim, solution: Solution, out: Path, title: str, backend: str, figure_format: str) -> None:
    """The three components of each foot's ground reaction (body weights), simulated against the plates."""
    ref = sim.reference
    weight = ref.body_mass_kg * G
    idx, ref_pct = ref.cycle_frames()
    run = solution.mask("running")
    pct = solution.cycle_percent()[run]
    spans = _phase_spans(sim)
    with figure(10, 8) as fig:
        axes = fig.subplots(3, 1, sharex=True)
        for ax, (what, direction) in zip(axes, grf_directions(ref)):
            shade_phases(ax, spans)
            for side in SIDES:
                force = sum(solution.forces_n[f"{side}_{part}"][run] for part in ("heel", "toe"))
                ax.plot(pct, force @ direction / weight, color=SIDE_COLOURS[side], lw=2.0)
                load = ref.grf[side]
                plate = np.where(np.asarray(load["measured"])[idx, None], load["force_n"][idx], np.nan)
                ax.plot(ref_pct, plate @ direction / weight, color=SIDE_COLOURS[side], lw=1.3, ls="--")
            ax.axhline(0, color="0.5", lw=0.5)
            ax.set_ylabel(f"{what}\n(body weights)")
            ax.set_xlim(0, 100)
        axes[-1].set_xlabel("gait cycle (%)")
        styles = legend_handles([(f"simulation ({backend})", "-", 2.0), ("force plates", "--", 1.3)], "foot")
        phase_key(fig, [p.name for p in sim.plan.phases], styles)
        fig.suptitle(f"{title}: ground reactions (1 BW = {weight:.0f} N)")
        save_figure(fig, out, "grf", figure_format)


_SEGMENTS = (("right_hip_Z", "right_knee_Z"), ("right_knee_Z", "right_ankle_Z"), ("left_hip_Z", "left_knee_Z"),
             ("left_knee_Z", "left_ankle_Z"), ("middle_lumbar_Z", "middle_cervical_Z"),
             ("right_shoulder_Z", "right_elbow_Z"), ("right_elbow_Z", "right_wrist_Z"),
             ("left_shoulder_Z", "left_elbow_Z"), ("left_elbow_Z", "left_wrist_Z"))


def _stick_figure(sim, solution: Solution, out: Path, title: str, figure_format: str, frames: int = 9) -> None:
    """A sagittal strip of the cycle: simulated (blue) over reference (grey) stick figures."""
    model, data = sim.model, sim.model.createData()
    ids = {n: model.getJointId(n) for pair in _SEGMENTS for n in pair}
    feet = [(f"{s}_ankle_Z", f"{s}_heel", f"{s}_toe") for s in SIDES]
    ref = sim.reference
    ref_idx, _ = ref.cycle_frames()
    keep = np.flatnonzero(solution.mask("running", "terminal"))
    with figure(13, 3.6) as fig:
        _sticks(fig.subplots(), model, data, ref.q[ref_idx], solution.q()[keep], feet, ids, frames)
        fig.suptitle(title + " (blue: simulation, grey: reference; 0-100 % of the cycle)", fontsize=9)
        save_figure(fig, out, "stick_figure", figure_format)


def _sticks(ax, model, data, ref_q: np.ndarray, sim_q: np.ndarray, feet, ids, frames: int) -> None:
    """Side views of both gaits at evenly spaced times, each shifted along the floor."""
    import pinocchio as pin

    for j in range(frames):
        f = j / (frames - 1)
        for q, colour, lw in ((ref_q[round(f * (len(ref_q) - 1))], "0.6", 1.4),
                              (sim_q[round(f * (len(sim_q) - 1))], SIM_COLOUR, 1.8)):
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
