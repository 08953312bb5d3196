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
from ioc.mocap.reference import Reference

G = 9.81
SIDES = ("right", "left")
SIDE_COLOURS = {"right": "#1f6fb4", "left": "#d1462f"}
PHASE_COLOURS = ("#e8eef6", "#f7efe2")
# Six significant digits: well below the data's precision (0.1 mm, 0.01 deg, 1 N).
FLOAT_FORMAT = "%.6g"
# (column title, angle name template) of the sagittal joints every gait report starts with.
SAGITTAL = (("Hip flexion", "hip_{s}_flexion"), ("Knee flexion", "knee_{s}_flexion"),
            ("Ankle dorsiflexion", "ankle_{s}_dorsiflexion"))


def write_reference_outputs(ref: Reference, out_dir: Path, contacts: str = DEFAULT_CONTACTS) -> list[Path]:
    """Write the CSV tables and PNG figures of a reference (its phases with a named contact plan's contacts) into out_dir; all files or none."""

    def fill(staging: Path) -> None:
        tables = reference_tables(ref, contacts)
        for name, table in tables.items():
            table.to_csv(staging / name, index=False, float_format=FLOAT_FORMAT)
        write_reference_figures(ref, staging, tables)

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
    return pd.DataFrame({"time_s": _time(ref), **{f"{n}_deg": ref.angles_deg[n] for n in order}})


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
    for joint, (moment, sign) in moment_names(model).items():
        table[f"{moment}_nm_per_kg"] = sign * ref.tau[:, model.idx_vs[model.getJointId(joint)]] / ref.body_mass_kg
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


def write_reference_figures(ref: Reference, out_dir: Path,
                            tables: dict[str, pd.DataFrame] | None = None) -> list[Path]:
    """Draw gait_angles.png, grf.png, marker_error.png and torques.png into out_dir."""
    # The tables carry the per-kg torques, whose joint names need the (slow to build) model.
    tables = tables or reference_tables(ref)
    # Figures without pyplot render with Agg and leave an interactive session's backend alone.
    import matplotlib
    from matplotlib.figure import Figure

    style = {"font.size": 9, "axes.titlesize": 10, "axes.spines.top": False,
             "axes.spines.right": False, "axes.grid": True, "grid.alpha": 0.3,
             "legend.frameon": False, "figure.dpi": 110, "savefig.dpi": 150}
    figures = {"gait_angles.png": _plot_angles, "grf.png": _plot_grf,
               "marker_error.png": _plot_marker_error, "torques.png": _plot_torques}
    paths = []
    with matplotlib.rc_context(style):
        for name, plot in figures.items():
            fig = Figure(layout="constrained")
            plot(fig, ref, tables)
            fig.savefig(out_dir / name, bbox_inches="tight")
            paths.append(out_dir / name)
    return paths


def _title(ref: Reference, what: str) -> str:
    """Figure title naming the subject, trial and c3d file."""
    return f"{ref.subject} · {ref.trial} walking ({ref.source}) — {what}"


def _cycle_frames(ref: Reference) -> tuple[np.ndarray, np.ndarray]:
    """Frames spanning the cycle (one beyond each end, so curves reach 0 and 100 %) and their %."""
    start, end = ref.cycle["start_s"], ref.cycle["end_s"]
    dt = 1.0 / ref.rate_hz
    idx = np.flatnonzero((ref.time_s >= start - dt) & (ref.time_s <= end + dt))
    return idx, 100.0 * (ref.time_s[idx] - start) / (end - start)


def _shade_phases(ax, ref: Reference, to_x) -> None:
    """Shade the reference's 8 phases, with to_x mapping trial time to the axis."""
    shade_spans(ax, [(to_x(p["start_s"]), to_x(p["end_s"])) for p in ref.phases])


def shade_spans(ax, spans: list[tuple[float, float]]) -> None:
    """Shade phases (x spans) in alternating colours, numbered from 1 at the top of the axes."""
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=PHASE_COLOURS[i % 2], zorder=0, lw=0)
        ax.text((a + b) / 2, 1.0, str(i + 1), transform=ax.get_xaxis_transform(),
                ha="center", va="bottom", fontsize=7, color="0.35")


def _phase_key(ref: Reference) -> str:
    """'1 swinging heel RF   2 flexing RF ...': the legend of the phase numbers."""
    return "   ".join(f"{i + 1} {p['name'].replace('_', ' ')}" for i, p in enumerate(ref.phases))


def _cycle_axis(ax) -> None:
    """x axis in % of the gait cycle."""
    ax.set_xlim(0, 100)
    ax.set_xticks(range(0, 101, 20))


