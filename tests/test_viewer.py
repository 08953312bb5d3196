"""`ioc view`: one HTML file that a real browser renders offline, at the time its URL asks for."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
# .ci/run installs chromium and sets this, so that in CI a missing browser fails instead of skipping.
REQUIRE_BROWSER = os.environ.get("IOC_REQUIRE_BROWSER") == "1"


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("view") / "s02.html"
    run = subprocess.run([sys.executable, "-m", "ioc", "view", "--subject", "s02", "--out", str(out)],
                         capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr
    assert f"wrote {out}" in run.stderr
    return out


def _settings(page: Path) -> dict:
    match = re.search(r"const settings = (\{.*?\});\n", page.read_text(encoding="utf-8"))
    return json.loads(match.group(1))


def test_the_page_is_one_file_with_both_gaits_and_the_eight_phases(page) -> None:
    assert page.stat().st_size <= 15e6
    assert not page.with_name(page.name + ".tmp").exists()
    settings = _settings(page)
    assert settings["walkers"] == ["reference", "simulated"]
    phases = settings["phases"]
    assert len(phases) == 8
    assert phases[0]["start_s"] == 0.0 and phases[-1]["end_s"] == pytest.approx(settings["duration_s"], abs=0.02)
    assert all(a["end_s"] == pytest.approx(b["start_s"], abs=1e-9) for a, b in zip(phases, phases[1:]))
    text = page.read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)


def test_the_meshes_sit_on_the_model_and_scale_with_their_segment() -> None:
    import pinocchio as pin

    from forward.human_model import SEGMENT_JOINT, ModelParameters, build_human_model, default_contact_points
    from forward.human_visuals import mesh_placements, segment_meshes

    params = ModelParameters(1.75, 70.0, contact_points_m=default_contact_points(1.75))
    model = build_human_model(params)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    meshes = segment_meshes(params)
    # Every segment carries a mesh (the clavicles a bone to the shoulder: HumanLoader ships none for them).
    assert {m.segment for m in meshes} == set(SEGMENT_JOINT)
    world = {m.name: m.vertices_m @ T[:3, :3].T + T[:3, 3] for m, T in zip(meshes, mesh_placements(model, data, meshes))}
    # The sole of the foot mesh is where the model's heel contact point is: the floor the solver sees.
    heel = data.oMf[model.getFrameId("right_heel")].translation
    assert world["right_foot_0"][:, 2].min() == pytest.approx(heel[2], abs=0.01)
    # Standing upright (z up): the head's top about the subject's height above the soles.
    assert world["middle_head_0"][:, 2].max() - world["right_foot_0"][:, 2].min() == pytest.approx(1.75, rel=0.05)
    longer = ModelParameters(1.75, 70.0, segment_scales={"right_shank": [1.0, 1.3, 1.0]})
    shank = {m.name: m for m in segment_meshes(longer)}["right_lowerleg_0"]
    plain = {m.name: m for m in meshes}["right_lowerleg_0"]
    span = np.ptp(shank.vertices_m, axis=0) / np.ptp(plain.vertices_m, axis=0)
    assert span == pytest.approx([1.0, 1.3, 1.0])


def _chromium(page: Path, time_s: float, out: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [BROWSER, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--window-size=1000,700", "--virtual-time-budget=8000",
         # No background traffic of the browser's own, so that the net log holds only the page's requests.
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-pings",
         "--disable-domain-reliability", "--no-first-run", f"--user-data-dir={out.parent / 'profile'}",
         *extra, f"{page.resolve().as_uri()}#t={time_s}"],
        capture_output=True, text=True, timeout=180, check=False)


@pytest.mark.skipif(BROWSER is None and not REQUIRE_BROWSER, reason="no chromium (apt-get install chromium)")
def test_a_real_browser_renders_the_gait_offline_at_the_asked_times(page, tmp_path) -> None:
    from matplotlib.image import imread

    assert BROWSER is not None, "IOC_REQUIRE_BROWSER=1 but no chromium on PATH"
    shots = {}
    for time_s in (0.1, 0.6):
        shot = tmp_path / f"t{time_s}.png"
        run = _chromium(page, time_s, shot, f"--screenshot={shot}")
        assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
        shots[time_s] = imread(shot)[:, :, :3]
    for image in shots.values():
        scene = image[:600]  # above the control bar
        colours = np.unique((scene * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 500, len(colours)  # shaded meshes, not a blank or one-colour canvas
        skin = np.all(np.abs(scene - np.array([0xD8, 0xC3, 0xA5]) / 255) < 0.2, axis=2)
        assert skin.mean() > 0.002  # the reference walker is in view
    moved = np.abs(shots[0.1] - shots[0.6]).max(axis=2) > 0.1
    assert moved[:600].mean() > 0.005  # the two times show different poses
    log = tmp_path / "net.json"
    dom = _chromium(page, 0.6, log, "--dump-dom", f"--log-net-log={log}")
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert re.search(r'id="clock"[^>]*>0\.600 s<', dom.stdout), "the page did not open at #t=0.6"
    assert _page_requests(log) == []
    # The log catches what a page asks the network for: a page with one remote image shows it.
    control = tmp_path / "control.html"
    control.write_text('<html><body><img src="http://example.invalid/x.png"></body></html>')
    _chromium(control, 0.0, tmp_path / "control.json", "--dump-dom", f"--log-net-log={tmp_path / 'control.json'}")
    assert _page_requests(tmp_path / "control.json") == ["http://example.invalid/x.png"]


def _page_requests(net_log: Path) -> list[str]:
    """The remote URLs the page asked for: requests the browser makes itself have no origin as initiator."""
    text = net_log.read_text()
    try:
        log = json.loads(text)
    except json.JSONDecodeError:  # a log the browser did not close
        log = json.loads(text.rstrip().rstrip(",") + "]}")
    start = log["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
    starts = [e.get("params", {}) for e in log["events"] if e["type"] == start]
    return sorted({p["url"] for p in starts if p.get("initiator") != "not an origin"
                   and re.match(r"(https?|wss?|ftp)://", p.get("url", ""))})


def test_a_page_of_a_cached_gait_says_when_it_was_solved(page, tmp_path) -> None:
    again = tmp_path / "again.html"
    run = subprocess.run([sys.executable, "-m", "ioc", "view", "--subject", "s02", "--out", str(again)],
                         capture_output=True, text=True, timeout=900, check=False)
    assert run.returncode == 0, run.stderr
    assert re.search(r"the gait read from the cache, solved \d{4}-\d\d-\d\d \d\d:\d\d UTC \(\d+ FDDP iterations",
                     run.stderr), run.stderr
