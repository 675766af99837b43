"""Thin adapters from the project's mocap objects (Skeleton, Motion, Trajectories) to render's arrays.

Everything else in ``render`` works on plain arrays; these functions only pull the arrays out
(``world_T_joint`` by :mod:`mocap.kinematics`, marker positions) and line their frames up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mocap.kinematics import local_transforms
from render.clip import Panel
from render.joint_tree import JointTree
from render.views import SkeletonStyle, SkeletonView

__all__ = [
    "REPORT_RMS_KEYS",
    "joint_tree",
    "panel_from_motion",
    "panel_from_trajectories",
    "report_rms",
    "report_rms_threshold",
    "resample_nearest",
    "skeleton_view",
]


def skeleton_view(skeleton: Any, style: SkeletonStyle | None = None) -> SkeletonView:
    """A :class:`SkeletonView` for a :class:`mocap.skeleton.Skeleton` (uses its ``parents``)."""
    return SkeletonView(np.asarray(skeleton.parents), style or SkeletonStyle(),
                        name=getattr(skeleton, "name", "skeleton"))


def joint_tree(skeleton: Any, q: np.ndarray) -> JointTree:
    """The seed's tree of transform nodes for one pose ``q (D,)``: ``local_transforms`` as node locals."""
    return JointTree(np.asarray(skeleton.parents), local_transforms(skeleton, q),
                     names=list(skeleton.joint_names), name=getattr(skeleton, "name", "joints"))


def resample_nearest(positions: np.ndarray, from_rate: float, to_rate: float, n_frames: int) -> np.ndarray:
    """``(n_frames, ...)`` samples of ``positions (F, ...)`` at ``to_rate`` Hz, nearest in time; frames
    past the end are NaN (a capture shorter than the motion is simply missing there)."""
    positions = np.asarray(positions, dtype=float)
    idx = np.round(np.arange(n_frames) / to_rate * from_rate).astype(int)
    out = np.full((n_frames,) + positions.shape[1:], np.nan)
    ok = idx < len(positions)
    out[ok] = positions[idx[ok]]
    return out


def panel_from_motion(motion: Any, *, title: str = "", markers: Any = None, model_markers: np.ndarray | None = None,
                      rms: np.ndarray | None = None, rms_threshold: float | None = None,
                      trail_joints: tuple[int, ...] = (), style: SkeletonStyle | None = None) -> Panel:
    """A :class:`Panel` from a :class:`mocap.motion.Motion`, optionally with markers.

    ``markers`` is a :class:`mocap.markers.Trajectories` (resampled to the motion's rate by nearest
    frame) or an ``(F, M, 3)`` array at the motion's rate. ``rms (F,)`` and ``rms_threshold`` (metres,
    e.g. :func:`report_rms` and :func:`report_rms_threshold` of a fit report) feed the HUD and the
    residual strip; ``rms`` must have one value per frame of the motion.
    """
    world = motion.world_transforms()
    pos = None
    if markers is not None:
        if hasattr(markers, "positions"):
            pos = resample_nearest(markers.positions, markers.rate, motion.rate, motion.n_frames)
        else:
            pos = np.asarray(markers, dtype=float)
    return Panel(title, world, np.asarray(motion.skeleton.parents), pos, model_markers, rms, rms_threshold,
                 skeleton_style=style or SkeletonStyle(), trail_joints=trail_joints)


def panel_from_trajectories(trajectories: Any, *, title: str = "") -> Panel:
    """A markers-only :class:`Panel` from a :class:`mocap.markers.Trajectories`."""
    return Panel(title, markers=trajectories.positions)


#: Keys of per-frame marker RMS lists (millimetres) in the project's reports: ``retarget fit`` writes
#: ``marker_rms_mm``, calibration reports ``residuals.per_frame_rms_mm``.
REPORT_RMS_KEYS = ("marker_rms_mm", "per_frame_rms_mm")


def report_rms(report: dict) -> np.ndarray | None:
    """Per-frame marker RMS ``(F,)`` metres from a fit or calibration report (JSON as a dict).

    Takes the first list found under one of :data:`REPORT_RMS_KEYS`, breadth first (a fit report's
    top-level ``marker_rms_mm``; a calibration report's ``residuals.per_frame_rms_mm``); a key whose
    value is not a list (``marker_rms_mm`` as a summary object or a number, in other reports) is
    skipped. Null entries become NaN. None if there is no such list.
    """
    queue: list[Any] = [report]
    while queue:
        node = queue.pop(0)
        if isinstance(node, dict):
            for key in REPORT_RMS_KEYS:
                vals = node.get(key)
                if isinstance(vals, list) and all(v is None or isinstance(v, (int, float)) for v in vals):
                    return np.array([np.nan if v is None else float(v) for v in vals]) / 1000.0
            queue.extend(v for v in node.values() if isinstance(v, (dict, list)))
        elif isinstance(node, list):
            queue.extend(v for v in node if isinstance(v, (dict, list)))
    return None


def report_rms_threshold(report: dict) -> float | None:
    """The fit's RMS threshold in metres (``thresholds.rms_mm`` of a fit report), or None."""
    thresholds = report.get("thresholds") if isinstance(report, dict) else None
    value = thresholds.get("rms_mm") if isinstance(thresholds, dict) else None
    if isinstance(value, (int, float)) and np.isfinite(value) and value > 0:
        return float(value) / 1000.0
    return None
