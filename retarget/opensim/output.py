"""Writing IK results as OpenSim writes them: the motion (``.mot``) and the marker-error table
(``_ik_marker_errors.sto``).

The ``.mot`` holds every coordinate of the model under its OpenSim name, in model order, rotational
coordinates in degrees and the others (translational; coupled, such as the patella's angle) in
their model units, with ``inDegrees=yes`` — as OpenSim's InverseKinematicsTool writes it. The error
table has OpenSim's columns ``total_squared_error`` (m², the sum over the markers seen),
``marker_error_RMS`` and ``marker_error_max`` (m), with ``inDegrees=no``.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.io import mot
from mocap.osim.model import OsimModel
from retarget.opensim.ik import IKResult

__all__ = ["coordinate_table", "marker_errors_text", "write_marker_errors", "write_motion"]


def coordinate_table(model: OsimModel, result: IKResult) -> mot.CoordinateTable:
    """The result as a :class:`mocap.io.mot.CoordinateTable` (radians inside, degrees when written)."""
    rate = float(1.0 / np.median(np.diff(result.times))) if len(result.times) > 1 else float("nan")
    return mot.CoordinateTable(names=model.coordinate_names, values=result.q, times=result.times, rate=rate,
                               is_translation=~model.is_rotational, name="Coordinates")


def write_motion(model: OsimModel, result: IKResult, path: str | Path) -> None:
    """Write the ``.mot`` (atomically)."""
    mot.write(coordinate_table(model, result), path, in_degrees=True)


def marker_errors_text(result: IKResult) -> str:
    F = len(result.times)
    head = ["Model Marker Errors from IK", "version=1", f"nRows={F}", "nColumns=4", "inDegrees=no", "endheader",
            "time\ttotal_squared_error\tmarker_error_RMS\tmarker_error_max"]
    buf = io.StringIO()
    if F:
        table = np.column_stack([result.times, result.total_squared_error, result.rms, result.max])
        np.savetxt(buf, table, fmt="%.10g", delimiter="\t")
    return "\n".join(head) + "\n" + buf.getvalue()


def write_marker_errors(result: IKResult, path: str | Path) -> None:
    """Write OpenSim's marker-error table (atomically)."""
    atomic_write_text(path, marker_errors_text(result))
