"""The figures a paper can use: PNG, SVG or PDF, both sides, every phase named, the solver in the title."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from ioc.cli.main import main


def _texts(svg: Path) -> str:
    """Every text of an SVG figure (its fonts kept as text), one per line."""
    root = ET.parse(svg).getroot()
    return "\n".join("".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text"))


@pytest.fixture(scope="module")
def phases() -> list[str]:
    from ioc.mocap.pipeline import build_reference

    return [f"{i + 1} {p['name'].replace('_', ' ')}" for i, p in enumerate(build_reference("s02").phases)]


@pytest.fixture(scope="module")
def reference_svg(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("svg") / "ref"
    assert main(["reference", "--subject", "s02", "--out", str(out), "--figure-format", "svg"]) == 0
    return out


def test_each_format_writes_the_same_figures(reference_svg, tmp_path) -> None:
    png = tmp_path / "png"
    assert main(["reference", "--subject", "s02", "--out", str(png)]) == 0
    figures = {p.stem for p in png.glob("*.png")}
    assert figures == {"gait_angles", "grf", "marker_error", "torques"}
    assert {p.stem for p in reference_svg.glob("*.svg")} == figures and not list(reference_svg.glob("*.png"))
    from matplotlib.image import imread

    assert imread(png / "gait_angles.png").shape[:2] == (1900, 2400)  # 12 x 9.5 in at 200 dpi


def test_a_vector_figure_is_the_same_bytes_run_after_run(reference_svg, tmp_path) -> None:
    again = tmp_path / "svg"
    assert main(["reference", "--subject", "s02", "--out", str(again), "--figure-format", "svg"]) == 0
    for svg in reference_svg.glob("*.svg"):
        assert (again / svg.name).read_bytes() == svg.read_bytes(), svg.name
    pdfs = []
    for name in ("a", "b"):
        assert main(["reference", "--subject", "s02", "--out", str(tmp_path / name), "--figure-format", "pdf"]) == 0
        pdfs.append((tmp_path / name / "torques.pdf").read_bytes())
    assert pdfs[0].startswith(b"%PDF") and pdfs[0] == pdfs[1]


def test_the_reference_figures_show_both_sides_every_plane_and_name_every_phase(reference_svg, phases) -> None:
    angles = _texts(reference_svg / "gait_angles.svg")
    for title in ("Pelvis tilt", "Pelvis obliquity", "Pelvis rotation", "Hip flexion", "Hip abduction",
                  "Hip internal rotation", "Knee flexion", "Ankle dorsiflexion", "Ankle eversion",
                  "right side", "left side"):
        assert title in angles, title
    for name in ("gait_angles", "torques", "grf"):
        texts = _texts(reference_svg / f"{name}.svg")
        missing = [p for p in phases if p not in texts]
        assert not missing, f"{name}: phases without a key: {missing}"
    grf = _texts(reference_svg / "grf.svg")
    assert all(part in grf for part in ("vertical", "antero-posterior", "medio-lateral", "gait cycle (%)"))


def test_a_simulation_names_its_solver_and_draws_the_plates_on_the_cycle(tmp_path, phases) -> None:
    out = tmp_path / "sim"
    assert main(["simulate", "--subject", "s02", "--out", str(out), "--figure-format", "svg"]) == 0
    assert {p.name for p in out.glob("*.svg")} == {"angles.svg", "torques.svg", "grf.svg", "stick_figure.svg"}
    for name in ("angles", "torques", "grf"):
        texts = _texts(out / f"{name}.svg")
        assert "simulation (Crocoddyl FDDP)" in texts, name
        assert all(p in texts for p in phases), name  # the reference's phases are the plan's
    grf = _texts(out / "grf.svg")
    assert "force plates" in grf and "medio-lateral, + left" in grf and "gait cycle (%)" in grf


def test_the_casadi_backend_is_named_in_titles() -> None:
    from ioc.assets import load_weights
    from ioc.outputs.simulation import backend_label
    from ioc.simulation.simulate import simulate

    _, solution = simulate("s02", "normal", load_weights("paper"))
    assert backend_label({"backend": "casadi"}, solution) == "CasADi + IPOPT"
    assert backend_label({"backend": "fddp"}, solution) == "Crocoddyl FDDP"


def test_a_cohort_mean_puts_every_cycle_on_one_leading_foot() -> None:
    """s02's cycle starts on the left foot and s07's on the right: a mean of 'right knees' mixes stance and swing."""
    from ioc.outputs.table_i import _on_one_lead_foot
    from ioc.study.table_i import _simulate_one

    weights = {"a1_com": 1.7e5, "a2_swing_foot": 1e5, "a3_clearance": 5e5, "a4_toe_velocity": 1e5,
               "a5_torque": 1e-3, "a6_posture": 0.1}
    s02, s07 = (_simulate_one(s, "normal", weights, 0.01, 1000) for s in ("s02", "s07"))
    assert s02["phases"][0]["name"].endswith("RF") and s07["phases"][0]["name"].endswith("LF")
    aligned, who = _on_one_lead_foot([s02, s07])
    assert who == ["s07"] and aligned[0] is s02
    mirrored = aligned[1]
    for name, twin, sign in (("knee_r_flexion", "knee_l_flexion", 1), ("hip_l_rotation", "hip_r_rotation", 1),
                             ("pelvis_obliquity", "pelvis_obliquity", -1), ("pelvis_tilt", "pelvis_tilt", 1)):
        assert mirrored["curves"][name]["ref"] == [sign * v for v in s07["curves"][twin]["ref"]], name
    # Aligned, the cohort's two reference knees agree far better than unaligned.
    def gap(a: dict, b: dict) -> float:
        return float(np.abs(np.subtract(a["curves"]["knee_r_flexion"]["ref"], b["curves"]["knee_r_flexion"]["ref"])).mean())

    assert gap(s02, mirrored) < 0.5 * gap(s02, s07)
