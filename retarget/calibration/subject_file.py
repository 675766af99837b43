"""A calibrated subject written as a rig file (the built-in rigs' JSON format, loadable by
:func:`mocap.rigs.load_rig`)."""

from __future__ import annotations

import json

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.rigs import Site, rig_to_dict
from retarget.calibration.options import CalibrationResult

__all__ = ["save_subject", "subject_rig_dict"]


# --- writing the subject -------------------------------------------------------------------------
def subject_rig_dict(result: CalibrationResult, *, sites=(), description: str = "",
                     meta: dict | None = None, template_meta: dict | None = None) -> dict:
    """The subject as a rig JSON structure (:func:`mocap.rigs.rig_to_dict`), sites scaled with their bodies.

    The calibration's residuals, scales and warnings go in ``meta["calibration"]``.
    """
    sk = result.skeleton
    scaled_sites = tuple(Site(s.name, s.joint, tuple(np.asarray(s.offset, float) *
                                                    result.body_scales[sk.joint_index(s.joint)]))
                         for s in sites)
    rep = result.report
    calib = {
        "residual_rms_mm": rep["residuals"]["rms_mm"],
        "residual_max_mm": rep["residuals"]["max_mm"],
        "per_marker_rms_mm": rep["residuals"]["per_marker_rms_mm"],
        "uniform_scale": rep["uniform_scale"],
        "scales": rep["scales"],
        "static": rep["static"],
        "frames_used": rep["frames_used"],
        "undetermined": rep["undetermined"],
        "warnings": list(result.warnings),
    }
    m = dict(meta or {})
    m["calibration"] = calib
    d = rig_to_dict(sk, result.marker_set, scaled_sites, description=description or
                    f"{sk.name} calibrated by retarget calibrate", meta=m)
    for key in ("rest_pose", "forward", "calibration_postures", "calibration_posture"):
        if template_meta and template_meta.get(key):
            d[key] = template_meta[key]
    return d


def save_subject(result: CalibrationResult, path, *, sites=(), description: str = "", meta: dict | None = None,
                 template_meta: dict | None = None) -> None:
    """Write the subject rig JSON atomically (loadable by :func:`mocap.rigs.rig_from_file`)."""
    d = subject_rig_dict(result, sites=sites, description=description, meta=meta, template_meta=template_meta)
    atomic_write_text(path, json.dumps(d, indent=1, allow_nan=False) + "\n")
