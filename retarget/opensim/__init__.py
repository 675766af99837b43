"""Fitting with the user's own OpenSim model: OpenSim's IK problem (same model, same setup, same
coordinates) solved with compiled CasADi code.

Imports only :mod:`mocap`, CasADi and numpy, so it stays independent of the rest of ``retarget``.
"""

from retarget.opensim.fit import errors_path_for, fit_opensim, report, select_times
from retarget.opensim.ik import IKResult, OpenSimIK, SolverOptions
from retarget.opensim.output import (
    coordinate_table,
    marker_errors_text,
    write_marker_errors,
    write_motion,
)
from retarget.opensim.scale import ScaleResult, scale_opensim
from retarget.opensim.scale_setup import ScaleSetup, read_scale_setup
from retarget.opensim.setup import (
    CoordinateTask,
    IKSetup,
    parse_ik_setup,
    read_ik_setup,
)
from retarget.opensim.symbolic import (
    fk_function,
    full_coordinates_sx,
    model_sx,
    piecewise_sx,
)

__all__ = [
    "CoordinateTask",
    "IKResult",
    "IKSetup",
    "OpenSimIK",
    "ScaleResult",
    "ScaleSetup",
    "SolverOptions",
    "coordinate_table",
    "errors_path_for",
    "fit_opensim",
    "fk_function",
    "full_coordinates_sx",
    "marker_errors_text",
    "model_sx",
    "parse_ik_setup",
    "piecewise_sx",
    "read_ik_setup",
    "read_scale_setup",
    "report",
    "scale_opensim",
    "select_times",
    "write_marker_errors",
    "write_motion",
]
