"""Starting poses for the calibration's joint problem: the trial tracked, frames re-seeded.

The joint problem (:mod:`retarget.calibration`) starts from poses of the uniformly scaled template:
``retarget.ik`` tracking the whole trial (:func:`track_trial`), else this module's damped least
squares (:func:`fit_poses`); frames stuck in a local minimum (an arm folded the wrong way) are
re-seeded from the frames that fit (:func:`reseed_frames`). Shapes: ``K`` frames, ``M`` markers,
``D`` DOFs; metres and radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mocap.kinematics import point_jacobian
from mocap.markers import MarkerSet, Trajectories
from mocap.skeleton import Skeleton
from retarget.calibration.frames import centred, root_dofs
from retarget.ik import IKOptions, MarkerIK

__all__ = ["fit_poses", "reseed_frames", "track_trial"]


# --- poses by damped least squares ---------------------------------------------------------------
def _root_yaw_dof(skeleton: Skeleton) -> int | None:
    """Index of the root rotation DOF closest to the world vertical, if any."""
    best, score = None, 0.9
    for r in skeleton.roots:
        sl = skeleton.dof_slice(r)
        R = skeleton.rest_rotations[r]
        for i in range(sl.start, sl.stop):
            if skeleton.dof_is_rotation[i]:
                s = abs(float((R @ skeleton.dof_axis[i])[2]))
                if s > score:
                    best, score = i, s
                    break
    return best


def _lm(skeleton: Skeleton, joints: np.ndarray, offsets: np.ndarray, w: np.ndarray, y: np.ndarray,
        q: np.ndarray, active: np.ndarray, iterations: int, pose_prior: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt on ``q (K, D)`` over the ``active`` DOFs; ``w (K, M)`` weights, ``y (K, M, 3)``.

    Returns the poses and each frame's final weighted cost ``(K,)``. Limits are kept by clipping.
    """
    K = q.shape[0]
    lam = np.full(K, 1e-2)
    yz = np.nan_to_num(y)

    def cost(qq):
        x = point_jacobian(skeleton, qq, joints, offsets)[0]
        return np.einsum("km,kmc->k", w, (x - yz) ** 2) + pose_prior * np.sum(qq[:, active] ** 2, axis=1)

    c = cost(q)
    A_idx = np.asarray(active)
    for _ in range(iterations):
        x, J = point_jacobian(skeleton, q, joints, offsets)  # (K, M, 3), (K, M, 3, D)
        Ja = J[..., A_idx]
        r = (yz - x) * np.sqrt(w)[..., None]
        Jw = Ja * np.sqrt(w)[..., None, None]
        Jf = Jw.reshape(K, -1, A_idx.size)
        H = np.einsum("kra,krb->kab", Jf, Jf) + pose_prior * np.eye(A_idx.size)
        g = np.einsum("kra,kr->ka", Jf, r.reshape(K, -1)) - pose_prior * q[:, A_idx]
        diag = np.einsum("kaa->ka", H)
        step = np.linalg.solve(H + lam[:, None, None] * (np.eye(A_idx.size) * (diag[:, None, :] + 1e-6)),
                               g[..., None])[..., 0]
        q_new = q.copy()
        q_new[:, A_idx] += step
        q_new = skeleton.clip_to_limits(q_new)
        c_new = cost(q_new)
        better = c_new < c
        q[better] = q_new[better]
        c[better] = c_new[better]
        lam = np.where(better, lam * 0.3, lam * 10.0).clip(1e-7, 1e7)
        if np.all(np.abs(step).max(axis=1) < 1e-7):
            break
    return q, c


def fit_poses(skeleton: Skeleton, joints: np.ndarray, offsets: np.ndarray, weights: np.ndarray,
              y: np.ndarray, *, iterations: int = 60, retry_rms: float = 0.01) -> np.ndarray:
    """Poses ``q (K, D)`` fitting markers ``y (K, M, 3)`` (NaN gaps) by damped least squares.

    ``joints (M,)``, ``offsets (M, 3)`` place the markers; ``weights (M,)``. The root is first placed
    from four headings (the best kept), then every DOF is solved. A frame whose RMS residual stays
    above ``retry_rms`` (m) and twice the median (a local minimum, typically an arm folded the wrong
    way) is solved again from the poses of the frames that fit best (:func:`reseed_frames`). A small,
    self-contained solver for the calibration's starting poses; ``retarget.ik`` is the production one.
    """
    K = y.shape[0]
    vis = np.isfinite(y[..., 0])
    w = vis * np.asarray(weights, float)[None]
    q = skeleton.zero_pose(K)
    root = root_dofs(skeleton)
    yaw = _root_yaw_dof(skeleton)
    trans = [i for i in root if not skeleton.dof_is_rotation[i]]
    best_q: np.ndarray | None = None
    best_c: np.ndarray | None = None
    for heading in ((0.0, 0.5 * np.pi, np.pi, -0.5 * np.pi) if yaw is not None else (0.0,)):
        qq = q.copy()
        if yaw is not None:
            qq[:, yaw] = heading
        xr = point_jacobian(skeleton, qq[:1], joints, offsets)[0][0]
        for k in range(K):
            if not vis[k].any():
                continue
            d = np.nanmean(y[k, vis[k]], axis=0) - xr[vis[k]].mean(axis=0)
            for i in trans:
                qq[k, i] += float(d @ skeleton.dof_axis[i])
        qq, c = _lm(skeleton, joints, offsets, w, y, qq, root, 15)
        if best_q is None or best_c is None:
            best_q, best_c = qq, c
        else:
            better = c < best_c
            best_q[better], best_c[better] = qq[better], c[better]
    assert best_q is not None  # the loop runs at least once
    q, c = _lm(skeleton, joints, offsets, w, y, best_q, np.arange(skeleton.n_dofs), iterations)
    q, _ = reseed_frames(skeleton, joints, offsets, w, y, q, c, iterations=iterations, retry_rms=retry_rms)
    return q


