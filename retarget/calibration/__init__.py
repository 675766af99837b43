"""Skeleton calibration: segment lengths and marker offsets from a static or range-of-motion trial.

- :mod:`~retarget.calibration.solve` — :func:`calibrate`; :mod:`~retarget.calibration.options` — its
  options and result; :mod:`~retarget.calibration.subject_file` — the calibrated subject as a rig file;
- :mod:`~retarget.calibration.model` — the subject model (scales, offsets) and what the data determine;
  :mod:`~retarget.calibration.joint_solver` — the joint problem (poses, scales, offsets) and its solvers;
- :mod:`~retarget.calibration.report` — the report: σ of every length and offset, warnings;
- :mod:`~retarget.calibration.frames` — static or moving trial, which frames, the starting scale;
- :mod:`~retarget.calibration.poses` — starting poses for the chosen frames;
- :mod:`~retarget.calibration.posture` — the posture the subject holds at the start, as a prior.
"""

from retarget.calibration.options import CalibrationOptions, CalibrationResult
from retarget.calibration.posture import ReferencePosture, rig_reference_posture
from retarget.calibration.solve import calibrate
from retarget.calibration.subject_file import save_subject, subject_rig_dict

__all__ = [
    "CalibrationOptions",
    "CalibrationResult",
    "ReferencePosture",
    "calibrate",
    "rig_reference_posture",
    "save_subject",
    "subject_rig_dict",
]
