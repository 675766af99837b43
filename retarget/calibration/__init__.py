"""Skeleton calibration: segment lengths and marker offsets from a static or range-of-motion trial.

- :mod:`~retarget.calibration.solve` — :func:`calibrate`, its options, result and the subject file;
- :mod:`~retarget.calibration.model` — the joint problem (poses, scales, offsets) and its solver;
- :mod:`~retarget.calibration.frames` — static or moving trial, which frames, the starting scale;
- :mod:`~retarget.calibration.poses` — starting poses for the chosen frames;
- :mod:`~retarget.calibration.posture` — the posture the subject holds at the start, as a prior.
"""

from retarget.calibration.posture import ReferencePosture, rig_reference_posture
from retarget.calibration.solve import (
    CalibrationOptions,
    CalibrationResult,
    calibrate,
    save_subject,
    subject_rig_dict,
)

__all__ = [
    "CalibrationOptions",
    "CalibrationResult",
    "ReferencePosture",
    "calibrate",
    "rig_reference_posture",
    "save_subject",
    "subject_rig_dict",
]
