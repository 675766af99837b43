"""Placing a skeleton's root: the translation DOFs above a joint set so that the joint follows a path.

A translation DOF moves its joint's subtree rigidly along its world axis, so the world transforms
of a placed pose are those of the pose with the translations at zero, shifted; one FK serves every
placement of the same rotations (a retarget places its root twice: on the scaled pelvis path, then
with the floor offset).
"""

from __future__ import annotations

import numpy as np

from mocap.kinematics import FKResult, forward_kinematics_full
from mocap.skeleton import Skeleton

__all__ = ["place_root", "root_unplaced"]


def place_root(skeleton: Skeleton, q: np.ndarray, joint: int, position: np.ndarray,
               unplaced: FKResult | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Set the translation DOFs above ``joint`` so that it sits at ``position (F, 3)`` (least squares).

    Returns ``q (F, D)`` and its world transforms ``(F, J, 4, 4)``. ``unplaced`` is the FK of ``q``
    with those DOFs at 0 (:func:`root_unplaced`; computed if None). A translation DOF moves its
    joint's subtree rigidly along its world axis, so the placed transforms are the unplaced ones
    shifted: one FK serves every placement of the same rotations.
    """
    trans = _root_translations(skeleton, joint)
    out = np.array(q, float)
    fk = root_unplaced(skeleton, out, joint) if unplaced is None else unplaced
    if not trans:  # nothing to place: the unplaced pose is the pose
        return out, fk.world_T_joint.copy()
    delta = position - fk.world_T_joint[:, joint, :3, 3]
    A = np.swapaxes(fk.dof_axis_world[:, trans], -1, -2)  # (F, 3, k)
    out[:, trans] = np.clip(np.einsum("fka,fa->fk", np.linalg.pinv(A), delta),
                            skeleton.lower[trans], skeleton.upper[trans])
    T = fk.world_T_joint.copy()
    origins = T[..., :3, 3]  # a view (F, J, 3)
    for k, i in enumerate(trans):
        moved = skeleton.ancestors[:, skeleton.dof_joint[i]]  # the DOF's joint and its subtree
        origins[:, moved] += (A[:, :, k] * out[:, i, None])[:, None, :]
    return out, T


def _root_translations(skeleton: Skeleton, joint: int) -> list[int]:
    return [i for i in range(skeleton.n_dofs)
            if not skeleton.dof_is_rotation[i] and skeleton.ancestors[joint, skeleton.dof_joint[i]]]


def root_unplaced(skeleton: Skeleton, q: np.ndarray, joint: int) -> FKResult:
    """FK of ``q (F, D)`` with the translation DOFs above ``joint`` at 0 (for :func:`place_root`)."""
    out = np.array(q, float)
    out[:, _root_translations(skeleton, joint)] = 0.0
    return forward_kinematics_full(skeleton, out)
