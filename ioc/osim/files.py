"""OpenSim's data files, written and read by OpenSim's own adapters: .trc markers, .mot/.sto tables.

Positions, forces and moments cross the boundary through `to_opensim` / `from_opensim`: the
files hold OpenSim's Y-up ground frame, the toolkit keeps its z-up world.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ioc.errors import DataFileError
from ioc.osim import from_opensim, require_opensim, to_opensim

_TRC_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


def write_trc(path: Path, time_s: np.ndarray, rate_hz: float, markers_m: dict[str, np.ndarray],
              units: str = "mm") -> None:
    """Markers (world, metres, NaN where missing) as an OpenSim .trc in the given units."""
    osim = require_opensim()
    scale = 1.0 / _TRC_UNITS[units]
    names = list(markers_m)
    table = osim.TimeSeriesTableVec3()
    table.setColumnLabels(names)
    positions = {name: to_opensim(markers_m[name]) * scale for name in names}
    for t, time in enumerate(time_s):
        row = osim.RowVectorVec3(len(names))
        for k, name in enumerate(names):
            row[k] = osim.Vec3(*positions[name][t])
        table.appendRow(float(time), row)
    rate = rate_hz
    for key, value in (("DataRate", f"{rate:g}"), ("CameraRate", f"{rate:g}"), ("Units", units),
                       ("OrigDataRate", f"{rate:g}"), ("OrigDataStartFrame", "1"),
                       ("OrigNumFrames", str(len(time_s)))):
        table.addTableMetaDataString(key, value)
    osim.TRCFileAdapter.write(table, str(path))
    # OpenSim heads the file with the absolute path it was written to (a staging folder here).
    text = Path(path).read_text().split("\n", 1)
    Path(path).write_text(text[0].rsplit("\t", 1)[0] + f"\t{Path(path).name}\n" + text[1])


def read_trc(path: Path) -> tuple[np.ndarray, float, dict[str, np.ndarray]]:
    """Times, rate and markers (world frame, metres, NaN where missing) of an OpenSim .trc."""
    osim = require_opensim()
    try:
        table = osim.TimeSeriesTableVec3(str(path))
    except RuntimeError as exc:
        raise DataFileError(f"{path}: OpenSim cannot read this .trc file: {exc}") from None
    units = table.getTableMetaDataString("Units").strip() if table.hasTableMetaDataKey("Units") else "m"
    if units not in _TRC_UNITS:
        raise DataFileError(f"{path}: marker units {units!r}; expected one of {', '.join(_TRC_UNITS)}")
    flattened = table.flatten()  # kept alive: getMatrix() is a view into it
    flat = flattened.getMatrix().to_numpy().reshape(table.getNumRows(), -1, 3)
    flat = from_opensim(flat * _TRC_UNITS[units])
    names = list(table.getColumnLabels())
    time_s = np.array(table.getIndependentColumn())
    rate = float(table.getTableMetaDataString("DataRate")) if table.hasTableMetaDataKey("DataRate") else \
        1.0 / float(np.median(np.diff(time_s)))
    return time_s, rate, {name: flat[:, k] for k, name in enumerate(names)}


def write_table(path: Path, time_s: np.ndarray, columns: dict[str, np.ndarray], name: str,
                in_degrees: bool | None = None) -> None:
    """Columns of numbers as an OpenSim .mot/.sto table (OpenSim's STO writer, version 1 header)."""
    osim = require_opensim()
    table = osim.TimeSeriesTable()
    table.setColumnLabels(list(columns))
    matrix = np.column_stack([np.asarray(v, float) for v in columns.values()])
    for t, time in enumerate(time_s):
        table.appendRow(float(time), osim.RowVector(matrix[t].tolist()))
    table.addTableMetaDataString("name", name)
    if in_degrees is not None:
        table.addTableMetaDataString("inDegrees", "yes" if in_degrees else "no")
    osim.STOFileAdapter.write(table, str(path))


def read_table(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """Times, columns and whether the rotations are in degrees, of a .mot/.sto file."""
    osim = require_opensim()
    try:
        table = osim.TimeSeriesTable(str(path))
    except RuntimeError as exc:
        raise DataFileError(f"{path}: OpenSim cannot read this table: {exc}") from None
    matrix = table.getMatrix().to_numpy()
    degrees = table.hasTableMetaDataKey("inDegrees") and table.getTableMetaDataString("inDegrees").strip() == "yes"
    labels = list(table.getColumnLabels())
    return np.array(table.getIndependentColumn()), {n: matrix[:, k] for k, n in enumerate(labels)}, degrees
