"""A reference's tables (CSV) and first-look figures (PNG), written atomically to one directory.

Every time column counts from the trial's first frame, so the tables and the phases line up
whatever the c3d's own time origin. Torques are per kg of body mass; forces are also given in
body weights. Missing or excluded markers are empty cells, as in OpenSim's IK error report.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from forward.angles import angle_names, moment_names
from forward.phase_plan import DEFAULT_CONTACTS, contacts_of_phase
from ioc.storage.atomic import write_directory
from ioc.outputs.figures import (ANGLE_PANEL, DEFAULT_FIGURE_FORMAT, MOMENT_PANEL, SIDE_COLOURS, Series, figure,
                                 legend_handles, phase_key, plot_panel, save_figure, shade_phases, style_handles)
from ioc.mocap.reference import Reference

G = 9.81
SIDES = ("right", "left")
# Six significant digits: well below the data's precision (0.1 mm, 0.01 deg, 1 N).
FLOAT_FORMAT = "%.6g"
# The suffix of an angle's or moment's column whose joint no marker observed: the cohort's motion it was given.
HELD = "_held"


def write_reference_outputs(ref: Reference, out_dir: Path, contacts: str = DEFAULT_CONTACTS,
                            figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """Write the CSV tables and figures of a reference (its phases with a named contact plan's contacts) into out_dir; all files or none."""

    def fill(staging: Path) -> None:
        tables = reference_tables(ref, contacts)
        for name, table in tables.items():
            table.to_csv(staging / name, index=False, float_format=FLOAT_FORMAT)
        write_reference_figures(ref, staging, tables, figure_format)

    return write_directory(out_dir, fill)


def reference_tables(ref: Reference, contacts: str = DEFAULT_CONTACTS) -> dict[str, pd.DataFrame]:
    """The reference's tables by file name: angles, marker errors, phases (with a named contact plan), torques, GRF."""
    return {"angles.csv": _angles_table(ref), "markers_error.csv": _markers_table(ref),
            "phases.csv": _phases_table(ref, contacts), "torques.csv": _torques_table(ref),
            "grf.csv": _grf_table(ref)}


def _time(ref: Reference) -> np.ndarray:
    """Trial time from its first frame."""
    return ref.time_s - ref.time_s[0]


def _angles_table(ref: Reference) -> pd.DataFrame:
    """time_s and every angle (deg), Table I's first."""
    known = angle_names()
    order = [n for n in known if n in ref.angles_deg] + [n for n in ref.angles_deg if n not in known]
    held = set(ref.held_angles())
    return pd.DataFrame({"time_s": _time(ref), **{f"{n}{HELD if n in held else ''}_deg": ref.angles_deg[n]
                                                  for n in order}})


def _markers_table(ref: Reference) -> pd.DataFrame:
    """Per frame: RMS and max marker error (mm), the worst marker, then each marker's error."""
    err_mm = np.where(ref.excluded_markers, np.nan, ref.marker_errors_m) * 1e3
    tracked = ~np.all(np.isnan(err_mm), axis=1)
    worst = np.full(len(err_mm), "", dtype=object)
    worst[tracked] = np.asarray(ref.marker_names, dtype=object)[np.nanargmax(err_mm[tracked], axis=1)]
    rms, peak = np.full(len(err_mm), np.nan), np.full(len(err_mm), np.nan)
    rms[tracked] = np.sqrt(np.nanmean(err_mm[tracked] ** 2, axis=1))
    peak[tracked] = np.nanmax(err_mm[tracked], axis=1)
    per_marker = {f"{name}_mm": err for name, err in zip(ref.marker_names, err_mm.T)}
    return pd.DataFrame({"time_s": _time(ref), "rms_mm": rms, "max_mm": peak,
                         "worst_marker": worst, **per_marker})


def _phases_table(ref: Reference, contacts: str) -> pd.DataFrame:
    """The 8 phases: span, contacts (of the named contact plan) and the CoM at the phase end."""
    t0 = ref.time_s[0]
    rows = []
    for p in ref.phases:
        com = p["com_m"]
        rows.append({"name": p["name"], "start_s": p["start_s"] - t0, "end_s": p["end_s"] - t0,
                     "duration_s": p["end_s"] - p["start_s"],
                     "contacts": ";".join(f"{k}:{v}" for k, v in contacts_of_phase(contacts, p["name"]).items()),
                     "com_x_m": com[0], "com_y_m": com[1], "com_z_m": com[2]})
    return pd.DataFrame(rows)


def _torques_table(ref: Reference) -> pd.DataFrame:
    """Joint moments (N·m/kg, signed as their angles) and the free-flyer residual wrench (N, N·m) per frame."""
    model = ref.model()
    table = {"time_s": _time(ref), "in_cycle": ref.cycle_mask().astype(int),
             "all_measured": np.asarray(ref.all_measured).astype(int)}
    held = ref.held_joints()
    for joint, (moment, sign) in moment_names(model).items():
        name = f"{moment}{HELD if joint in held else ''}_nm_per_kg"
        table[name] = sign * ref.tau[:, model.idx_vs[model.getJointId(joint)]] / ref.body_mass_kg
    for i, axis in enumerate("xyz"):
        table[f"residual_f{axis}_n"] = ref.residual_force_n[:, i]
    for i, axis in enumerate("xyz"):
        table[f"residual_m{axis}_nm"] = ref.residual_moment_nm[:, i]
    return pd.DataFrame(table)


def _grf_table(ref: Reference) -> pd.DataFrame:
    """Per foot: force (N and body weights), CoP (m), free moment (N·m) and measured flag."""
    weight = ref.body_mass_kg * G
    table = {"time_s": _time(ref)}
    for side in SIDES:
        load = ref.grf[side]
        for i, axis in enumerate("xyz"):
            table[f"{side}_f{axis}_n"] = load["force_n"][:, i]
        for i, axis in enumerate("xyz"):
            table[f"{side}_f{axis}_bw"] = load["force_n"][:, i] / weight
        for i, axis in enumerate("xyz"):
            table[f"{side}_cop_{axis}_m"] = load["cop_m"][:, i]
        for i, axis in enumerate("xyz"):
            table[f"{side}_free_m{axis}_nm"] = load["free_moment_nm"][:, i]
        table[f"{side}_measured"] = np.asarray(load["measured"]).astype(int)
    return pd.DataFrame(table)


def write_reference_figures(ref: Reference, out_dir: Path, tables: dict[str, pd.DataFrame] | None = None,
                            figure_format: str = DEFAULT_FIGURE_FORMAT) -> list[Path]:
    """Draw gait_angles, grf, marker_error and torques into out_dir, in one format (png, svg or pdf)."""
    # The tables carry the per-kg torques, whose joint names need the (slow to build) model.
    tables = tables or reference_tables(ref)
    figures = {"gait_angles": (_plot_angles, 12, 9.5), "grf": (_plot_grf, 10, 8),
               "marker_error": (_plot_marker_error, 11, 4.2), "torques": (_plot_torques, 12, 6.8)}
    paths = []
    for stem, (plot, width, height) in figures.items():
        with figure(width, height) as fig:
            plot(fig, ref, tables)
            paths.append(save_figure(fig, out_dir, stem, figure_format))
    return paths


def _title(ref: Reference, what: str) -> str:
    """Figure title naming the subject, trial and c3d file."""
    return f"{ref.subject} · {ref.trial} walking ({ref.source}) — {what}"


def _phase_spans(ref: Reference) -> list[tuple[float, float]]:
    """The reference's 8 phases in % of its cycle."""
    to_pct = _pct_of(ref)
    return [(to_pct(p["start_s"]), to_pct(p["end_s"])) for p in ref.phases]


def _phase_names(ref: Reference) -> list[str]:
    """The reference's phases, in order."""
    return [p["name"] for p in ref.phases]


def _plot_angles(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """The pelvis, the hip's three planes, the knee and the ankle's two, both sides, over the cycle."""
    idx, pct = ref.cycle_frames()
    series = (Series("MoCap IK", pct, {n: a[idx] for n, a in ref.angles_deg.items()}),)
    plot_panel(fig, ANGLE_PANEL, series, _phase_spans(ref), "angle (deg)")
    phase_key(fig, _phase_names(ref), style_handles(series))
    fig.suptitle(_title(ref, f"joint angles, cycle from {ref.cycle['first_side']} foot flat"))


def _pct_of(ref: Reference):
    """Trial time (s) -> % of the gait cycle."""
    start, end = ref.cycle["start_s"], ref.cycle["end_s"]
    return lambda t: 100.0 * (t - start) / (end - start)


def _grown(mask: np.ndarray) -> np.ndarray:
    """mask with each run extended by one frame on both sides."""
    return mask | np.r_[mask[1:], False] | np.r_[False, mask[:-1]]


def _split_plot(ax, x: np.ndarray, y: np.ndarray, solid: np.ndarray, dashed: np.ndarray,
                colour: str) -> None:
    """Plot y solid where `solid` holds, dashed where `dashed` holds, nothing elsewhere."""
    # Both styles take the frames at a switch, so the line has no gap there.
    ax.plot(x, np.where(_grown(solid), y, np.nan), color=colour, lw=1.8)
    ax.plot(x, np.where(_grown(dashed), y, np.nan), color=colour, lw=1.3, ls="--")


def progression(ref: Reference) -> np.ndarray:
    """Horizontal unit vector of the walking direction (pelvis displacement over the trial)."""
    d = np.array([ref.q[-1, 0] - ref.q[0, 0], ref.q[-1, 1] - ref.q[0, 1], 0.0])
    return d / np.linalg.norm(d)


# The load figures' curves: a plate's load solid, an estimated one dashed.
_LOAD_STYLES = (("force plate", "-", 1.8), ("estimated (no plate)", "--", 1.3))


def grf_directions(ref: Reference) -> tuple[tuple[str, np.ndarray], ...]:
    """The GRF's three components as (axis label, unit vector): vertical, along and across the walking direction."""
    up, forward = np.array([0.0, 0.0, 1.0]), progression(ref)
    return (("vertical", up), ("antero-posterior, + forward", forward), ("medio-lateral, + left", np.cross(up, forward)))


def _plot_grf(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """The three components of both feet's GRF (body weights) over the trial, on the cycle's % axis."""
    weight = ref.body_mass_kg * G
    x = _pct_of(ref)(ref.time_s)
    spans = _phase_spans(ref)
    axes = fig.subplots(3, 1, sharex=True)
    for ax, (what, direction) in zip(axes, grf_directions(ref)):
        shade_phases(ax, spans)
        for side in SIDES:
            force, measured = ref.grf[side]["force_n"], np.asarray(ref.grf[side]["measured"], bool)
            # A swinging foot carries exactly nothing: drawn as neither measured nor estimated.
            estimated = ~measured & np.any(force != 0.0, axis=1)
            _split_plot(ax, x, force @ direction / weight, measured, estimated, SIDE_COLOURS[side])
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_ylabel(f"{what}\n(body weights)")
        ax.set_xlim(x[0], x[-1])
    axes[-1].set_xlabel("gait cycle (%): the trial's frames before 0 and after 100 % are outside the cycle")
    phase_key(fig, _phase_names(ref), legend_handles(_LOAD_STYLES, "foot"))
    fig.suptitle(_title(ref, f"ground reaction forces (1 BW = {weight:.0f} N)"))


def _plot_marker_error(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """Per-frame RMS and max marker error over time, and the markers with the largest errors."""
    table = tables["markers_error.csv"]
    per_marker = table[[f"{n}_mm" for n in ref.marker_names]].set_axis(ref.marker_names, axis=1)
    t0 = ref.time_s[0]
    ax, bars = fig.subplots(1, 2, width_ratios=(2.3, 1))
    ax.axvspan(ref.cycle["start_s"] - t0, ref.cycle["end_s"] - t0, color="#e8eef6", lw=0,
               zorder=0, label="gait cycle")
    ax.plot(table["time_s"], table["rms_mm"], color="#1f6fb4", lw=1.8, label="RMS over markers")
    ax.plot(table["time_s"], table["max_mm"], color="#d1462f", lw=1.2, label="max over markers")
    if table["max_mm"].notna().any():
        k = int(table["max_mm"].idxmax())
        # Aligned inwards near the ends so the label stays inside the axes.
        ha = "right" if k > 0.85 * len(table) else "left" if k < 0.15 * len(table) else "center"
        ax.annotate(f"{table['worst_marker'][k]} {table['max_mm'][k]:.1f} mm",
                    (table["time_s"][k], table["max_mm"][k]), xytext=(0, 8),
                    textcoords="offset points", ha=ha, fontsize=8, color="#d1462f")
    ax.set_ylim(0, 1.15 * max(table["max_mm"].max(), 1.0))
    ax.set_xlim(table["time_s"].iloc[0], table["time_s"].iloc[-1])
    ax.set_xlabel("time from the trial's first frame (s)")
    ax.set_ylabel("marker error (mm)")
    ax.legend(loc="upper left", ncol=3)
    worst = per_marker.max().sort_values(ascending=False).head(10)[::-1]
    rms = np.sqrt((per_marker[worst.index] ** 2).mean())
    y = np.arange(len(worst))
    bars.barh(y, worst.values, color="#f0b3a6", label="max")
    bars.barh(y, rms.values, height=0.45, color="#1f6fb4", label="RMS")
    bars.set_yticks(y, worst.index)
    bars.set_xlabel("marker error over the trial (mm)")
    bars.set_title("worst markers")
    bars.legend(loc="lower right")
    bars.grid(axis="y", visible=False)
    excluded = int(np.asarray(ref.excluded_markers).sum())
    absent = f", absent: {', '.join(ref.absent_markers)}" if ref.absent_markers else ""
    fig.suptitle(_title(ref, f"IK marker errors ({len(ref.marker_names)} markers, "
                             f"{excluded} excluded marker-frames{absent})"))


def _plot_torques(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """The hip's three moments, the knee's and the ankle's two (N·m/kg), both sides, over the cycle."""
    idx, pct = ref.cycle_frames()
    torques = tables["torques.csv"]
    measured = np.asarray(ref.all_measured, dtype=bool)[idx]
    plates = {name[: -len("_moment_nm_per_kg")]: np.where(_grown(measured), torques[name].to_numpy()[idx], np.nan)
              for name in torques if name.endswith("_moment_nm_per_kg")}
    estimated = {n: np.where(_grown(~measured), torques[f"{n}_moment_nm_per_kg"].to_numpy()[idx], np.nan)
                 for n in plates}
    series = (Series("plates", pct, plates), Series("estimated", pct, estimated, "--", 1.3))
    plot_panel(fig, MOMENT_PANEL, series, _phase_spans(ref), "moment (N·m/kg)")
    phase_key(fig, _phase_names(ref), legend_handles(_LOAD_STYLES, "foot"))
    fig.suptitle(_title(ref, "joint moments, + in the angle's + direction (dashed: a foot's load estimated, "
                             "not from a plate)"))
