"""retarget: what is done with a capture — fitting a skeleton to markers (IK), and what follows.

The public names are imported lazily (on first use), so that ``retarget --help`` and modules that need
only a part of the package do not pay for importing CasADi.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> module that defines it
_EXPORTS = {
    # marker IK (retarget.ik)
    "MarkerIK": "retarget.ik",
    "IKOptions": "retarget.ik",
    "IKResult": "retarget.ik",
    "MarkerMatch": "retarget.ik",
    "FrameSolution": "retarget.ik",
    "match_marker_names": "retarget.ik",
    # starting poses
    "rigid_fit": "retarget.ik_init",
    "root_dofs_from_transform": "retarget.ik_init",
    # the textbook solver (retarget.dls)
    "DLSResult": "retarget.dls",
    "solve_points": "retarget.dls",
    "drag_point": "retarget.dls",
    # CasADi model (retarget.symbolic)
    "forward_kinematics_sx": "retarget.symbolic",
    "marker_positions_sx": "retarget.symbolic",
    "marker_positions_function": "retarget.symbolic",
    "marker_jacobian_function": "retarget.symbolic",
    "ik_cost_function": "retarget.symbolic",
    "ik_step_function": "retarget.symbolic",
    # reports and metrics
    "build_report": "retarget.ik_report",
    "write_report": "retarget.ik_report",
    "plot_report": "retarget.ik_report",
    "load_marker_set": "retarget.markerset_file",
    "metrics": "retarget.metrics",
    # skeleton calibration
    "calibrate": "retarget.calibrate",
    "CalibrationOptions": "retarget.calibrate",
    "CalibrationResult": "retarget.calibrate",
    "save_subject": "retarget.calibrate",
    # retargeting
    "transfer": "retarget.transfer",
    "TransferOptions": "retarget.transfer",
    "TransferResult": "retarget.transfer",
    # keyframes
    "extract_keyframes": "retarget.keyframes",
    "KeyframeResult": "retarget.keyframes",
    # smoothing, batch, demo
    "lowpass_motion": "retarget.smoothing",
    "run_batch": "retarget.batch",
    "discover_clips": "retarget.batch",
    "run_demo": "retarget.demo",
}

__all__ = [
    "CalibrationOptions",
    "CalibrationResult",
    "DLSResult",
    "FrameSolution",
    "IKOptions",
    "IKResult",
    "KeyframeResult",
    "MarkerIK",
    "MarkerMatch",
    "TransferOptions",
    "TransferResult",
    "build_report",
    "calibrate",
    "discover_clips",
    "drag_point",
    "extract_keyframes",
    "forward_kinematics_sx",
    "ik_cost_function",
    "ik_step_function",
    "load_marker_set",
    "lowpass_motion",
    "marker_jacobian_function",
    "marker_positions_function",
    "marker_positions_sx",
    "match_marker_names",
    "metrics",
    "plot_report",
    "rigid_fit",
    "root_dofs_from_transform",
    "run_batch",
    "run_demo",
    "save_subject",
    "solve_points",
    "transfer",
    "write_report",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'retarget' has no attribute {name!r}")
    mod = importlib.import_module(module)
    # a module exported under its own name (``metrics``) is the module; ``transfer`` is the function
    value = getattr(mod, name, mod)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
