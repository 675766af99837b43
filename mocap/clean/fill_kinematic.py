"""Kinematic fill: a marker placed where the fitted skeleton carries it.

``marker = world_T_joint(q) · offset`` — forward kinematics of the fitted pose with the marker's
calibrated offset in its joint's frame (the :class:`~mocap.markers.MarkerSet`). It is the fill no
marker-only method can make: a thigh with two markers has no rigid body of three, but the fitted
hip and knee still say where its markers are, for any gap length, as long as the pose is right.

The error estimate of a filled sample combines how well the pose fits the markers measured in that
frame (their RMS model error) and how well that marker's offset fits where it was measured (its own
RMS model error over the capture).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton

__all__ = ["kinematic_fill", "model_positions"]


def model_positions(skeleton: Skeleton, marker_set: MarkerSet, q: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """``(F, M, 3)`` metres: where the model puts each capture marker ``names`` (NaN if the set lacks it).

    ``q (F, D)`` poses of ``skeleton`` (radians, metres), NaN rows for frames without a pose.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1] != skeleton.n_dofs:
        raise SpecificationError(f"q must have shape (F, {skeleton.n_dofs}) for skeleton {skeleton.name!r}, "
                                 f"got {q.shape}")
    ms = marker_set if marker_set.skeleton is skeleton else marker_set.on_skeleton(skeleton)
    ok = np.isfinite(q).all(axis=1)
    model = np.full((q.shape[0], ms.n_markers, 3), np.nan)
    if ok.any():
        model[ok] = ms.positions(q[ok])
    index = {n: i for i, n in enumerate(ms.names)}
    out = np.full((q.shape[0], len(names), 3), np.nan)
    for j, n in enumerate(names):
        if n in index:
            out[:, j] = model[:, index[n]]
    return out


def kinematic_fill(positions: np.ndarray, present: np.ndarray, fillable: np.ndarray, skeleton: Skeleton,
                   marker_set: MarkerSet, q: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fill ``fillable (F, M)`` samples of the capture markers ``names`` by forward kinematics of ``q (F, D)``.

    Returns values (F, M, 3), uncertainty (F, M) metres and filled (F, M) bool, like the other fills.
    """
    x = np.asarray(positions, dtype=float)
    F = x.shape[0]
    if np.atleast_2d(q).shape[0] != F:
        raise SpecificationError(f"q has {np.atleast_2d(q).shape[0]} frames, the capture {F}")
    model = model_positions(skeleton, marker_set, q, names)
    err = np.where(present, np.linalg.norm(x - model, axis=-1), np.nan)  # (F, M)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        frame_rms = np.sqrt(np.nanmean(err**2, axis=1))  # (F,)
        marker_rms = np.sqrt(np.nanmean(err**2, axis=0))  # (M,)
    filled = fillable & ~present & np.isfinite(model[..., 0])
    values = np.where(filled[..., None], model, np.nan)
    unc = np.sqrt(np.nan_to_num(frame_rms)[:, None] ** 2 + np.nan_to_num(marker_rms)[None, :] ** 2)
    unc = np.where(filled, unc, np.nan)
    return values, unc, filled
