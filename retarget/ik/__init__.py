"""Marker-based inverse kinematics and the seed's damped least squares.

- :mod:`~retarget.ik.solver` — :class:`MarkerIK`, one problem per (skeleton, marker set), a bounded
  Levenberg–Marquardt loop on compiled CasADi functions;
  :mod:`~retarget.ik.options` (:class:`IKOptions`), :mod:`~retarget.ik.result`
  (:class:`IKResult`), :mod:`~retarget.ik.status` (per-frame status codes);
- :mod:`~retarget.ik.symbolic` — the CasADi model: forward kinematics, marker positions, the
  objective and the normal equations; :mod:`~retarget.ik.codegen` — compiling it to C and caching;
- :mod:`~retarget.ik.initial_pose` — Kabsch root fit; :mod:`~retarget.ik.nlp` — IPOPT/SQP back ends;
- :mod:`~retarget.ik.matching` — which capture column is which marker;
- :mod:`~retarget.ik.report` — the fit report and its plots;
- :mod:`~retarget.ik.point_ik` — IK on points of a skeleton (foot contacts, end effectors);
- :mod:`~retarget.ik.dls` — the textbook pseudo-inverse / damped least-squares solver.
"""

from retarget.ik.dls import DLSResult, drag_point, solve_points
from retarget.ik.initial_pose import rigid_fit, root_dofs_from_transform
from retarget.ik.matching import MarkerMatch, match_marker_names
from retarget.ik.options import METHODS, IKOptions
from retarget.ik.report import build_report, plot_report, write_report
from retarget.ik.result import FrameSolution, IKResult
from retarget.ik.solver import MarkerIK
from retarget.ik.status import STATUS_NAMES
from retarget.ik.symbolic import (
    forward_kinematics_sx,
    ik_cost_function,
    ik_step_function,
    marker_jacobian_function,
    marker_positions_function,
    marker_positions_sx,
)

__all__ = [
    "METHODS",
    "STATUS_NAMES",
    "DLSResult",
    "FrameSolution",
    "IKOptions",
    "IKResult",
    "MarkerIK",
    "MarkerMatch",
    "build_report",
    "drag_point",
    "forward_kinematics_sx",
    "ik_cost_function",
    "ik_step_function",
    "marker_jacobian_function",
    "marker_positions_function",
    "marker_positions_sx",
    "match_marker_names",
    "plot_report",
    "rigid_fit",
    "root_dofs_from_transform",
    "solve_points",
    "write_report",
]
