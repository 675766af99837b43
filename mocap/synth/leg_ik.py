"""Put the feet where a motion plan wants them: a batched leg IK and the pelvis height that allows it.

:func:`solve_feet` moves the six hip/knee/ankle DOFs of each leg so that the ankle frame reaches a
world pose (three points on the foot reach their targets), for all frames at once, by damped
Gauss–Newton steps on the moving-axis Jacobian (:func:`mocap.kinematics.point_jacobian`) projected
into the joint limits. The legs are solved on a sub-skeleton of the two legs in the pelvis frame
(the pelvis is fixed by then), which is what keeps it fast. With reachable targets it converges to
machine precision in a few steps, which is why the planted feet of the synthetic truth slide by
nanometres, not millimetres.

:func:`pelvis_height_limit` is the highest pelvis each frame allows (a leg cannot be longer than
``reach`` × (thigh + shank)); :func:`smooth_below` fits a smooth pelvis height under that limit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from mocap.kinematics import forward_kinematics, point_jacobian
from mocap.skeleton import Dof, Skeleton
from mocap.synth.foot import Foot

__all__ = [
    "REACH_FRACTION",
    "FootTarget",
    "ankle_transforms",
    "hips_parent_transform",
    "pelvis_height_limit",
    "smooth_below",
    "solve_feet",
]

#: By default a planted leg is stretched to at most this fraction of thigh + shank.
REACH_FRACTION = 0.995

#: Points on the ankle frame (metres) whose world positions pin down the foot pose.
_FOOT_FRAME_POINTS = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])


class FootTarget(NamedTuple):
    """Where one foot must be.

    mask : (F,) bool, frames where the ankle frame has a target: the six leg DOFs are solved
    ankle : (F, 3) metres, world position of the ankle joint (used where ``mask``)
    R : (F, 3, 3) world orientation of the ankle frame (used where ``mask``)
    free : (F,) bool or None, frames where the leg is not targeted but bridged in joint space between
        the solved frames around them (a swing, a flight; see :func:`mocap.synth.plan.realize`)
    """

    mask: np.ndarray
    ankle: np.ndarray
    R: np.ndarray
    free: np.ndarray | None = None

    @property
    def bridged(self) -> np.ndarray:
        return np.zeros_like(self.mask) if self.free is None else self.free & ~self.mask

    def points(self) -> np.ndarray:
        """``(F, 3, 3)`` world targets of :data:`_FOOT_FRAME_POINTS`."""
        return np.einsum("fab,pb->fpa", self.R, _FOOT_FRAME_POINTS) + self.ankle[:, None, :]


def _legs_skeleton(skeleton: Skeleton, feet: tuple[Foot, ...]) -> tuple[Skeleton, int, list[np.ndarray]]:
    """The legs alone: hip, knee, ankle of each foot as a skeleton rooted at the hips (pelvis frame).

    Returns the sub-skeleton, the common parent of the hips, and per foot the columns of the full
    ``q`` that its six sub-skeleton DOFs are.
    """
    parents = {int(skeleton.parents[f.hip]) for f in feet}
    if len(parents) != 1:
        raise ValueError("the hips must share one parent joint")
    names: list[str] = []
    par: list[int] = []
    offsets: list[np.ndarray] = []
    rests: list[np.ndarray] = []
    dofs: list[tuple[Dof, ...]] = []
    cols: list[np.ndarray] = []
    for foot in feet:
        base = len(names)
        for k, j in enumerate((foot.hip, foot.knee, foot.ankle)):
            names.append(skeleton.joint_names[j])
            par.append(-1 if k == 0 else base + k - 1)
            offsets.append(skeleton.offsets[j])
            rests.append(skeleton.rest_rotations[j])
            dofs.append(skeleton.joint_dofs[j])
        cols.append(np.asarray(foot.leg_dofs))
    sub = Skeleton(tuple(names), np.array(par), np.array(offsets), np.array(rests), tuple(dofs), name="legs")
    return sub, parents.pop(), cols


def hips_parent_transform(skeleton: Skeleton, q: np.ndarray, feet: tuple[Foot, ...]) -> np.ndarray:
    """``world_T_pelvis (F, 4, 4)``: the world transform of the joint the hips hang from."""
    return forward_kinematics(skeleton, q)[:, int(skeleton.parents[feet[0].hip])]


def ankle_transforms(skeleton: Skeleton, q: np.ndarray, feet: tuple[Foot, ...],
                     world_T_hips_parent: np.ndarray) -> np.ndarray:
    """``world_T_ankle (F, len(feet), 4, 4)`` from the leg DOFs of ``q`` and the pelvis transform."""
    sub, _, cols = _legs_skeleton(skeleton, feet)
    qs = np.concatenate([q[:, c] for c in cols], axis=1)
    T = forward_kinematics(sub, qs)[:, 3 * np.arange(len(feet)) + 2]
    return np.einsum("fab,fnbc->fnac", world_T_hips_parent, T)


def _seed_knees(sub: Skeleton, qs: np.ndarray, goal_local: list[np.ndarray], rows: list[np.ndarray]) -> None:
    """Seed the knees on the flexed branch from the hip–ankle distance (law of cosines), in place."""
    for i, (g, m) in enumerate(zip(goal_local, rows)):
        hip_j, knee_j, ankle_j = 3 * i, 3 * i + 1, 3 * i + 2
        l1 = np.linalg.norm(sub.offsets[knee_j])
        l2 = np.linalg.norm(sub.offsets[ankle_j])
        d = np.clip(np.linalg.norm(g - sub.offsets[hip_j], axis=1), abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
        knee = np.pi - np.arccos(np.clip((l1 * l1 + l2 * l2 - d * d) / (2 * l1 * l2), -1.0, 1.0))
        kd = 6 * i + 3
        qs[m, kd] = np.clip(np.maximum(knee[m], 0.15), sub.lower[kd], sub.upper[kd])
        gamma = np.arcsin(np.clip(l2 * np.sin(knee) / d, -1.0, 1.0))
        hd = 6 * i
        qs[m, hd] = np.clip(qs[m, hd] + 0.5 * gamma[m], sub.lower[hd], sub.upper[hd])


def solve_feet(skeleton: Skeleton, q: np.ndarray, feet: tuple[Foot, ...], targets: tuple[FootTarget, ...], *,
               iterations: int = 40, tol: float = 1e-10, damping: float = 1e-10, seed_knees: bool = True,
               world_T_hips_parent: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Solve the six leg DOFs of each foot so that its ankle frame reaches its target, where it has one.

    Parameters
    ----------
    q : (F, D) poses; the pelvis and everything above it stay as given
    feet, targets : one :class:`FootTarget` per :class:`Foot` (``mask`` frames are solved)
    seed_knees : start from a flexed knee computed from the hip–ankle distance (else from ``q``)
    world_T_hips_parent : (F, 4, 4) or None, the pelvis transform for ``q`` if the caller has it

    Returns
    -------
    q : (F, D) solved poses, inside the joint limits
    residual : (F, len(feet)) metres, the largest point error of each foot (NaN where untargeted)
    """
    q = np.array(q, dtype=float, copy=True)
    F = q.shape[0]
    sub, _, cols = _legs_skeleton(skeleton, feet)
    W = hips_parent_transform(skeleton, q, feet) if world_T_hips_parent is None else world_T_hips_parent
    R_pw = np.swapaxes(W[:, :3, :3], 1, 2)  # pelvis_R_world
    t_pw = -np.einsum("fab,fb->fa", R_pw, W[:, :3, 3])
    qs = np.concatenate([q[:, c] for c in cols], axis=1)  # (F, 6n)
    n, k = len(feet), len(_FOOT_FRAME_POINTS)
    point_joints = np.repeat(3 * np.arange(n) + 2, k)
    point_offsets = np.tile(_FOOT_FRAME_POINTS, (n, 1))
    goal = np.concatenate([t.points() for t in targets], axis=1)  # (F, k n, 3), world
    goal = np.einsum("fab,fpb->fpa", R_pw, goal) + t_pw[:, None, :]  # in the pelvis frame
    masks = np.stack([t.mask for t in targets], axis=1)  # (F, n)
    if seed_knees:
        _seed_knees(sub, qs, [goal[:, i * k] for i in range(n)], [masks[:, i] for i in range(n)])
    residual = np.full((F, n), np.nan)
    todo = np.flatnonzero(masks.any(axis=1))
    for _ in range(iterations + 1):
        if todo.size == 0:
            break
        x, J = point_jacobian(sub, qs[todo], point_joints, point_offsets)  # (n', k n, 3), (n', k n, 3, 6n)
        err = goal[todo] - x
        worst = np.zeros(todo.size)
        for i in range(n):
            m = masks[todo, i]
            e = np.linalg.norm(err[:, i * k:(i + 1) * k], axis=-1).max(axis=1)
            residual[todo, i] = np.where(m, e, np.nan)
            worst = np.maximum(worst, np.where(m, e, 0.0))
        keep = worst > tol
        if not keep.any():
            break
        sel = todo[keep]
        for i in range(n):
            dcols = np.arange(6 * i, 6 * i + 6)
            Jl = J[keep][:, i * k:(i + 1) * k][..., dcols].reshape(sel.size, 3 * k, 6)
            r = err[keep][:, i * k:(i + 1) * k].reshape(sel.size, 3 * k)
            A = np.einsum("nra,nrb->nab", Jl, Jl) + damping * np.eye(6)
            b = np.einsum("nra,nr->na", Jl, r)
            dq = np.linalg.solve(A, b[..., None])[..., 0]
            step = np.abs(dq).max(axis=1, keepdims=True)
            dq *= np.minimum(1.0, 0.5 / np.maximum(step, 1e-12))  # at most 0.5 rad per step
            dq[~masks[sel, i]] = 0.0
            qs[np.ix_(sel, dcols)] = np.clip(qs[np.ix_(sel, dcols)] + dq, sub.lower[dcols], sub.upper[dcols])
        todo = sel
    for i, c in enumerate(cols):
        q[:, c] = qs[:, 6 * i:6 * i + 6]
    return q, residual


