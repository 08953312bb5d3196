"""OpenSim in and out, with OpenSim 4.6 itself as the judge: the exported model, its IK and ID, the round trip."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ioc.cli.main import main
from ioc.osim import INSTALL_HINT
from ioc.osim.isolated import call, opensim_available

# OpenSim itself never enters this process (see ioc.osim.isolated): every check runs through `call`.
pytestmark = pytest.mark.skipif(not opensim_available(),
                                reason=f"OpenSim's Python package is not installed: {INSTALL_HINT}")

SUBJECTS = ("s07", "s13")


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module", params=SUBJECTS)
def exported(request, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """`ioc export --subject S` into a fresh folder, with the subject's reference."""
    from ioc.mocap.pipeline import build_reference

    folder = tmp_path_factory.mktemp(f"opensim-{request.param}")
    assert main(["export", "--subject", request.param, "--out", str(folder)]) == 0
    return {"subject": request.param, "folder": folder, "ref": build_reference(request.param)}


def test_exported_files_are_all_there(exported) -> None:
    from ioc.outputs.opensim import FILES
    from ioc.provenance import RUN_FILE

    assert sorted(p.name for p in exported["folder"].iterdir()) == sorted((*FILES, RUN_FILE))
    run = json.loads((exported["folder"] / RUN_FILE).read_text())
    assert run["command"] == f"ioc export --subject {exported['subject']} --out {exported['folder']}"
    assert run["options"]["subject"] == exported["subject"] and run["code"].startswith("gait-ioc")
    subject = json.loads((exported["folder"] / "subject.json").read_text())
    assert subject["subject"] == exported["subject"] and subject["mass_kg"] == exported["ref"].body_mass_kg


def test_model_has_our_masses_centres_and_markers(exported) -> None:
    from forward.human_model import SEGMENT_JOINT
    from ioc.study.opensim_check import model_agreement

    found = call(model_agreement, exported["folder"], exported["ref"])
    assert found["bodies"] == len(SEGMENT_JOINT)
    assert found["total_mass_error_kg"] < 1e-9 and found["body_mass_error_kg"] < 1e-9
    assert found["local_centre_error_m"] < 1e-9 and found["centre_error_m"] < 1e-9
    assert found["marker_error_m"] < 1e-4


def test_every_body_carries_its_meshes_and_their_files_are_there(exported) -> None:
    from forward.human_model import SEGMENT_JOINT
    from ioc.outputs.opensim import GEOMETRY_DIR
    from ioc.study.opensim_check import geometry_files

    found = call(geometry_files, exported["folder"])
    assert set(found) == set(SEGMENT_JOINT)
    assert all(files for files in found.values()), found
    for body, files in found.items():
        for name in files:
            path = exported["folder"] / GEOMETRY_DIR / name
            assert path.is_file(), (body, name)
            triangles = int.from_bytes(path.read_bytes()[80:84], "little")
            assert triangles > 20 and path.stat().st_size == 84 + 50 * triangles, (body, name)
    assert sorted(p.name for p in (exported["folder"] / GEOMETRY_DIR).iterdir()) == \
        sorted(n for files in found.values() for n in files)


def test_opensim_ik_reproduces_our_ik(exported) -> None:
    from ioc.study.opensim_check import ik_agreement

    found = call(ik_agreement, exported["folder"], exported["ref"])
    assert found["lower_limb_coordinates"] == 15  # the pelvis's 3 rotations, 6 per leg
    assert found["lower_limb_max_rms_deg"] < 1.0, found
    assert found["median_rms_deg"] < 0.3
    assert found["marker_rms_difference_m"] < 1e-3


def test_opensim_id_reproduces_our_joint_moments(exported) -> None:
    from ioc.study.opensim_check import id_agreement

    found = call(id_agreement, exported["folder"], exported["ref"])
    assert found["moments"] == 12
    assert found["max_percent"] < 5.0, found
    # The plates carry the body: in stance the moments are large, not a near-zero agreement.
    assert found["largest_range_nm_per_kg"] > 1.0


def test_trc_and_grf_read_back_give_the_c3d_reference(exported, capsys) -> None:
    from ioc.study.opensim_check import read_back_command, round_trip

    code, c3d_out, _ = _run(["reference", "--subject", exported["subject"], "--json"], capsys)
    assert code == 0
    code, trc_out, err = _run([*read_back_command(exported["folder"]), "--json"], capsys)
    assert code == 0, err
    c3d, trc = json.loads(c3d_out), json.loads(trc_out)
    found = round_trip(c3d, trc)
    assert found["max_rom_difference_deg"] < 0.5
    assert found["marker_rms_median_difference_mm"] < 0.1
    assert {e["source"] for e in trc["events"]} == {"file"}
    # The plates came back: the feet are loaded and the pelvis residual stays small.
    assert trc["residual_frames"] > 0.5 * trc["cycle_frames"]
    assert trc["residual_force_rms_n"] < 0.1 * trc["body_weight_n"]


