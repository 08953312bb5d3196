"""What every figure shares: its file formats, its style, the phases' colours and key, the joint panels.

Figures are drawn on `matplotlib.figure.Figure` (no pyplot: an interactive session's backend is
left alone) and written by `save_figure` in the format a user asks for (`--figure-format`):
PNG at 200 dpi, or SVG and PDF, whose text stays text and whose bytes do not depend on the day.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

# The CLI reads FIGURE_FORMATS at start-up: nothing heavy is imported at this module's top.
FIGURE_FORMATS = ("png", "svg", "pdf")
DEFAULT_FIGURE_FORMAT = "png"
# The viewer's timeline shares them (ioc/outputs/viewer.py): a phase has one colour everywhere.
PHASE_COLOURS = ("#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f", "#edc948", "#b07aa1", "#ff9da7")
SIDE_COLOURS = {"right": "#1f6fb4", "left": "#d1462f"}
MIDDLE_COLOUR = "0.2"  # a joint with no side (the pelvis)
STYLE = {"font.size": 9, "axes.titlesize": 9.5, "axes.spines.top": False, "axes.spines.right": False,
         "axes.grid": True, "grid.alpha": 0.3, "legend.frameon": False, "figure.dpi": 100,
         "savefig.dpi": 200, "svg.fonttype": "none", "svg.hashsalt": "gait-ioc", "pdf.fonttype": 42}
# (title, angle template with {s} for r/l): the pelvis, then the hip's three planes, the knee, the ankle's two.
PELVIS_ROW = (("Pelvis tilt (+ anterior)", "pelvis_tilt"), ("Pelvis obliquity (+ right side up)", "pelvis_obliquity"),
              ("Pelvis rotation (+ towards the left)", "pelvis_rotation"))
HIP_ROW = (("Hip flexion", "hip_{s}_flexion"), ("Hip abduction", "hip_{s}_abduction"),
           ("Hip internal rotation", "hip_{s}_rotation"))
KNEE_ANKLE_ROW = (("Knee flexion", "knee_{s}_flexion"), ("Ankle dorsiflexion", "ankle_{s}_dorsiflexion"),
                  ("Ankle eversion", "ankle_{s}_eversion"))
ANGLE_PANEL = (PELVIS_ROW, HIP_ROW, KNEE_ANKLE_ROW)
MOMENT_PANEL = (HIP_ROW, KNEE_ANKLE_ROW)


@dataclass(frozen=True)
class Series:
    """One gait's curves in a panel: its label, line style and width, x (% of the cycle) and values by name."""

    label: str
    x: np.ndarray
    values: dict[str, np.ndarray]
    linestyle: str = "-"
    linewidth: float = 1.8
    band: dict[str, np.ndarray] | None = None  # an SD per name: drawn as mean ± SD


@contextmanager
def figure(width_in: float, height_in: float):
    """A constrained-layout Figure in the toolkit's style."""
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context(STYLE):
        yield Figure(figsize=(width_in, height_in), layout="constrained")


def save_figure(fig, folder: Path, stem: str, figure_format: str = DEFAULT_FIGURE_FORMAT) -> Path:
    """Write fig as folder/stem.<format>, with no date in its metadata (the same figure, the same bytes)."""
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"unknown figure format {figure_format!r}: use one of {', '.join(FIGURE_FORMATS)}")
    import matplotlib

    metadata = {"png": {"Software": None}, "svg": {"Date": None},
                "pdf": {"CreationDate": None, "ModDate": None}}[figure_format]
    path = Path(folder) / f"{stem}.{figure_format}"
    with matplotlib.rc_context(STYLE):
        fig.savefig(path, format=figure_format, metadata=metadata)
    return path


def shade_phases(ax, spans: Sequence[tuple[float, float]]) -> None:
    """Shade each phase's x span in its colour, numbered at the top of the axes."""
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=PHASE_COLOURS[i % len(PHASE_COLOURS)], alpha=0.12, zorder=0, lw=0)
        ax.text((a + b) / 2, 1.0, str(i + 1), transform=ax.get_xaxis_transform(), ha="center", va="bottom",
                fontsize=6.5, color="0.35")


def phase_key(fig, names: Sequence[str], extra_handles: Sequence = ()) -> None:
    """The legend under the figure: the curves' styles, then each numbered phase in its colour."""
    from matplotlib.patches import Patch

    phases = [Patch(facecolor=PHASE_COLOURS[i % len(PHASE_COLOURS)], alpha=0.35,
                    label=f"{i + 1} {name.replace('_', ' ')}") for i, name in enumerate(names)]
    handles = [*extra_handles, *phases]
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 6), fontsize=7.5)


def legend_handles(styles: Sequence[tuple[str, str, float]], side_word: str = "side") -> list:
    """Legend proxies: a grey line per (label, linestyle, width), then each side's colour ('right side')."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="0.3", ls=ls, lw=lw, label=label) for label, ls, lw in styles]
    return handles + [Line2D([], [], color=c, lw=2.5, label=f"{side} {side_word}") for side, c in SIDE_COLOURS.items()]


def style_handles(series: Sequence[Series]) -> list:
    """Legend proxies of a panel's series (their styles) and of its sides' colours."""
    return legend_handles([(s.label, s.linestyle, s.linewidth) for s in series])


def plot_panel(fig, rows: Sequence[Sequence[tuple[str, str]]], series: Sequence[Series],
               spans: Sequence[tuple[float, float]], ylabel: str) -> np.ndarray:
    """A grid of joints (a row per tuple of (title, template)), both sides of each, every series on each."""
    import numpy as np

    def drawn(template: str) -> bool:
        return any(template.format(s=s) in one.values for one in series for s in "rl")

    # A summary cached before the panel grew has fewer angles: only the joints it has get axes.
    rows = [kept for kept in ([cell for cell in row if drawn(cell[1])] for row in rows) if kept]
    axes = fig.subplots(len(rows), max(len(row) for row in rows), sharex=True, squeeze=False)
    for r, row in enumerate(rows):
        for ax in axes[r, len(row):]:
            ax.set_visible(False)
        for c, (title, template) in enumerate(row):
            ax = axes[r, c]
            shade_phases(ax, spans)
            sides = (("right", "r"), ("left", "l")) if "{s}" in template else (("middle", ""),)
            for side, s in sides:
                name = template.format(s=s)
                colour = SIDE_COLOURS.get(side, MIDDLE_COLOUR)
                for one in series:
                    if not any(template.format(s=x) in one.values for x in "rl"):
                        continue  # this series has neither side of the joint
                    y = np.asarray(one.values[name], float)  # one side without the other is an error
                    if one.band is not None and name in one.band:
                        sd = np.asarray(one.band[name], float)
                        ax.fill_between(one.x, y - sd, y + sd, color=colour, alpha=0.15, lw=0)
                    ax.plot(one.x, y, color=colour, ls=one.linestyle, lw=one.linewidth)
            low, high = ax.get_ylim()
            if low < 0 < high:  # a zero line, but never one that stretches the axis to reach it
                ax.axhline(0, color="0.5", lw=0.5)
            ax.set_title(title, pad=10)
            ax.set_xlim(0, 100)
            ax.set_xticks(range(0, 101, 20))
            if c == 0:
                ax.set_ylabel(ylabel)
            if r == len(rows) - 1:
                ax.set_xlabel("gait cycle (%)")
    return axes
