"""Reading a calibration trial before the joint problem: is it static, which frames, what scale.

Pure functions on marker arrays ``positions (F, M, 3)`` (metres, Z up, NaN at gaps) used by
:func:`retarget.calibration.calibrate`: whether the subject moves at all, which ``n`` frames to solve
(spread over the motion, fewest gaps), and the uniform scale that starts the solve.
"""

from __future__ import annotations

import warnings

import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton

__all__ = ["centred", "estimate_uniform_scale", "is_static", "quiet_nan", "root_dofs", "select_frames"]


# --- trial analysis ------------------------------------------------------------------------------
def centred(positions: np.ndarray) -> np.ndarray:
    """Positions minus each frame's centroid of visible markers, ``(F, M, 3)`` (NaN stays NaN)."""
    with quiet_nan():
        c = np.nanmean(positions, axis=1, keepdims=True) if positions.size else positions
    return positions - c


def is_static(positions: np.ndarray, *, threshold: float = 0.02) -> bool:
    """True if the typical (median) marker moves relative to the others by less than ``threshold``
    (m, standard deviation over time).

    ``positions (F, M, 3)`` metres with NaN gaps. The centroid of each frame is removed first, so a
    subject who sways but holds a posture still counts as static (measured on mocap.synth: T- and
    A-poses with sway 6–7 mm, walk, squat and rom 80–130 mm).
    """
    if positions.shape[0] < 3:
        return True
    rel = centred(positions)
    ok = np.isfinite(rel[..., 0]).sum(axis=0) >= 3
    if not ok.any():
        return True
    with quiet_nan():
        sd = np.sqrt(np.nansum(np.nanvar(rel[:, ok], axis=0), axis=-1))  # (M_ok,)
    return bool(np.nanmedian(sd) < threshold)


def select_frames(positions: np.ndarray, n: int, *, gap_slack: int | None = None,
                  poses: np.ndarray | None = None, skeleton: Skeleton | None = None) -> np.ndarray:
    """Choose ``n`` frames spread over the motion, preferring frames with the fewest gaps.

    ``positions (F, M, 3)`` metres with NaN gaps. Candidates are the frames missing at most
    ``min gaps + gap_slack`` markers (default: the slack that keeps at least ``3 n`` candidates, but
    never more than a tenth of the markers). Among them, farthest-point sampling picks postures as
    different from each other as possible: in joint space when ``poses (F, D)`` (a tracking of the
    trial, NaN rows for frames not tracked) and their ``skeleton`` are given, each rotation DOF but the
    root's scaled by its range over the trial (at least 10°), so every joint that moves gets its
    extremes; otherwise on the centroid-relative marker configuration. Returns sorted frame indices.
    """
    M = positions.shape[1]
    gaps = np.isnan(positions[..., 0]).sum(axis=1)
    usable = gaps < M
    if poses is not None:
        usable &= np.isfinite(poses).all(axis=1)
    if not usable.any():
        raise SpecificationError("no frame of the trial has a visible marker")
    g0 = int(gaps[usable].min())
    if gap_slack is None:
        gap_slack = 0
        limit = max(1, M // 10)
        while np.count_nonzero(usable & (gaps <= g0 + gap_slack)) < min(3 * n, int(usable.sum())) and gap_slack < limit:
            gap_slack += 1
    cand = np.flatnonzero(usable & (gaps <= g0 + gap_slack))
    if cand.size <= n:
        return cand
    if poses is not None and skeleton is not None:
        root = set(root_dofs(skeleton).tolist())
        cols = [i for i in range(skeleton.n_dofs) if skeleton.dof_is_rotation[i] and i not in root]
        qc = poses[cand][:, cols]
        feat = qc / np.maximum(np.ptp(qc, axis=0), np.radians(10.0))
    else:
        rel = centred(positions[cand])  # (C, M, 3)
        common = np.isfinite(rel[..., 0]).all(axis=0)
        feat = (rel[:, common] if common.sum() >= 3 else np.nan_to_num(rel)).reshape(cand.size, -1)
    # start at the posture nearest the mean (a typical frame), then the farthest from all chosen
    start = int(np.argmin(np.linalg.norm(feat - feat.mean(axis=0), axis=1)))
    chosen = [start]
    dist = np.linalg.norm(feat - feat[start], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(feat - feat[k], axis=1))
    return np.sort(cand[chosen])


def estimate_uniform_scale(positions: np.ndarray, marker_set: MarkerSet) -> float:
    """Subject height over template height, from the vertical extent of the markers.

    ``positions (F, M, 3)`` are the trial's samples of ``marker_set``'s markers (same order). The
    template's extent is that of the same markers in its zero pose. Returns 1 if fewer than two markers
    are ever seen.
    """
    model = marker_set.positions(marker_set.skeleton.zero_pose())[0]  # (M, 3)
    seen = np.isfinite(positions[..., 2]).any(axis=0)
    if seen.sum() < 2:
        return 1.0
    ext_model = np.ptp(model[seen, 2])
    if ext_model < 1e-6:
        return 1.0
    z = positions[:, seen, 2]
    with quiet_nan():
        ext = np.nanmax(z, axis=1) - np.nanmin(z, axis=1)
    full = np.isfinite(z).sum(axis=1) >= max(2, int(0.8 * seen.sum()))
    ext = ext[full] if full.any() else ext[np.isfinite(ext)]
    return float(np.median(ext) / ext_model) if ext.size else 1.0


def root_dofs(skeleton: Skeleton) -> np.ndarray:
    return np.array([i for r in skeleton.roots for i in range(*skeleton.dof_slice(r).indices(skeleton.n_dofs))],
                    dtype=int)


class quiet_nan:
    """Silence numpy's 'mean of empty slice' RuntimeWarnings (all-NaN columns are expected: gaps)."""

    def __enter__(self):
        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)
        return self

    def __exit__(self, *exc):
        return self._cm.__exit__(*exc)