def pelvis_height_limit(skeleton: Skeleton, q: np.ndarray, feet: tuple[Foot, ...], targets: tuple[FootTarget, ...],
                        tz_dof: int, *, reach: float = REACH_FRACTION) -> np.ndarray:
    """``(F,)`` the largest value of the pelvis height DOF ``tz_dof`` that lets every targeted foot reach.

    A leg reaches its ankle target when the hip–ankle distance is at most ``reach`` × (thigh + shank).
    Frames without targets get ``+inf``; frames where a target is out of horizontal reach get the
    value that puts the hip at the ankle's height.
    """
    T = forward_kinematics(skeleton, q)
    limit = np.full(q.shape[0], np.inf)
    for foot, tgt in zip(feet, targets):
        hip = T[:, foot.hip, :3, 3]
        L = reach * foot.reach
        dxy2 = ((hip[:, :2] - tgt.ankle[:, :2]) ** 2).sum(axis=1)
        allowed_hip_z = tgt.ankle[:, 2] + np.sqrt(np.maximum(L * L - dxy2, 0.0))
        value = q[:, tz_dof] + (allowed_hip_z - hip[:, 2])
        limit = np.where(tgt.mask, np.minimum(limit, value), limit)
    return limit


def smooth_below(target: np.ndarray, limit: np.ndarray, sigma_frames: float) -> np.ndarray:
    """A smooth curve close to ``min(target, limit)`` that never exceeds ``limit`` (both ``(F,)``).

    Lowers the target where it would exceed the limit by a smoothed, widened version of the excess
    (the target keeps its shape wherever it is feasible), so that the result has no kinks where the
    limit has them: the pelvis of a walk dips smoothly through double support.
    """
    target = np.asarray(target, dtype=float)
    limit = np.where(np.isfinite(limit), limit, target + 1.0)
    z = target.copy()
    if sigma_frames <= 0 or z.size < 3:
        return np.minimum(z, limit)
    width = int(4 * sigma_frames) | 1
    for _ in range(12):
        excess = np.maximum(z - limit, 0.0)
        if excess.max() < 1e-9:
            break
        z = z - 1.25 * gaussian_filter1d(maximum_filter1d(excess, size=width, mode="nearest"), sigma_frames,
                                         mode="nearest")
    return np.minimum(z, limit)
