"""Tests of ioc.outputs.reference on s02's normal trial: the CSV tables, the figures, atomic writes."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from forward.angles import angle_names
from ioc.mocap.pipeline import build_reference
from ioc.mocap.reference import Reference, lower_limb_columns
from ioc.outputs.reference import write_reference_outputs

CSVS = ("angles.csv", "markers_error.csv", "phases.csv", "torques.csv", "grf.csv")
PNGS = ("gait_angles.png", "grf.png", "marker_error.png", "torques.png")
# The CSVs keep 6 significant digits.
RTOL, ATOL = 1e-5, 1e-6


@pytest.fixture(scope="module")
def ref() -> Reference:
    """s02's normal-walking reference."""
    return build_reference("s02", "normal")


@pytest.fixture(scope="module")
def written(ref: Reference, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    """The outputs of the reference, written into a fresh directory."""
    out = tmp_path_factory.mktemp("outputs") / "s02_normal"
    return out, write_reference_outputs(ref, out)


def _read(written: tuple[Path, list[Path]], name: str) -> pd.DataFrame:
    """One of the written CSVs."""
    return pd.read_csv(written[0] / name)


def _leftovers(parent: Path, keep: set[str]) -> list[str]:
    """Entries of parent other than `keep` (e.g. a staging directory left behind)."""
    return sorted(p.name for p in parent.iterdir() if p.name not in keep)


def test_writes_every_file_and_nothing_else(written: tuple[Path, list[Path]]) -> None:
    out, paths = written
    assert sorted(p.name for p in paths) == sorted(CSVS + PNGS)
    assert all(p.parent == out and p.is_file() for p in paths)
    assert sorted(p.name for p in out.iterdir()) == sorted(CSVS + PNGS)
    assert _leftovers(out.parent, {out.name}) == []


def test_figures_are_pngs(written: tuple[Path, list[Path]]) -> None:
    import matplotlib.image

    for name in PNGS:
        path = written[0] / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        height, width = matplotlib.image.imread(path).shape[:2]
        assert width > 800 and height > 400, name


def test_angles_one_row_per_frame_from_zero(ref: Reference, written) -> None:
    table = _read(written, "angles.csv")
    names = [n for n in angle_names() if n in ref.angles_deg]
    assert list(table.columns) == ["time_s", *(f"{n}_deg" for n in names)]
    assert set(names) == set(ref.angles_deg)
    assert len(table) == len(ref.time_s)
    assert table["time_s"].iloc[0] == 0.0
    np.testing.assert_allclose(np.diff(table["time_s"]), 1.0 / ref.rate_hz, atol=1e-6)
    for name in names:
        np.testing.assert_allclose(table[f"{name}_deg"], ref.angles_deg[name], rtol=RTOL, atol=1e-4)


def test_marker_errors_in_mm(ref: Reference, written) -> None:
    table = _read(written, "markers_error.csv")
    per_marker = [f"{n}_mm" for n in ref.marker_names]
    assert list(table.columns) == ["time_s", "rms_mm", "max_mm", "worst_marker", *per_marker]
    assert len(table) == len(ref.time_s)
    err_mm = ref.marker_errors_m * 1e3
    np.testing.assert_allclose(table[per_marker], err_mm, rtol=RTOL, atol=1e-4)
    np.testing.assert_allclose(table["max_mm"], np.nanmax(err_mm, axis=1), rtol=RTOL)
    summary = ref.summary()
    assert np.median(table["rms_mm"]) == pytest.approx(summary["marker_rms_mm"]["median"], rel=RTOL)
    assert table["max_mm"].max() == pytest.approx(summary["marker_max_mm"], rel=RTOL)
    assert table["worst_marker"][table["max_mm"].idxmax()] == summary["worst_marker"]


def test_phases_cover_the_cycle_contiguously(ref: Reference, written) -> None:
    table = _read(written, "phases.csv")
    assert list(table.columns) == ["name", "start_s", "end_s", "duration_s", "contacts",
                                   "com_x_m", "com_y_m", "com_z_m"]
    assert len(table) == 8
    t0 = ref.time_s[0]
    assert table["start_s"].iloc[0] == pytest.approx(ref.cycle["start_s"] - t0, abs=ATOL)
    assert table["end_s"].iloc[-1] == pytest.approx(ref.cycle["end_s"] - t0, abs=ATOL)
    np.testing.assert_allclose(table["start_s"][1:], table["end_s"][:-1], atol=ATOL)
    np.testing.assert_allclose(table["duration_s"], table["end_s"] - table["start_s"], atol=ATOL)
    assert (table["duration_s"] > 0).all()
    for row, phase in zip(table.itertuples(), ref.phases):
        assert row.name == phase["name"]
        # The default (rolling-tip) plan: the paper's contacts but the stance toe a point after heel off.
        paper = {p: "3D" if phase["name"].startswith("landing_heel") else k for p, k in phase["contacts"].items()}
        assert dict(c.split(":") for c in row.contacts.split(";")) == paper
        np.testing.assert_allclose([row.com_x_m, row.com_y_m, row.com_z_m], phase["com_m"], rtol=RTOL)


def test_torques_per_kg_by_clinical_moment(ref: Reference, written) -> None:
    from forward.angles import joint_angle_map

    table = _read(written, "torques.csv")
    model = ref.model()
    joints = [model.names[j] for j in range(2, model.njoints)]
    named = {joint: (angle, sign) for angle, (joint, sign) in joint_angle_map().items()}
    moments = [f"{named.get(j, (j, 1))[0]}_moment_nm_per_kg" for j in joints]
    assert "hip_r_flexion_moment_nm_per_kg" in moments and "middle_cervical_Z_moment_nm_per_kg" in moments
    residuals = [f"residual_f{a}_n" for a in "xyz"] + [f"residual_m{a}_nm" for a in "xyz"]
    assert list(table.columns) == ["time_s", "in_cycle", "all_measured", *moments, *residuals]
    assert len(table) == len(ref.time_s)
    for j, joint, name in zip(range(2, model.njoints), joints, moments):
        sign = named.get(joint, (joint, 1.0))[1]  # eversion's moment flips with the angle's sign
        np.testing.assert_allclose(table[name], sign * ref.tau[:, model.idx_vs[j]] / ref.body_mass_kg,
                                   rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(table["in_cycle"].astype(bool), ref.cycle_mask())
    np.testing.assert_array_equal(table["all_measured"].astype(bool), ref.all_measured)
    np.testing.assert_allclose(table[residuals[:3]], ref.residual_force_n, rtol=RTOL, atol=1e-4)
    np.testing.assert_allclose(table[residuals[3:]], ref.residual_moment_nm, rtol=RTOL, atol=1e-4)
    lower = [moments[c] for c in lower_limb_columns(model)]
    peak = table.loc[table["in_cycle"] == 1, lower].abs().to_numpy().max()
    assert peak == pytest.approx(ref.summary()["peak_lower_limb_torque_nm_per_kg"], rel=RTOL)


def test_grf_in_newtons_and_body_weights(ref: Reference, written) -> None:
    table = _read(written, "grf.csv")
    assert len(table) == len(ref.time_s)
    weight = ref.body_mass_kg * 9.81
    for side in ("right", "left"):
        load = ref.grf[side]
        force = table[[f"{side}_f{a}_n" for a in "xyz"]].to_numpy()
        np.testing.assert_allclose(force, load["force_n"], rtol=RTOL, atol=1e-3)
        np.testing.assert_allclose(table[[f"{side}_f{a}_bw" for a in "xyz"]], force / weight,
                                   rtol=RTOL, atol=ATOL)
        # The CoP is undefined off the ground: empty cells, read back as NaN.
        np.testing.assert_allclose(table[[f"{side}_cop_{a}_m" for a in "xyz"]], load["cop_m"],
                                   rtol=RTOL, atol=ATOL)
        np.testing.assert_array_equal(table[f"{side}_measured"].astype(bool), load["measured"])
    assert table["right_measured"].any() and table["left_measured"].any()


def _shifted_with_gaps(ref: Reference, shift_s: float) -> Reference:
    """The reference with its clock shifted and a few markers missing or excluded."""
    cycle = copy.deepcopy(ref.cycle)
    cycle["start_s"] += shift_s
    cycle["end_s"] += shift_s
    for phase in cycle["phases"]:
        phase["start_s"] += shift_s
        phase["end_s"] += shift_s
    errors, excluded = ref.marker_errors_m.copy(), ref.excluded_markers.copy()
    errors[10:20, 3] = np.nan  # a marker gap
    excluded[30:40, 5] = True  # a marker the IK left out
    errors[50] = np.nan  # a frame with no marker at all
    return dataclasses.replace(ref, time_s=ref.time_s + shift_s, cycle=cycle,
                               marker_errors_m=errors, excluded_markers=excluded)


def test_times_from_first_frame_and_marker_gaps(ref: Reference, written, tmp_path: Path) -> None:
    shifted = _shifted_with_gaps(ref, 12.34)
    out = tmp_path / "shifted"
    write_reference_outputs(shifted, out)
    for name in ("angles.csv", "markers_error.csv", "torques.csv", "grf.csv"):
        pd.testing.assert_series_equal(pd.read_csv(out / name)["time_s"], _read(written, name)["time_s"])
    spans = ["start_s", "end_s"]
    np.testing.assert_allclose(pd.read_csv(out / "phases.csv")[spans], _read(written, "phases.csv")[spans],
                               atol=1e-5)
    markers = pd.read_csv(out / "markers_error.csv", keep_default_na=False, na_values=[""])
    gap, left_out = ref.marker_names[3], ref.marker_names[5]
    assert markers[f"{gap}_mm"][10:20].isna().all() and markers[f"{gap}_mm"][[9, 20]].notna().all()
    assert markers[f"{left_out}_mm"][30:40].isna().all() and markers[f"{left_out}_mm"][[29, 40]].notna().all()
    assert (markers.loc[30:39, "worst_marker"] != left_out).all()
    assert markers.loc[50, [f"{n}_mm" for n in ref.marker_names]].isna().all()
    assert np.isnan(markers["rms_mm"][50]) and np.isnan(markers["max_mm"][50])
    assert pd.isna(markers["worst_marker"][50]) and markers["worst_marker"].drop(50).notna().all()
    line = (out / "markers_error.csv").read_text().splitlines()[51]
    assert line.endswith("," * len(ref.marker_names))


def _without_knee_angle(ref: Reference) -> Reference:
    """A reference whose CSVs can be written but whose first figure fails (no right knee angle)."""
    angles = {k: v for k, v in ref.angles_deg.items() if k != "knee_r_flexion"}
    return dataclasses.replace(ref, angles_deg=angles)


def test_failure_in_the_figures_leaves_no_directory(ref: Reference, tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(KeyError, match="knee_r_flexion"):
        write_reference_outputs(_without_knee_angle(ref), out)
    assert not out.exists()
    assert _leftovers(tmp_path, set()) == []


def test_failure_keeps_an_existing_directory_as_it_was(ref: Reference, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "angles.csv").write_text("previous run\n")
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(KeyError):
        write_reference_outputs(_without_knee_angle(ref), out)
    assert sorted(p.name for p in out.iterdir()) == ["angles.csv", "notes.txt"]
    assert (out / "angles.csv").read_text() == "previous run\n"
    assert _leftovers(tmp_path, {"out"}) == []


def test_out_dir_that_is_a_file(ref: Reference, tmp_path: Path) -> None:
    target = tmp_path / "out"
    target.write_text("not a directory\n")
    with pytest.raises(NotADirectoryError):
        write_reference_outputs(ref, target)
    assert target.read_text() == "not a directory\n"
    assert _leftovers(tmp_path, {"out"}) == []


def test_rewrite_replaces_the_outputs_and_keeps_other_files(ref: Reference, written, tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "angles.csv").write_text("previous run\n")
    (out / "notes.txt").write_text("mine\n")
    paths = write_reference_outputs(ref, out)
    assert sorted(p.name for p in out.iterdir()) == sorted((*CSVS, *PNGS, "notes.txt"))
    assert len(paths) == len(CSVS) + len(PNGS)
    assert (out / "angles.csv").read_text() == (written[0] / "angles.csv").read_text()
    assert _leftovers(tmp_path, {"out"}) == []