def _plot_angles(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """2x3 grid: hip, knee, ankle sagittal angles over the cycle, right row then left row."""
    idx, pct = _cycle_frames(ref)
    to_pct = _pct_of(ref)
    fig.set_size_inches(11, 5.6)
    axes = fig.subplots(2, 3, sharex=True)
    for r, (side, s) in enumerate(zip(SIDES, "rl")):
        for c, (title, template) in enumerate(SAGITTAL):
            ax = axes[r, c]
            _shade_phases(ax, ref, to_pct)
            ax.plot(pct, ref.angles_deg[template.format(s=s)][idx], color=SIDE_COLOURS[side], lw=1.8)
            ax.axhline(0, color="0.5", lw=0.6)
            ax.set_title(f"{title} — {side}", pad=12)
            ax.set_ylabel("angle (deg)")
            _cycle_axis(ax)
            if r == 1:
                ax.set_xlabel("gait cycle (%)")
    fig.suptitle(_title(ref, f"sagittal joint angles, cycle from {ref.cycle['first_side']} foot flat"))
    fig.supxlabel("phases: " + _phase_key(ref), fontsize=7.5, color="0.3")


def _pct_of(ref: Reference):
    """Trial time (s) -> % of the gait cycle."""
    start, end = ref.cycle["start_s"], ref.cycle["end_s"]
    return lambda t: 100.0 * (t - start) / (end - start)


def _grown(mask: np.ndarray) -> np.ndarray:
    """mask with each run extended by one frame on both sides."""
    return mask | np.r_[mask[1:], False] | np.r_[False, mask[:-1]]


def _split_plot(ax, x: np.ndarray, y: np.ndarray, solid: np.ndarray, dashed: np.ndarray,
                colour: str, label: str, dashed_label: str | None) -> None:
    """Plot y solid where `solid` holds, dashed where `dashed` holds, nothing elsewhere."""
    # Both styles take the frames at a switch, so the line has no gap there.
    ax.plot(x, np.where(_grown(solid), y, np.nan), color=colour, lw=1.8, label=label)
    ax.plot(x, np.where(_grown(dashed), y, np.nan), color=colour, lw=1.3, ls="--", label=dashed_label)


def _progression(ref: Reference) -> np.ndarray:
    """Horizontal unit vector of the walking direction (pelvis displacement over the trial)."""
    d = np.array([ref.q[-1, 0] - ref.q[0, 0], ref.q[-1, 1] - ref.q[0, 1], 0.0])
    return d / np.linalg.norm(d)


def _plot_grf(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """Vertical and antero-posterior GRF of both feet (body weights) over the trial."""
    t, weight, forward = _time(ref), ref.body_mass_kg * G, _progression(ref)
    t0 = ref.time_s[0]
    fig.set_size_inches(10, 6)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, what in zip(axes, ("vertical", "antero-posterior")):
        _shade_phases(ax, ref, lambda s: s - t0)
        for side in SIDES:
            force, measured = ref.grf[side]["force_n"], np.asarray(ref.grf[side]["measured"], bool)
            y = (force[:, 2] if what == "vertical" else force @ forward) / weight
            # A swinging foot carries exactly nothing: drawn as neither measured nor estimated.
            estimated = ~measured & np.any(force != 0.0, axis=1)
            _split_plot(ax, t, y, measured, estimated, SIDE_COLOURS[side],
                        f"{side} (force plate)", f"{side} (estimated)")
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set_ylabel(f"{what} GRF (BW)" + ("\n+ forward" if what != "vertical" else ""))
        ax.set_xlim(t[0], t[-1])
    axes[0].legend(ncol=4, loc="upper center", bbox_to_anchor=(0.5, 1.16))
    axes[1].set_xlabel("time from the trial's first frame (s)")
    fig.suptitle(_title(ref, f"ground reaction forces (1 BW = {weight:.0f} N)"))
    fig.supxlabel("shaded: the cycle's phases " + _phase_key(ref), fontsize=7.5, color="0.3")


def _plot_marker_error(fig, ref: Reference, tables: dict[str, pd.DataFrame]) -> None:
    """Per-frame RMS and max marker error over time, and the markers with the largest errors."""
    table = tables["markers_error.csv"]
    per_marker = table[[f"{n}_mm" for n in ref.marker_names]].set_axis(ref.marker_names, axis=1)
    t0 = ref.time_s[0]
    fig.set_size_inches(11, 4.2)
    ax, bars = fig.subplots(1, 2, width_ratios=(2.3, 1))
    ax.axvspan(ref.cycle["start_s"] - t0, ref.cycle["end_s"] - t0, color=PHASE_COLOURS[0], lw=0,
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
    """Hip, knee and ankle flexion torques (N·m/kg) of both sides over the cycle."""
    idx, pct = _cycle_frames(ref)
    torques = tables["torques.csv"]
    measured = np.asarray(ref.all_measured, dtype=bool)[idx]
    fig.set_size_inches(11, 3.8)
    axes = fig.subplots(1, 3, sharex=True)
    for ax, (title, template) in zip(axes, SAGITTAL):
        _shade_phases(ax, ref, _pct_of(ref))
        for side, s in zip(SIDES, "rl"):
            y = torques[f"{template.format(s=s)}_moment_nm_per_kg"].to_numpy()[idx]
            _split_plot(ax, pct, y, measured, ~measured, SIDE_COLOURS[side], side, None)
        ax.axhline(0, color="0.5", lw=0.6)
        ax.set_title(f"{title} torque", pad=12)
        ax.set_ylabel("torque (N·m/kg), + " + title.split()[1])
        ax.set_xlabel("gait cycle (%)")
        _cycle_axis(ax)
    axes[0].legend(loc="lower left")
    fig.suptitle(_title(ref, "joint torques (dashed: a foot's load estimated, not from a plate)"))
    fig.supxlabel("phases: " + _phase_key(ref), fontsize=7.5, color="0.3")
