"""retarget: what is done with a capture — fitting a skeleton to markers (IK), and what follows.

The public names are imported lazily (on first use), so that ``retarget --help`` and modules that need
only a part of the package do not pay for importing CasADi.
"""

from __future__ import annotations

from mocap.lazy_exports import lazy_getattr

#: public name -> module that defines it
_EXPORTS = {
    # marker IK (retarget.ik)
    "MarkerIK": "retarget.ik",
    "IKOptions": "retarget.ik",
    "IKResult": "retarget.ik",
    "MarkerMatch": "retarget.ik",
    "FrameSolution": "retarget.ik",
    "match_marker_names": "retarget.ik",
    "rigid_fit": "retarget.ik",
    "root_dofs_from_transform": "retarget.ik",
    # the textbook solver (retarget.ik.dls)
    "DLSResult": "retarget.ik",
    "solve_points": "retarget.ik",
    "drag_point": "retarget.ik",
    # CasADi model (retarget.ik.symbolic)
    "forward_kinematics_sx": "retarget.ik",
    "marker_positions_sx": "retarget.ik",
    "marker_positions_function": "retarget.ik",
    "marker_jacobian_function": "retarget.ik",
    "ik_cost_function": "retarget.ik",
    "ik_step_function": "retarget.ik",
    # reports and metrics
    "build_report": "retarget.ik",
    "write_report": "retarget.ik",
    "plot_report": "retarget.ik",
    "load_marker_set": "mocap.markersets",
    "metrics": "retarget.metrics",
    # skeleton calibration
    "calibrate": "retarget.calibration",
    "CalibrationOptions": "retarget.calibration",
    "CalibrationResult": "retarget.calibration",
    "save_subject": "retarget.calibration",
    # retargeting
    "transfer": "retarget.motion_transfer",
    "TransferOptions": "retarget.motion_transfer",
    "TransferResult": "retarget.motion_transfer",
    # keyframes
    "extract_keyframes": "retarget.keyframes",
    "KeyframeResult": "retarget.keyframes",
    # smoothing, batch, demo
    "lowpass_motion": "mocap.filtering",
    "run_batch": "retarget.pipeline",
    "discover_clips": "retarget.pipeline",
    "run_demo": "retarget.pipeline",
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


__getattr__ = lazy_getattr('retarget', _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
