"""Forward kinematics from interpolated channels for large batches of poses: the key search's inner loop.

The reference FK (:func:`mocap.kinematics.forward_kinematics`) builds 4×4 matrices from DOF angles.
The search instead has channel quaternions (:mod:`mocap.channels`) for thousands of (span, frame)
pairs at once, and wants only the world positions of the measured points. Composing quaternions and
rotating vectors component by component (arrays ``(B, n)`` per component, joints grouped by depth)
does that with a few dozen elementwise numpy operations per tree level on arrays stored component
first ``(C, J, B)``, where stacked 3×3 matrix products over small trailing axes cost far more per pose.
"""

from __future__ import annotations

import copy

import numpy as np

from mocap.channels import Channels, channel_layout, channels_from_q
from mocap.quaternions import quaternion_from_matrix
from mocap.skeleton import Skeleton

__all__ = ["ChannelKinematics", "channel_joint_positions"]


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions stored component first, ``(4, …)`` as ``(x, y, z, w)``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.stack((aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz))


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v (3, …)`` rotated by unit quaternions ``q (4, …)``: ``v + 2w(u×v) + 2u×(u×v)``."""
    x, y, z, w = q
    vx, vy, vz = v
    cx = 2.0 * (y * vz - z * vy)
    cy = 2.0 * (z * vx - x * vz)
    cz = 2.0 * (x * vy - y * vx)
    return np.stack((vx + w * cx + (y * cz - z * cy),
                     vy + w * cy + (z * cx - x * cz),
                     vz + w * cz + (x * cy - y * cx)))


class ChannelKinematics:
    """World positions of points attached to joints, from channel values batched ``(B, …)``.

    Parameters
    ----------
    skeleton : Skeleton
    points : ``(joints (P,), offsets (P, 3))`` metres in the joint frames
        (:func:`retarget.keyframes.span_errors.measurement_points`)
    """

    def __init__(self, skeleton: Skeleton, points: tuple[np.ndarray, np.ndarray]):
        lay = self.layout = channel_layout(skeleton)
        J = skeleton.n_joints
        parents = np.asarray(skeleton.parents)
        self.rest = quaternion_from_matrix(np.array(skeleton.rest_rotations)).reshape(J, 4)  # (J, 4)
        self.offsets = np.array(skeleton.offsets, dtype=float).reshape(J, 3)
        depth = np.zeros(J, dtype=np.int64)
        for j in range(J):  # parents come before children
            depth[j] = 0 if parents[j] < 0 else depth[parents[j]] + 1
        self.levels = [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)] if J else []
        self.parents = parents
        # rotation channels by their rank within their joint (products in DOF order)
        self.rot_groups = [(np.flatnonzero(lay.rot_order == m), lay.rot_joint[lay.rot_order == m])
                           for m in range(int(lay.rot_order.max()) + 1 if lay.n_rot else 0)]
        A = np.zeros((lay.n_trans, J * 3))
        for c in range(lay.n_trans):
            A[c, 3 * lay.trans_joint[c]:3 * lay.trans_joint[c] + 3] = lay.trans_axis[c]
        self.trans_map = A  # (T, 3J): translation DOFs → joint offsets
        self.point_joint = np.asarray(points[0], dtype=np.int64)
        self.point_offset = np.asarray(points[1], dtype=float).reshape(-1, 3)

    def single_precision(self) -> ChannelKinematics:
        """A copy that computes in float32 (from float32 channels): ~2.5× faster, ~1e-6 m off — for
        trials whose outcome is measured again in double precision."""
        out = copy.copy(self)
        for name in ("rest", "offsets", "trans_map", "point_offset"):
            setattr(out, name, getattr(self, name).astype(np.float32))
        return out

    def positions(self, ch: Channels) -> np.ndarray:
        """``(B, P, 3)`` metres for channels ``ch.rot (B, R, 4)`` (unit quaternions), ``ch.trans (B, T)``."""
        B = ch.rot.shape[0]
        J = self.rest.shape[0]
        # component-major (C, J, B): a tree level's joints are whole rows, operations stay in cache
        q = np.repeat(self.rest.T[:, :, None], B, axis=2)  # local, then world rotations (4, J, B)
        rot = np.ascontiguousarray(ch.rot.transpose(2, 1, 0))  # (4, R, B)
        for chs, js in self.rot_groups:
            q[:, js] = _qmul(q[:, js], rot[:, chs])
        t = np.repeat(self.offsets.T[:, :, None], B, axis=2)  # (3, J, B)
        if self.trans_map.shape[0]:
            t += (ch.trans @ self.trans_map).reshape(B, J, 3).transpose(2, 1, 0)
        for js in self.levels[1:]:
            ps = self.parents[js]
            qp = q[:, ps]
            t[:, js] = _rotate(qp, t[:, js]) + t[:, ps]
            q[:, js] = _qmul(qp, q[:, js])
        pj = self.point_joint
        off = self.point_offset.T[:, :, None]  # (3, P, 1)
        out = _rotate(q[:, pj], off) + t[:, pj]  # (3, P, B)
        return out.transpose(2, 1, 0)


def channel_joint_positions(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """Joint positions ``(F, J, 3)`` metres of DOF values ``q (F, D)``: what
    :func:`mocap.kinematics.joint_positions` gives, by quaternions (~3× faster)."""
    J = skeleton.n_joints
    kin = ChannelKinematics(skeleton, (np.arange(J), np.zeros((J, 3))))
    return kin.positions(channels_from_q(kin.layout, np.asarray(q, float)))
