"""A subject's trial files, whatever their format: a c3d, or an OpenSim .trc with its companions."""

from __future__ import annotations

from pathlib import Path

from ioc.mocap.c3d import Trial, read_trial as read_c3d
from ioc.mocap.marker_map import MarkerMap


def read_trial(path: Path, require_events: bool = True, marker_map: MarkerMap | None = None) -> Trial:
    """A c3d file (`ioc.mocap.c3d`) or an OpenSim .trc (`ioc.mocap.opensim_trial`) as a Trial."""
    if Path(path).suffix.lower() == ".trc":
        from ioc.mocap.opensim_trial import read_opensim_trial

        return read_opensim_trial(Path(path), require_events, marker_map)
    return read_c3d(Path(path), require_events, marker_map)


def trial_files(path: Path) -> list[Path]:
    """The files a trial is read from: the c3d, or the .trc with the ground reactions and events beside it."""
    if Path(path).suffix.lower() != ".trc":
        return [Path(path)]
    from ioc.mocap.opensim_trial import EVENTS_SUFFIX, GRF_SUFFIX, companion

    return [Path(path)] + [p for p in (companion(path, GRF_SUFFIX), companion(path, EVENTS_SUFFIX)) if p.is_file()]