def reseed_frames(skeleton: Skeleton, joints: np.ndarray, offsets: np.ndarray, w: np.ndarray, y: np.ndarray,
                  q: np.ndarray, cost: np.ndarray | None = None, *, iterations: int = 60, retry_rms: float = 0.01,
                  n_seeds: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Solve again the frames stuck in a local minimum, from the poses of the frames that fit.

    A frame is stuck when its weighted RMS residual exceeds both ``retry_rms`` (m) and twice the median
    over the frames. Its seeds are the ``n_seeds`` well-fitting frames of the most similar posture
    (centroid-relative marker configuration), with the stuck frame's own root placement. ``w (K, M)``
    are per-sample weights (0 at gaps). Returns the poses and the indices of the frames that improved.
    """
    if cost is None:
        x = point_jacobian(skeleton, q, joints, offsets)[0]
        cost = np.einsum("km,kmc->k", w, (x - np.nan_to_num(y)) ** 2)
    cost = np.array(cost, dtype=float)
    rms = np.sqrt(cost / np.maximum(w.sum(axis=1), 1e-12))
    limit = max(retry_rms, 2.0 * float(np.median(rms)))
    bad = np.flatnonzero(rms > limit)
    good = np.flatnonzero(rms <= limit)
    improved: list[int] = []
    if not (bad.size and good.size):
        return q, np.array(improved, dtype=int)
    q = q.copy()
    vis = w > 0
    rel = centred(y)
    root = root_dofs(skeleton)
    for k in bad:
        common = vis[k][None] & vis[good]
        d = np.sqrt(np.nansum(np.where(common[..., None], (rel[good] - rel[k]) ** 2, 0.0), axis=(1, 2))
                    / np.maximum(common.sum(axis=1), 1))
        seeds = good[np.argsort(d)[:n_seeds]]
        trials = q[seeds].copy()
        trials[:, root] = q[k, root]
        n = len(seeds)
        tq, tc = _lm(skeleton, joints, offsets, np.repeat(w[k:k + 1], n, 0), np.repeat(y[k:k + 1], n, 0), trials,
                     np.arange(skeleton.n_dofs), iterations)
        i = int(np.argmin(tc))
        if tc[i] < 0.8 * cost[k]:
            q[k] = tq[i]
            improved.append(int(k))
    return q, np.array(improved, dtype=int)


def track_trial(marker_set: MarkerSet, trajectories: Trajectories, *, max_frames: int = 1500,
                log: Callable[[str], None] | None = None) -> np.ndarray | None:
    """Poses ``q (F, D)`` of the whole trial by ``retarget.ik``, tracking frame to frame.

    Each frame starts from the previous one, which avoids the local minima a cold start can fall into
    on a far-flung range-of-motion posture. Trials longer than ``max_frames`` are tracked at a reduced
    rate; the rows of frames not tracked are NaN. ``trajectories`` must hold ``marker_set``'s markers
    in its order. Returns None if the IK fails.
    """
    say = log or (lambda _msg: None)
    try:
        ik = MarkerIK(marker_set, options=IKOptions(), log=say)
        F = trajectories.n_frames
        stride = max(1, math.ceil(F / max_frames))
        keep = np.arange(0, F, stride)
        sub = Trajectories(trajectories.names, trajectories.positions[keep], trajectories.rate / stride)
        q = np.full((F, marker_set.skeleton.n_dofs), np.nan)
        q[keep] = np.asarray(ik.solve(sub).q, dtype=float)
        if not np.all(np.isfinite(q[keep])):
            return None
        return q
    except Exception as exc:  # noqa: BLE001 - the IK is another module's; never let it sink calibration
        say(f"retarget.ik failed ({type(exc).__name__}: {exc}); using the built-in solver")
        return None
