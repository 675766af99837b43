"""Forward kinematics and the geometric Jacobian of a skeleton, vectorised over frames.

:func:`forward_kinematics` is the iterative form of the seed's matrix-stack traversal: joints are in
topological order, so one pass down the list composes ``world_T_joint = world_T_parent @ parent_T_joint``
for all frames at once (no Python loop over frames). :func:`forward_kinematics_matrix_stack` is the
recursive traversal itself (push, multiply, visit children, pop), kept as an executable reference.

:func:`point_jacobian` implements the seed's moving-axis formula: for a rotation DOF i with world axis
``wᵢ`` pivoting at ``pᵢ``, ``∂x/∂θᵢ = wᵢ × (x − pᵢ)``; for a translation DOF, ``∂x/∂tᵢ = axisᵢ``
(in world coordinates); zero where the DOF is not an ancestor of the point's joint.
"""

from __future__ import annotations

import weakref
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mocap.rotations import apply_component_first, matrix_from_axis_angle, times_axis_rotation
from mocap.skeleton import Skeleton

__all__ = [
    "FKResult",
    "attached_point_positions",
    "forward_kinematics",
    "forward_kinematics_full",
    "forward_kinematics_matrix_stack",
    "joint_positions",
    "local_transforms",
    "point_jacobian",
    "rest_pose",
    "rest_transforms",
]


class FKResult(NamedTuple):
    """World transforms plus, per DOF, the world axis and pivot needed by the Jacobian.

    world_T_joint : (F, J, 4, 4)
    dof_axis_world : (F, D, 3) unit axis of each DOF in world coordinates
    dof_pivot_world : (F, D, 3) metres; the joint origin a rotation DOF turns about
    """

    world_T_joint: np.ndarray
    dof_axis_world: np.ndarray
    dof_pivot_world: np.ndarray


def _as_frames(skeleton: Skeleton, q: np.ndarray) -> tuple[np.ndarray, bool]:
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q2 = q[None, :] if single else q
    if q2.ndim != 2 or q2.shape[1] != skeleton.n_dofs:
        raise ValueError(f"q must have shape (F, {skeleton.n_dofs}) or ({skeleton.n_dofs},), got {q.shape}")
    return q2, single


# The traversal below keeps every per-frame quantity component first — a rotation as ``(3, 3, F)``, a
# vector as ``(3, F)`` — so that each numpy operation runs over the frames in its inner loop (frames
# last), and products with a joint's constant matrices are BLAS products ``(3, 3) @ (3, F)``. With the
# frames first, numpy's stacked 3×3 products and broadcasts loop over threes and cost ~10× more.

