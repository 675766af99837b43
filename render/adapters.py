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
    "joint_tree",
    "panel_from_motion",
    "panel_from_trajectories",
    "report_rms",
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
                      rms: np.ndarray | None = None, trail_joints: tuple[int, ...] = (),
                      style: SkeletonStyle | None = None) -> Panel:
    """A :class:`Panel` from a :class:`mocap.motion.Motion`, optionally with markers.

    ``markers`` is a :class:`mocap.markers.Trajectories` (resampled to the motion's rate by nearest
    frame) or an ``(F, M, 3)`` array at the motion's rate.
    """
    world = motion.world_transforms()
    pos = None
    if markers is not None:
        if hasattr(markers, "positions"):
            pos = resample_nearest(markers.positions, markers.rate, motion.rate, motion.n_frames)
        else:
            pos = np.asarray(markers, dtype=float)
    return Panel(title, world, np.asarray(motion.skeleton.parents), pos, model_markers, rms,
                 skeleton_style=style or SkeletonStyle(), trail_joints=trail_joints)


def panel_from_trajectories(trajectories: Any, *, title: str = "") -> Panel:
    """A markers-only :class:`Panel` from a :class:`mocap.markers.Trajectories`."""
    return Panel(title, markers=trajectories.positions)


def report_rms(report: dict) -> np.ndarray | None:
    """Per-frame marker RMS ``(F,)`` metres from a fit or calibration report (JSON as a dict).

    Looks for a ``per_frame_rms_mm`` list anywhere in the report (``report["residuals"]
    ["per_frame_rms_mm"]`` in calibration reports); null entries become NaN. None if there is none.
    """
    stack = [report]
    while stack:
        node = stack.pop()
        if isinstance(node, dict):
            if isinstance(node.get("per_frame_rms_mm"), list):
                vals = [np.nan if v is None else float(v) for v in node["per_frame_rms_mm"]]
                return np.asarray(vals) / 1000.0
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(v for v in node if isinstance(v, (dict, list)))
    return None
