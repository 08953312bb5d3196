"""Tests of ioc.mocap.c3d on the real Schreiber & Moissenet (2019) c3d files of the repository."""

from __future__ import annotations

import csv
from functools import cache
from pathlib import Path

import ezc3d
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from ioc.errors import DataFileError
from ioc.mocap.c3d import PELVIS_MARKERS, ForcePlate, Trial, read_trial

DATA = Path(__file__).resolve().parents[1] / "data" / "schreiber2019"
C3D = DATA / "c3d"
G = 9.81
S02_NORMAL = C3D / "2014004" / "2014004_C4_02.c3d"
S02_STATIC = C3D / "2014004" / "2014004_ST.c3d"
S07_NORMAL = C3D / "2015032" / "2015032_C4_03.c3d"
S07_STATIC = C3D / "2015032" / "2015032_ST.c3d"
FOOT = ("FCC", "FM1", "FM2", "FM5")


def _participants() -> list[dict[str, str]]:
    with (DATA / "participants.csv").open(newline="") as stream:
        return list(csv.DictReader(stream))


ALL_FILES = [
    (C3D / row["source_id"] / row[column], float(row["mass_kg"]))
    for row in _participants()
    for column in ("static_trial", "normal_trial", "fast_trial")
]
S02_WEIGHT_N = G * next(mass for path, mass in ALL_FILES if path == S02_NORMAL)


@cache
def _read(path: Path) -> Trial:
    return read_trial(path, require_events=not path.name.endswith("_ST.c3d"))


def _pelvis_centre(trial: Trial) -> np.ndarray:
    return np.mean([trial.marker(name) for name in PELVIS_MARKERS], axis=0)


def _pattern(trial: Trial) -> list[tuple[str, str]]:
    """Events as (A|B, kind), A being the side of the first event."""
    first = trial.events[0].side
    return [("A" if event.side == first else "B", event.kind) for event in trial.events]


EXPECTED_PATTERN = [
    ("A", "strike"), ("B", "off"), ("B", "strike"), ("A", "off"),
    ("A", "strike"), ("B", "off"), ("B", "strike"),
]  # fmt: skip


def _outside_hull_m(polygon: np.ndarray, point: np.ndarray) -> float:
    """Distance (m) from a 2-D point to the convex hull of polygon (0 inside)."""
    hull = ConvexHull(polygon)
    if np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= 0.0):
        return 0.0
    starts = polygon[hull.vertices]
    edges = np.roll(starts, -1, axis=0) - starts
    along = np.clip(np.einsum("ij,ij->i", point - starts, edges) / (edges**2).sum(axis=1), 0, 1)
    return float(np.min(np.linalg.norm(starts + along[:, None] * edges - point, axis=1)))


def _stance_side(trial: Trial, plate: ForcePlate) -> str:
    """Side whose foot strike starts this plate's loading (asserting they coincide)."""
    onset = trial.time_s[np.flatnonzero(~np.isnan(plate.cop_m[:, 0]))[0]]
    strikes = [event for event in trial.events if event.kind == "strike"]
    strike = min(strikes, key=lambda event: abs(event.time_s - onset))
    # Events were picked at 5 N on the 1500 Hz signal; the COP starts at 10 N at 100 Hz.
    assert abs(strike.time_s - onset) < 0.04, f"{trial.path.name}: plate load starts off any strike"
    return strike.side


def _check_cop_under_foot(trial: Trial, body_weight_n: float) -> None:
    for plate in trial.plates:
        side = _stance_side(trial, plate).upper()
        loaded = plate.force_n[:, 2] > 0.05 * body_weight_n
        for frame in np.flatnonzero(loaded):
            foot = np.array([trial.marker(f"{side}_{name}")[frame, :2] for name in FOOT])
            outside = _outside_hull_m(foot, plate.cop_m[frame, :2])
            assert outside < 0.05, f"{trial.path.name} frame {frame}: COP {outside:.3f} m off foot"