def _times(R: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``R B`` for rotations ``R (3, 3, F)`` and a constant ``B (3, 3)``: ``(3, 3, F)``."""
    return np.einsum("abf,bc->acf", R, B)


def forward_kinematics_full(skeleton: Skeleton, q: np.ndarray) -> FKResult:
    """Forward kinematics with per-DOF world axes and pivots.

    Parameters
    ----------
    q : ndarray, shape (F, D)
        Radians for rotation DOFs, metres for translation DOFs.
    """
    q, _ = _as_frames(skeleton, q)
    F, J, D = q.shape[0], skeleton.n_joints, skeleton.n_dofs
    qT = np.ascontiguousarray(q.T)  # (D, F)
    world_R = np.empty((J, 3, 3, F))
    world_t = np.empty((J, 3, F))
    axis_w = np.empty((D, 3, F))
    pivot_w = np.empty((D, 3, F))
    rot = skeleton.dof_is_rotation
    cos, sin = np.cos(qT), np.sin(qT)
    d0 = 0
    for j in range(J):
        dofs = range(d0, d0 + len(skeleton.joint_dofs[j]))
        p = skeleton.parents[j]
        # translation part, in the parent frame
        moves = [i for i in dofs if not rot[i]]
        t_local = skeleton.offsets[j][:, None] + skeleton.dof_axis[moves].T @ qT[moves] if moves \
            else skeleton.offsets[j]
        if p < 0:
            origin = np.broadcast_to(np.reshape(t_local, (3, -1)), (3, F)).copy()
            R = np.broadcast_to(skeleton.rest_rotations[j][:, :, None], (3, 3, F)).copy()
        else:
            origin = apply_component_first(world_R[p], np.asarray(t_local, float)) + world_t[p]
            R = _times(world_R[p], skeleton.rest_rotations[j])
        for i in dofs:
            pivot_w[i] = origin
            if rot[i]:
                axis_w[i] = apply_component_first(R, skeleton.dof_axis[i])
                R = times_axis_rotation(R, skeleton.dof_axis[i], cos[i], sin[i])
            else:
                axis_w[i] = skeleton.dof_axis[i][:, None] if p < 0 else apply_component_first(world_R[p], skeleton.dof_axis[i])
        world_R[j] = R
        world_t[j] = origin
        d0 += len(dofs)
    T = np.zeros((F, J, 4, 4))
    T[..., :3, :3] = world_R.transpose(3, 0, 1, 2)
    T[..., :3, 3] = world_t.transpose(2, 0, 1)
    T[..., 3, 3] = 1.0
    return FKResult(T, np.ascontiguousarray(axis_w.transpose(2, 0, 1)), np.ascontiguousarray(pivot_w.transpose(2, 0, 1)))


def forward_kinematics(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """World transform of every joint: ``q (F, D) -> world_T_joint (F, J, 4, 4)`` (``(J, 4, 4)`` for ``q (D,)``)."""
    _, single = _as_frames(skeleton, q)
    T = forward_kinematics_full(skeleton, q).world_T_joint
    return T[0] if single else T


def joint_positions(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """World position of every joint origin: ``(F, J, 3)`` metres (``(J, 3)`` for ``q (D,)``)."""
    return forward_kinematics(skeleton, q)[..., :3, 3]


#: Rest transforms by skeleton (a Skeleton is immutable and hashed by identity): a retarget asks for
#: both skeletons' rest poses a dozen times, at ~4 ms each for one frame of FK.
_REST_TRANSFORMS: weakref.WeakKeyDictionary[Skeleton, np.ndarray] = weakref.WeakKeyDictionary()


def rest_transforms(skeleton: Skeleton) -> np.ndarray:
    """``world_T_joint (J, 4, 4)`` of the rest pose: every DOF at 0 (at its bound where 0 is outside).
    Computed once per skeleton; each call returns a fresh copy."""
    T = _REST_TRANSFORMS.get(skeleton)
    if T is None:
        T = forward_kinematics(skeleton, skeleton.zero_pose(1))[0]
        _REST_TRANSFORMS[skeleton] = T
    return T.copy()


def rest_pose(skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """World positions ``(J, 3)`` metres and orientations ``(J, 3, 3)`` of the rest pose (see
    :func:`rest_transforms`)."""
    T = rest_transforms(skeleton)
    return T[:, :3, 3].copy(), T[:, :3, :3].copy()


def attached_point_positions(world_T_joint: np.ndarray, point_joints: npt.ArrayLike,
                             point_offsets: npt.ArrayLike) -> np.ndarray:
    """World positions of points rigidly attached to joints (markers, end-effector sites).

    world_T_joint : (F, J, 4, 4); point_joints : (P,) int; point_offsets : (P, 3) metres in the joint
    frame. Returns (F, P, 3) metres.
    """
    T = world_T_joint[:, np.asarray(point_joints, dtype=int)]
    return np.einsum("fpab,pb->fpa", T[..., :3, :3], np.asarray(point_offsets, float)) + T[..., :3, 3]


def point_jacobian(skeleton: Skeleton, q: np.ndarray, point_joints: np.ndarray,
                   point_offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Geometric Jacobian of attached points by the moving-axis formula.

    Parameters
    ----------
    q : (F, D)
    point_joints : (P,) int, the joint each point rides on
    point_offsets : (P, 3) metres, in that joint's frame

    Returns
    -------
    positions : (F, P, 3) metres
    jacobian : (F, P, 3, D), metres per radian (rotation DOFs) or dimensionless (translations)
    """
    q2, _ = _as_frames(skeleton, q)
    fk = forward_kinematics_full(skeleton, q2)
    pj = np.asarray(point_joints, dtype=int)
    x = attached_point_positions(fk.world_T_joint, pj, point_offsets)  # (F, P, 3)
    affects = skeleton.ancestors[pj][:, skeleton.dof_joint]  # (P, D): DOF's joint is an ancestor
    lever = x[:, :, None, :] - fk.dof_pivot_world[:, None, :, :]  # (F, P, D, 3)
    axis = np.broadcast_to(fk.dof_axis_world[:, None], lever.shape)
    col = np.where(skeleton.dof_is_rotation[None, None, :, None], np.cross(axis, lever), axis)
    col = col * affects[None, :, :, None]
    return x, np.swapaxes(col, -1, -2)  # (F, P, 3, D)


def local_transforms(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """``parent_T_joint (J, 4, 4)`` for one pose ``q (D,)``: the matrices the matrix stack multiplies."""
    q = np.asarray(q, dtype=float).reshape(-1)
    out = np.zeros((skeleton.n_joints, 4, 4))
    d0 = 0
    for j, dofs in enumerate(skeleton.joint_dofs):
        t = np.array(skeleton.offsets[j], dtype=float)
        R = np.array(skeleton.rest_rotations[j])
        for k, d in enumerate(dofs):
            if skeleton.dof_is_rotation[d0 + k]:
                R = R @ matrix_from_axis_angle(np.array(d.axis), q[d0 + k])
            else:
                t = t + q[d0 + k] * np.array(d.axis)
        out[j, :3, :3] = R
        out[j, :3, 3] = t
        out[j, 3, 3] = 1.0
        d0 += len(dofs)
    return out


def forward_kinematics_matrix_stack(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """The seed's recursive traversal with an explicit matrix stack, for one pose ``q (D,)``.

    ``draw_tree(node)``: push a copy of the current matrix, multiply by the node's local matrix, "draw"
    (record the matrix), recurse into the children, pop. Returns ``world_T_joint (J, 4, 4)``. It is the
    reference that :func:`forward_kinematics` is tested against; use that one for real work.
    """
    local = local_transforms(skeleton, q)
    out = np.zeros_like(local)
    stack = [np.eye(4)]

    def draw_tree(j: int) -> None:
        stack.append(stack[-1].copy())  # glPushMatrix
        stack[-1] = stack[-1] @ local[j]  # glMultMatrix(node.m)
        out[j] = stack[-1]  # node.draw()
        for c in skeleton.children(j):
            draw_tree(c)
        stack.pop()  # glPopMatrix

    for r in skeleton.roots:
        draw_tree(r)
    return out
