"""`ioc view`: one self-contained HTML file of a gait cycle, opened offline in any current browser.

The scene is meshcat's (three.js): its viewer script is inlined and the scene is its own
commands (msgpack), so the file needs no server and loads nothing from the network. The
subject's meshes (`forward.human_visuals`) walk twice: on the reference's IK and on the
simulated gait, beside it or overlaid. The recorded markers, the plates' forces and the
simulated contact forces (arrows at their points of application) play with them; a timeline
coloured by phase, play/pause, speed and side/front/top cameras are plain HTML around it, and
`gait.html#t=0.42` opens paused at 0.42 s into the cycle.
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ioc.outputs.figures import PHASE_COLOURS
from ioc.storage.atomic import write_file

FPS = 50
NEWTONS_PER_M = 1000.0  # force arrows: 1 m of arrow per kN
SIMULATED_AHEAD_M = 1.6  # side by side: the simulated walker this far ahead (a side view shows both apart)
CAMERA_DISTANCE_M = 3.5
_REFERENCE_RGB, _SIMULATED_RGB = 0xD8C3A5, 0x5B8FD6
_HIDDEN = 1e-6  # a zero-force arrow's scale: three.js cannot invert a matrix of scale 0


@dataclass
class Walker:
    """One animated gait: configurations of `model` on the cycle's clock and forces at their points (world)."""

    model: object  # the pin.Model the configurations are of
    time_s: np.ndarray  # (T,) from the cycle's start
    q: np.ndarray  # (T, nq)
    forces_n: dict[str, np.ndarray]  # name -> (T, 3), 0 where nothing pushes
    points_m: dict[str, np.ndarray]  # name -> (T, 3) where each force acts


def reference_walker(ref) -> Walker:
    """The reference's IK over the cycle and the plates' forces at their centres of pressure."""
    idx = np.flatnonzero(ref.cycle_mask())
    forces, points = {}, {}
    for side, load in ref.grf.items():
        measured = np.asarray(load["measured"])[idx]
        forces[side] = np.where(measured[:, None], np.nan_to_num(load["force_n"][idx]), 0.0)
        points[side] = np.nan_to_num(load["cop_m"][idx])
    return Walker(ref.model(), ref.time_s[idx] - ref.time_s[idx[0]], ref.q[idx], forces, points)


def simulated_walker(model, solution) -> Walker:
    """The solution's knots (an impulse knot's twin running knot kept) and its contact forces at their frames."""
    import pinocchio as pin

    keep = solution.mask("running", "terminal")
    q = solution.q()[keep]
    data = model.createData()
    points = {name: np.zeros((len(q), 3)) for name in solution.forces_n}
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for name in points:
            points[name][k] = data.oMf[model.getFrameId(name)].translation
    forces = {name: np.nan_to_num(f[keep]) for name, f in solution.forces_n.items()}
    return Walker(model, solution.time_s[keep], q, forces, points)


def nearest_frames(time_s: np.ndarray, grid_s: np.ndarray) -> np.ndarray:
    """For each time of the grid, the index of the nearest sample (clamped to the walker's span)."""
    right = np.clip(np.searchsorted(time_s, grid_s), 1, len(time_s) - 1)
    left = right - 1
    return np.where(np.abs(time_s[left] - grid_s) <= np.abs(time_s[right] - grid_s), left, right)


class _Recorder:
    """A meshcat window that keeps each command's bytes instead of sending them to a server."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


def _arrow_frame(point: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, list[float]]:
    """A unit cylinder's (along y) placement and scale drawing `force` from `point`."""
    length = float(np.linalg.norm(force)) / NEWTONS_PER_M
    if length < 1e-4:
        return np.eye(4), [_HIDDEN] * 3
    axis = force / np.linalg.norm(force)
    y = np.array([0.0, 1.0, 0.0])
    v, c = np.cross(y, axis), float(y @ axis)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    rotation = np.eye(3) + vx + vx @ vx / (1.0 + c) if c > -1 + 1e-9 else np.diag([1.0, -1.0, -1.0])
    frame = np.eye(4)
    frame[:3, :3], frame[:3, 3] = rotation, point + 0.5 * length * axis
    return frame, [1.0, length, 1.0]