def test_s02_normal_walk_layout() -> None:
    trial = _read(S02_NORMAL)
    assert len(trial.markers) == 52
    assert trial.rate_hz == 100.0
    assert trial.time_s[0] == 0.0 and trial.first_frame_time_s == 0.0
    assert np.allclose(np.diff(trial.time_s), 0.01)
    assert len(trial.events) == 7 and _pattern(trial) == EXPECTED_PATTERN
    assert {event.side for event in trial.events} == {"l", "r"}
    # The README: markers start 0.05 s before the first event and end 0.05 s after the last.
    assert trial.events[0].time_s == pytest.approx(0.05, abs=1e-3)
    assert trial.events[-1].time_s == pytest.approx(trial.time_s[-1] - 0.05, abs=1e-3)
    assert all(xyz.shape == (len(trial.time_s), 3) for xyz in trial.markers.values())


def test_s02_world_frame() -> None:
    trial = _read(S02_NORMAL)
    rotation = trial.world_from_lab
    assert np.allclose(rotation @ rotation.T, np.eye(3))
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert np.allclose(rotation[2], [0, 0, 1])  # this lab's Z is up; s02 walks along lab -X
    pelvis = _pelvis_centre(trial)
    travel = pelvis[-1] - pelvis[0]
    assert travel[0] > 1.0 and abs(travel[1]) < 0.05
    assert np.all((pelvis[:, 2] > 0.9) & (pelvis[:, 2] < 1.1))
    # Metres: the two ASIS are about 0.25 m apart.
    inter_asis = np.linalg.norm(trial.marker("L_IAS") - trial.marker("R_IAS"), axis=1)
    assert 0.15 < inter_asis.mean() < 0.35
    assert not any(np.isnan(xyz).any() for xyz in trial.markers.values())  # no gaps in this file


def test_s02_heels_on_the_floor_in_early_stance() -> None:
    trial = _read(S02_NORMAL)
    events = trial.events
    for strike, off in ((events[0], events[3]), (events[2], events[5])):
        assert strike.side == off.side
        early = (trial.time_s >= strike.time_s) & (trial.time_s <= (strike.time_s + off.time_s) / 2)
        heel_z = trial.marker(f"{strike.side.upper()}_FCC")[early, 2]
        assert np.all((heel_z > 0.02) & (heel_z < 0.10)), heel_z


def test_s02_force_plates() -> None:
    trial = _read(S02_NORMAL)
    assert len(trial.plates) == 2
    for plate in trial.plates:
        assert plate.force_n.shape == plate.cop_m.shape == plate.free_moment_nm.shape == (172, 3)
        assert 1.0 < plate.force_n[:, 2].max() / S02_WEIGHT_N < 1.5
        assert plate.force_n[:, 2].min() > -1.0  # averaging leaves no ringing below zero
        assert np.allclose(plate.corners_m[:, 2], 0.0, atol=0.005)  # floor at z = 0
        loaded = ~np.isnan(plate.cop_m[:, 0])
        assert 30 < loaded.sum() < 100 and not loaded[0]
        assert np.allclose(plate.cop_m[loaded, 2], 0.0, atol=0.005)
        assert np.all(plate.free_moment_nm[:, :2] == 0.0)
        assert np.abs(plate.free_moment_nm[:, 2]).max() < 10.0
        # Late stance pushes the body forward (+x), early stance brakes it (-x).
        forward = plate.force_n[loaded, 0]
        quarter = len(forward) // 4
        assert forward[:quarter].min() < -20.0 and forward[-quarter:].max() > 20.0
        inside_plate = plate.cop_m[loaded, :2]
        assert np.all(inside_plate >= plate.corners_m[:, :2].min(0) - 1e-6)
        assert np.all(inside_plate <= plate.corners_m[:, :2].max(0) + 1e-6)
    _check_cop_under_foot(trial, S02_WEIGHT_N)