def test_a_simulated_gait_plays_on_the_exported_model(tmp_path: Path) -> None:
    from ioc.mocap.pipeline import build_reference
    from ioc.study.opensim_check import simulation_agreement

    folder = tmp_path / "gait"
    assert main(["export", "--subject", "s07", "--what", "simulation", "--out", str(folder)]) == 0
    found = call(simulation_agreement, folder)
    assert found["knots"] > 100
    # OpenSim's heel and toe frames sit where the solver applied its contact forces, which push.
    assert found["contact_point_gap_m"] < 1e-6
    assert found["min_vertical_force_n"] >= -1e-6
    weight_n = 9.81 * build_reference("s07").body_mass_kg
    assert 1.0 < found["peak_total_vertical_force_n"] / weight_n < 2.0


def test_a_gait_with_toes_plays_on_a_model_with_toes(tmp_path: Path) -> None:
    from forward.human_model import SEGMENT_JOINT
    from ioc.study.opensim_check import simulation_agreement

    folder = tmp_path / "gait"
    assert main(["export", "--subject", "s02", "--what", "simulation", "--model", "human-toes", "--contacts", "paper",
                 "--out", str(folder)]) == 0
    found = call(simulation_agreement, folder)
    assert found["bodies"] == len(SEGMENT_JOINT) + 2
    assert {"right_mtp_Z", "left_mtp_Z"} <= set(found["coordinates"])
    # The toes' pads, where the stance toes pushed, are where OpenSim's toes put them.
    assert found["contact_point_gap_m"] < 1e-6
    assert found["min_vertical_force_n"] >= -1e-6


def test_trc_keeps_missing_markers_missing(tmp_path: Path) -> None:
    from ioc.osim.files import read_trc, write_trc

    time_s = np.arange(5) / 100.0
    xyz = np.arange(15, dtype=float).reshape(5, 3) / 10.0
    xyz[2] = np.nan
    call(write_trc, tmp_path / "m.trc", time_s, 100.0, {"A": xyz, "B": xyz + 1.0}, "mm")
    read_time, rate, markers = call(read_trc, tmp_path / "m.trc")
    assert rate == 100.0 and np.allclose(read_time, time_s)
    assert np.isnan(markers["A"][2]).all() and np.isfinite(np.delete(markers["A"], 2, axis=0)).all()
    assert np.allclose(np.delete(markers["B"], 2, axis=0), np.delete(xyz + 1.0, 2, axis=0), atol=1e-9)


def test_opensim_trial_options_and_files_are_checked(exported, tmp_path: Path, capsys, monkeypatch) -> None:
    folder = exported["folder"]
    code, _, err = _run(["reference", "--subject", exported["subject"], "--grf", str(folder / "grf.mot")], capsys)
    assert code == 2 and "--grf come with an OpenSim trial: give it with --trc" in err
    own = ["--static", str(folder / "static.trc"), "--height", "1.7", "--mass", "60", "--sex", "m"]
    bad_events = tmp_path / "events.csv"
    bad_events.write_text("time_s,side,kind\n0.5,r,strike\n0.9,middle,off\n")
    code, _, err = _run(["reference", "--trc", str(folder / "markers.trc"), "--gait-events", str(bad_events), *own],
                        capsys)
    assert code == 2 and "line 3" in err and "'middle'" in err
    bad_grf = tmp_path / "grf.mot"
    bad_grf.write_text("name=x\nversion=1\nnRows=2\nnColumns=2\ninDegrees=no\nendheader\ntime\tfz\n0\t1\n0.01\t2\n")
    code, _, err = _run(["reference", "--trc", str(folder / "markers.trc"), "--grf", str(bad_grf), *own], capsys)
    assert code == 2 and "no ground reaction columns" in err and "fz" in err
    code, _, err = _run(["reference", "--trc", str(tmp_path / "absent.trc"), *own], capsys)
    assert code == 2 and "--trc" in err and "no such file" in err
    monkeypatch.setenv("IOC_CACHE_DIR", str(tmp_path / "cache-without-fits"))
    code, _, err = _run(["export", "--subject", exported["subject"], "--what", "fit", "--out", str(tmp_path / "x")],
                        capsys)
    assert code == 2 and "run `ioc fit --subject" in err and not (tmp_path / "x").exists()


def test_export_without_opensim_says_how_to_install_it(tmp_path: Path) -> None:
    script = ("import sys; sys.modules['opensim'] = None\n"
              "from ioc.cli.main import main\n"
              f"sys.exit(main(['export', '--subject', 's07', '--out', {str(tmp_path / 'out')!r}]))\n")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 2
    assert INSTALL_HINT in result.stderr
    assert not (tmp_path / "out").exists()


def test_opensim_stays_out_of_this_process_and_its_children(exported) -> None:
    # OpenSim's libcasadi and CasADi's share a name: here casadi must still load, in-process and in a child.
    import os

    import casadi

    assert "opensim" not in sys.modules
    assert "site-packages/opensim" not in os.environ.get("LD_LIBRARY_PATH", "")
    assert casadi.SX.sym("x").shape == (1, 1)
    child = subprocess.run([sys.executable, "-c", "import casadi, crocoddyl"], capture_output=True, text=True)
    assert child.returncode == 0, child.stderr