def build_scene(meshes, walkers: dict[str, Walker], markers_m: dict[str, np.ndarray],
                marker_time_s: np.ndarray, duration_s: float) -> list[bytes]:
    """meshcat's commands drawing the meshes of each walker, markers and force arrows, with their animation."""
    import warnings

    import pinocchio as pin

    with warnings.catch_warnings():  # meshcat imports its (unused here) server, on a deprecated pyzmq module
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.geometry as g
        from meshcat.animation import Animation

    from forward.human_visuals import mesh_placements

    recorder = _Recorder()
    vis = meshcat.Visualizer(window=recorder)
    vis["/Axes"].set_property("visible", False)
    grid = np.arange(int(np.floor(duration_s * FPS)) + 1) / FPS
    anim = Animation(default_framerate=FPS)
    colours = {"reference": _REFERENCE_RGB, "simulated": _SIMULATED_RGB}
    for name, walker in walkers.items():
        material = g.MeshLambertMaterial(color=colours[name], opacity=0.75 if name == "simulated" else 1.0,
                                         transparent=name == "simulated")
        for mesh in meshes:
            vis[name][mesh.name].set_object(g.TriangularMeshGeometry(mesh.vertices_m.astype(np.float32),
                                                                     mesh.faces.astype(np.uint32)), material)
        arrow = g.MeshLambertMaterial(color=0xC0392B if name == "reference" else 0x1F4E96)
        for force in walker.forces_n:
            vis[name]["forces"][force].set_object(g.Cylinder(1.0, 0.015), arrow)
        model, data = walker.model, walker.model.createData()
        frames = nearest_frames(walker.time_s, grid)
        for k, f in enumerate(frames):
            pin.forwardKinematics(model, data, walker.q[f])
            with anim.at_frame(vis, k) as frame:
                for mesh, placement in zip(meshes, mesh_placements(model, data, meshes)):
                    frame[name][mesh.name].set_transform(placement)
                for force, values in walker.forces_n.items():
                    placement, scale = _arrow_frame(walker.points_m[force][f], values[f])
                    frame[name]["forces"][force].set_transform(placement)
                    frame[name]["forces"][force].set_property("scale", "vector3", scale)
    marker = g.MeshLambertMaterial(color=0xFF7F0E)
    frames = nearest_frames(marker_time_s, grid)
    for label, xyz in markers_m.items():
        vis["markers"][label].set_object(g.Sphere(0.012), marker)
        for k, f in enumerate(frames):
            seen = bool(np.all(np.isfinite(xyz[f])))
            with anim.at_frame(vis, k) as frame:
                frame["markers"][label].set_transform(_translation(xyz[f] if seen else np.zeros(3)))
                frame["markers"][label].set_property("visible", "boolean", seen)
    vis.set_animation(anim, play=True)
    return recorder.commands


def _translation(p: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = p
    return out


def view_settings(ref, walkers: dict[str, Walker], duration_s: float, title: str) -> dict:
    """What the page's controls need: duration, phases on the cycle's clock, the walkers' centre, the offset."""
    start = float(ref.time_s[np.flatnonzero(ref.cycle_mask())[0]])
    phases = [{"name": p["name"], "start_s": max(0.0, p["start_s"] - start),
               "end_s": min(duration_s, p["end_s"] - start), "colour": PHASE_COLOURS[i % len(PHASE_COLOURS)]}
              for i, p in enumerate(ref.phases)]
    pelvis = walkers["reference"].q[:, :3]
    progression = 1.0 if pelvis[-1, 0] >= pelvis[0, 0] else -1.0
    ahead = SIMULATED_AHEAD_M if "simulated" in walkers else 0.0
    return {"title": title, "duration_s": duration_s, "phases": phases, "fps": FPS,
            "centre_m": [float(pelvis[:, 0].mean()) + 0.5 * progression * ahead, float(pelvis[:, 1].mean()), 0.9],
            "beside_m": SIMULATED_AHEAD_M, "progression": progression, "camera_distance_m": CAMERA_DISTANCE_M,
            "walkers": list(walkers), "newtons_per_m": NEWTONS_PER_M}


def write_view(path: Path, commands: list[bytes], settings: dict) -> Path:
    """The HTML page (meshcat's script inlined, the scene's commands as base64), written via a temporary file."""
    from importlib.resources import files

    viewer_js = (files("meshcat") / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    page = (files("ioc.outputs") / "viewer_page.html").read_text(encoding="utf-8")
    scene = json.dumps([base64.b64encode(c).decode("ascii") for c in commands])
    # A "</script>" inside inlined code would end the script element early.
    html = (page.replace("{{title}}", settings["title"])
            .replace("{{meshcat_js}}", viewer_js.replace("</script>", "<\\/script>"))
            .replace("{{scene}}", scene)
            .replace("{{settings}}", json.dumps(settings)))
    write_file(path, lambda tmp: tmp.write_text(html, encoding="utf-8"))
    return Path(path)


def write_gait_view(path: Path, ref, model, solution=None, title: str = "") -> Path:
    """`ioc view`'s page: the reference (and, given a solution on `model`, the simulated gait) of one trial."""
    from forward.human_visuals import segment_meshes
    from ioc.mocap.scaling import SubjectModel
    from ioc.outputs.opensim import reference_markers

    meshes = segment_meshes(SubjectModel.from_dict(ref.subject_model).parameters)
    walkers = {"reference": reference_walker(ref)}
    if solution is not None:
        walkers["simulated"] = simulated_walker(model, solution)
    duration = min(float(w.time_s[-1]) for w in walkers.values())
    idx = np.flatnonzero(ref.cycle_mask())
    markers = {name: xyz[idx] for name, xyz in reference_markers(ref).items()}
    commands = build_scene(meshes, walkers, markers, ref.time_s[idx] - ref.time_s[idx[0]], duration)
    title = title or f"{ref.subject} {ref.trial}"
    if ref.held_segments:  # the reference's trunk or arms move by the cohort's pattern: say so on the page
        title += f" (no marker on the {', '.join(g.replace('_', ' ') for g in ref.held_segments)}: the cohort's motion)"
    return write_view(path, commands, view_settings(ref, walkers, duration, title))