def test_s02_plates_agree_with_ezc3d_at_1500_hz() -> None:
    trial = _read(S02_NORMAL)
    raw = ezc3d.c3d(str(S02_NORMAL), extract_forceplat_data=True)["data"]["platform"]
    for plate, source in zip(trial.plates, raw):
        # The 1500 Hz → 100 Hz averaging keeps the vertical impulse.
        impulse = plate.force_n[:, 2].sum() / 100.0
        assert impulse == pytest.approx(source["force"][2].sum() / 1500.0, rel=0.01)
        # Where the load is high the COP of the averaged wrench matches ezc3d's own COP.
        heavy = np.flatnonzero(plate.force_n[:, 2] > 0.5 * S02_WEIGHT_N)
        ezc3d_cop_lab = source["center_of_pressure"][:, heavy * 15].T / 1000.0  # mm at 1500 Hz
        ezc3d_cop = ezc3d_cop_lab @ trial.world_from_lab.T
        assert np.abs(plate.cop_m[heavy] - ezc3d_cop).max() < 0.01


def test_s07_walk_lacks_medial_knee_and_ankle_markers() -> None:
    walk = _read(S07_NORMAL)
    static = _read(S07_STATIC)
    assert len(walk.markers) == 48
    for name in ("L_FME", "R_FME", "L_TAM", "R_TAM"):
        with pytest.raises(DataFileError, match=rf"2015032_C4_03\.c3d.*{name}"):
            walk.marker(name)
        assert static.marker(name).shape == (1, 3)


def test_static_trial() -> None:
    trial = _read(S02_STATIC)
    assert trial.time_s.tolist() == [0.0] and trial.plates == [] and trial.events == []
    assert len(trial.markers) == 52
    ias = trial.marker("L_IAS") + trial.marker("R_IAS")
    forward = (ias - trial.marker("L_IPS") - trial.marker("R_IPS"))[0]
    assert forward[0] > 0.1 and abs(forward[1]) < 1e-9  # x is the pelvis facing, on the floor plane
    assert np.allclose(trial.world_from_lab[2], [0, 0, 1])
    assert 0.9 < _pelvis_centre(trial)[0, 2] < 1.1
    assert trial.marker("L_FCC")[0, 2] < 0.05 and trial.marker("CV7")[0, 2] > 1.3
    message = r"2014004_ST\.c3d.*no foot strike.*--events detect"
    with pytest.raises(DataFileError, match=message):
        read_trial(S02_STATIC)


def test_every_dataset_file_reads() -> None:
    assert len(ALL_FILES) == 54 and len(list(C3D.glob("*/*.c3d"))) == 54
    for path, mass in ALL_FILES:
        trial = _read(path)
        assert np.allclose(trial.world_from_lab[2], [0, 0, 1]), path.name
        pelvis = _pelvis_centre(trial)
        assert np.all((pelvis[:, 2] > 0.75) & (pelvis[:, 2] < 1.15)), path.name
        if path.name.endswith("_ST.c3d"):
            assert len(trial.time_s) == 1 and len(trial.markers) == 52
            continue
        assert _pattern(trial) == EXPECTED_PATTERN, path.name
        assert pelvis[-1, 0] - pelvis[0, 0] > 1.0, path.name
        assert len(trial.plates) == 2
        for plate in trial.plates:
            assert 1.0 < plate.force_n[:, 2].max() / (mass * G) < 1.5, path.name
        _check_cop_under_foot(trial, mass * G)


def _modified_copy(tmp_path: Path, edit) -> Path:
    """A copy of s02's walk rewritten by ezc3d after edit(c3d) changed it."""
    c3d = ezc3d.c3d(str(S02_NORMAL))
    edit(c3d)
    path = tmp_path / "edited.c3d"
    c3d.write(str(path))
    return path


def test_prefixed_labels_and_gaps(tmp_path: Path) -> None:
    def edit(c3d) -> None:
        point = c3d["parameters"]["POINT"]
        point["LABELS"]["value"] = [f"subject:{label}" for label in point["LABELS"]["value"]]
        points = c3d["data"]["points"]
        points[:3, 0, 10] = 0.0  # L_IAS at frame 10: an all-zero gap
        c3d["data"]["points"] = points
        residuals = c3d["data"]["meta_points"]["residuals"]
        residuals[0, 1, 20] = -1.0  # L_IPS at frame 20: flagged invalid
        c3d["data"]["meta_points"]["residuals"] = residuals

    trial = read_trial(_modified_copy(tmp_path, edit))
    assert "L_IAS" in trial.markers and not any(":" in name for name in trial.markers)
    for name, frame in (("L_IAS", 10), ("L_IPS", 20)):
        assert np.isnan(trial.marker(name)[frame]).all()
        assert not np.isnan(np.delete(trial.marker(name), frame, axis=0)).any()
    assert np.allclose(trial.world_from_lab, _read(S02_NORMAL).world_from_lab)


