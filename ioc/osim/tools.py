"""Setup files of OpenSim's IK and ID tools, its external loads, and running those tools.

The setups name their files relative to their own folder; `run_tool` runs a setup from there,
as OpenSim's GUI and `opensim-cmd run-tool` do.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

from ioc.osim import require_opensim

# The coordinates no marker observes are held by a task at their neutral value (as our IK locks them).
_HELD_COORDINATE_WEIGHT = 1e3


def ground_force_prefix(side: str) -> str:
    """The column prefix of one foot's wrench in grf.mot ('right_' -> right_ground_force_vx, ...)."""
    return f"{side}_"


def write_external_loads(path: Path, grf_file: str, feet: dict[str, str]) -> None:
    """external_loads.xml: each foot's ground wrench (columns of grf_file) applied to its body."""
    osim = require_opensim()
    loads = osim.ExternalLoads()
    loads.setName("ground_reactions")
    for side, body in feet.items():
        force = osim.ExternalForce()
        force.setName(f"{side}_ground_reaction")
        force.set_applied_to_body(body)
        force.set_force_expressed_in_body("ground")
        force.set_point_expressed_in_body("ground")
        prefix = ground_force_prefix(side)
        force.set_force_identifier(f"{prefix}ground_force_v")
        force.set_point_identifier(f"{prefix}ground_force_p")
        force.set_torque_identifier(f"{prefix}ground_torque_")
        force.set_data_source_name(grf_file)
        loads.cloneAndAppend(force)
    loads.setDataFileName(grf_file)
    loads.printToXML(str(path))


def write_ik_setup(path: Path, model_file: str, marker_file: str, output_file: str,
                   time_range_s: tuple[float, float], marker_weights: dict[str, float],
                   held_coordinates: tuple[str, ...]) -> None:
    """ik_setup.xml: OpenSim's InverseKinematicsTool on our model and markers, with our weights."""
    osim = require_opensim()
    tool = osim.InverseKinematicsTool()
    tool.setName("ik")
    tool.set_model_file(model_file)
    tool.setMarkerDataFileName(marker_file)
    tool.setOutputMotionFileName(output_file)
    tool.set_results_directory(".")
    tool.setStartTime(time_range_s[0])
    tool.setEndTime(time_range_s[1])
    tool.set_accuracy(1e-6)
    tool.set_report_marker_locations(False)
    tasks = tool.getIKTaskSet()
    for name, weight in marker_weights.items():
        task = osim.IKMarkerTask()
        task.setName(name)
        task.setApply(True)
        task.setWeight(float(weight))
        tasks.cloneAndAppend(task)
    for name in held_coordinates:
        task = osim.IKCoordinateTask()
        task.setName(name)
        task.setApply(True)
        task.setValueType(osim.IKCoordinateTask.ManualValue)
        task.setValue(0.0)
        task.setWeight(_HELD_COORDINATE_WEIGHT)
        tasks.cloneAndAppend(task)
    tool.printToXML(str(path))


def write_id_setup(path: Path, model_file: str, coordinates_file: str, external_loads_file: str,
                   output_file: str, time_range_s: tuple[float, float]) -> None:
    """id_setup.xml: OpenSim's InverseDynamicsTool on ik.mot with the ground reactions, unfiltered."""
    osim = require_opensim()
    tool = osim.InverseDynamicsTool()
    tool.setName("id")
    tool.setModelFileName(model_file)
    tool.setCoordinatesFileName(coordinates_file)
    tool.setExternalLoadsFileName(external_loads_file)
    # ik.mot is already filtered (6 Hz, as the markers and forces were): filtering again would
    # make OpenSim's moments differ from ours for a reason that is not the dynamics.
    tool.setLowpassCutoffFrequency(-1.0)
    tool.setStartTime(time_range_s[0])
    tool.setEndTime(time_range_s[1])
    tool.setResultsDir(".")
    tool.setOutputGenForceFileName(output_file)
    excluded = osim.ArrayStr()
    excluded.append("Muscles")
    tool.setExcludedForces(excluded)
    tool.printToXML(str(path))


@contextlib.contextmanager
def _working_directory(folder: Path):
    previous = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(previous)


@contextlib.contextmanager
def _stdout_on_stderr():
    """Send what C++ prints on stdout to stderr: the tools print the model's summary there."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def run_tool(setup: Path) -> None:
    """Run an IK or ID setup file with OpenSim, from the setup's folder."""
    osim = require_opensim()
    setup = Path(setup).resolve()
    kind = osim.InverseKinematicsTool if "InverseKinematicsTool" in setup.read_text() else osim.InverseDynamicsTool
    with _working_directory(setup.parent), _stdout_on_stderr():
        tool = kind(setup.name)
        if not tool.run():
            raise RuntimeError(f"OpenSim's {kind.__name__} failed on {setup}")