def test_plates_reporting_the_action_on_the_plate(tmp_path: Path) -> None:
    def edit(c3d) -> None:
        analogs = c3d["data"]["analogs"]
        labels = c3d["parameters"]["ANALOG"]["LABELS"]["value"]
        for axis in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"):
            for plate in (1, 2):
                # As a lab whose plates report the action on the plate (raw vertical force > 0).
                analogs[0, labels.index(f"{axis}{plate}")] *= -1.0
        c3d["data"]["analogs"] = analogs

    flipped = read_trial(_modified_copy(tmp_path, edit))
    for plate, reference in zip(flipped.plates, _read(S02_NORMAL).plates):
        assert np.allclose(plate.force_n, reference.force_n)
        assert np.allclose(plate.free_moment_nm, reference.free_moment_nm)
        assert np.allclose(plate.cop_m, reference.cop_m, equal_nan=True)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(DataFileError, match=r"nope\.c3d: no such c3d file"):
        read_trial(tmp_path / "nope.c3d")


@pytest.mark.parametrize(
    ("n_bytes", "message"),
    [
        # Cut in the parameter section (where ezc3d would loop forever) or in the frames: refused
        # before ezc3d reads it.
        (600, r"the header announces 9 parameter blocks from byte 512 but the file ends at 600 bytes"),
        (200_000, r"truncated c3d file, its header announces 172 frames but only 95"),
    ],
)
def test_truncated_file(tmp_path: Path, n_bytes: int, message: str) -> None:
    path = tmp_path / "truncated.c3d"
    path.write_bytes(S02_NORMAL.read_bytes()[:n_bytes])
    with pytest.raises(DataFileError, match=rf"truncated\.c3d: {message}.*intact copy"):
        read_trial(path)


def test_text_file_named_c3d(tmp_path: Path) -> None:
    path = tmp_path / "notes.c3d"
    path.write_text("subject,trial\ns02,normal\n")
    with pytest.raises(DataFileError, match=r"notes\.c3d: it is 25 bytes long, shorter than the 512-byte header"):
        read_trial(path)


def test_walk_without_event_group(tmp_path: Path) -> None:
    def edit(c3d) -> None:
        del c3d["parameters"]["EVENT"]

    path = _modified_copy(tmp_path, edit)
    with pytest.raises(DataFileError, match=r"edited\.c3d: no foot strike / foot off events"):
        read_trial(path)
    assert read_trial(path, require_events=False).events == []


def test_walk_with_no_events(tmp_path: Path) -> None:
    def edit(c3d) -> None:
        c3d["parameters"]["EVENT"]["USED"]["value"] = np.array([0])

    with pytest.raises(DataFileError, match=r"edited\.c3d: no foot strike / foot off events"):
        read_trial(_modified_copy(tmp_path, edit))


def test_walk_without_pelvis_markers(tmp_path: Path) -> None:
    def edit(c3d) -> None:
        point = c3d["parameters"]["POINT"]
        point["LABELS"]["value"] = [
            f"X{label}" if label in PELVIS_MARKERS else label for label in point["LABELS"]["value"]
        ]

    message = r"edited\.c3d: pelvis markers L_IAS, R_IAS, L_IPS, R_IPS are absent"
    with pytest.raises(DataFileError, match=message):
        read_trial(_modified_copy(tmp_path, edit))


def test_walk_with_swapped_pelvis_sides(tmp_path: Path) -> None:
    swap = {"L_IAS": "R_IAS", "R_IAS": "L_IAS", "L_IPS": "R_IPS", "R_IPS": "L_IPS"}

    def edit(c3d) -> None:
        point = c3d["parameters"]["POINT"]
        point["LABELS"]["value"] = [swap.get(label, label) for label in point["LABELS"]["value"]]

    with pytest.raises(DataFileError, match=r"edited\.c3d: the pelvis markers are below the floor"):
        read_trial(_modified_copy(tmp_path, edit))
