"""The errors a span between two keys leaves: measured points, batched FK from channels, span evaluators.

A span ``i → j`` between two keys is *feasible* when every frame ``i < k < j`` is reconstructed within
the tolerance at every measured point (every joint origin, and a tip beyond each rotating leaf). The
evaluators here compute those errors for many (start, end, frame) triples at once, for whole poses
(:class:`PoseSpanErrors`) or one joint's channels under per-joint budgets (:class:`JointSpanErrors`).
"""

from __future__ import annotations

import abc

import numpy as np

from mocap.channels import (
    Channels,
    channel_layout,
    channel_rates,
    channels_from_q,
    dof_rates,
)
from mocap.interpolation import fit_span_tangents, interpolate_channels
from mocap.keyframes import Keyframes
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.motion import Motion
from mocap.quaternions import quaternion_multiply
from mocap.skeleton import Skeleton
from retarget.keyframes.channel_kinematics import ChannelKinematics

__all__ = ["JointSpanErrors", "PoseSpanErrors", "SpanErrors", "keyframe_errors", "measurement_points",
           "point_positions", "span_rates"]

# Triples (start, end, frame) evaluated per batch, per 24 joints (bounds the temporary arrays).
_BATCH = 8192


# --- measured points -----------------------------------------------------------------------------
def measurement_points(skeleton: Skeleton, *, tips: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The points whose error is bounded: ``(joints (P,), offsets (P, 3))`` in the joint frames, metres.

    Every joint origin, then (``tips=True``) for each leaf joint with a rotation DOF a tip at the end of
    its incoming bone continued one bone length (``R_restᵀ · offset``), skipped for bones shorter than
    1 mm. Joint origins come first, in joint order.
    """
    J = skeleton.n_joints
    joints = list(range(J))
    offsets = [np.zeros(3)] * J
    if tips:
        has_child = np.zeros(J, dtype=bool)
        has_child[skeleton.parents[skeleton.parents >= 0]] = True
        for j in range(J):
            rotates = any(d.kind == "rotation" for d in skeleton.joint_dofs[j])
            bone = skeleton.offsets[j]
            if not has_child[j] and rotates and skeleton.parents[j] >= 0 and np.linalg.norm(bone) > 1e-3:
                joints.append(j)
                offsets.append(skeleton.rest_rotations[j].T @ bone)
    return np.array(joints, dtype=np.int64), np.array(offsets, dtype=float).reshape(-1, 3)


def point_positions(skeleton: Skeleton, q: np.ndarray, points: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """World positions ``(F, P, 3)`` metres of ``points`` for poses ``q (F, D)`` (reference FK)."""
    T = forward_kinematics(skeleton, np.atleast_2d(q))
    return attached_point_positions(T, points[0], points[1])


def keyframe_errors(motion: Motion, keys: Keyframes, *, tips: bool = True) -> np.ndarray:
    """Position error ``(F, P)`` metres of the reconstruction from ``keys`` against ``motion``.

    Independent of the search: ``keys.reconstruct()`` then forward kinematics.
    """
    pts = measurement_points(motion.skeleton, tips=tips)
    ref = point_positions(motion.skeleton, motion.q, pts)
    rec = point_positions(motion.skeleton, keys.reconstruct(), pts)
    return np.linalg.norm(rec - ref, axis=-1)


def _subset(ch: Channels, rot: np.ndarray, trans: np.ndarray) -> Channels:
    return Channels(ch.rot[:, rot], ch.trans[:, trans])


# --- span evaluators --------------------------------------------------------------------------
class SpanErrors(abc.ABC):
    """Normalised error (error / budget; ≤ 1 is within bounds) of frames ``k`` inside spans ``i → j``.

    Subclasses implement :meth:`_frame_errors` and may precompute per-edge data (cubic tangents) in
    :meth:`edge_context`; the search code only calls :meth:`edge_errors` and :meth:`feasible_edges`.
    """

    rate: float
    n_frames: int
    batch: int = _BATCH
    spans: _ChannelSpans

    def edge_context(self, i: np.ndarray, j: np.ndarray):
        """Per-edge data for spans ``i → j`` (the fitted cubic tangents), or None."""
        return self.spans.edge_tangents(i, j)

    @abc.abstractmethod
    def _frame_errors(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, tangents,
                      screen: bool = False) -> np.ndarray:
        """Error (m) of frame ``k`` inside span ``i → j`` interpolated with ``tangents``.

        ``screen``: a cheaper value that is still a lower bound (used only to reject spans)."""

    def frame_errors(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, ctx=None,
                     edge: np.ndarray | None = None, screen: bool = False) -> np.ndarray:
        if ctx is not None and edge is None:
            raise ValueError("frame_errors: the span tangents ctx need the edge index of each frame")
        out = np.empty(k.size)
        for s in range(0, k.size, self.batch):
            sl = slice(s, s + self.batch)
            tg = None if ctx is None or edge is None else (ctx[0].take(edge[sl]), ctx[1].take(edge[sl]))
            out[sl] = self._frame_errors(i[sl], j[sl], k[sl], tg, screen)
        return out

    def edge_errors(self, i, j, ctx=None) -> np.ndarray:
        """Max normalised error over the interior of each span ``i[e] → j[e]`` (0 for ``j = i + 1``)."""
        j = np.asarray(j, dtype=np.int64)
        i = np.broadcast_to(np.asarray(i, dtype=np.int64), j.shape)
        if ctx is None:
            ctx = self.edge_context(i, j)
        n_int = np.maximum(j - i - 1, 0)
        out = np.zeros(j.size)
        tot = int(n_int.sum())
        if tot == 0:
            return out
        edge = np.repeat(np.arange(j.size), n_int)
        start = np.cumsum(n_int) - n_int
        k = i[edge] + 1 + (np.arange(tot) - start[edge])
        e = self.frame_errors(i[edge], j[edge], k, ctx, edge)
        np.maximum.at(out, edge, e)
        return out

    def screen_edges(self, i, j, *, probes=((0.5,), (0.25, 0.75), (0.125, 0.375, 0.625, 0.875)),
                     ctx=None) -> np.ndarray:
        """Mask of the spans ``i[e] → j[e]`` not yet refuted at the probe fractions (a cheap first pass).

        ``probes`` in rounds: the spans still alive are evaluated at all the fractions of a round in one
        call (the cost of a call, not of a frame, is what a round saves). ``ctx``: :meth:`edge_context`
        of these spans if already made."""
        j = np.asarray(j, dtype=np.int64)
        i = np.broadcast_to(np.asarray(i, dtype=np.int64), j.shape)
        if ctx is None:
            ctx = self.edge_context(i, j)
        alive = np.ones(j.size, dtype=bool)
        span = j - i
        for fractions in probes:
            idx = np.flatnonzero(alive & (span >= 2))
            if idx.size == 0:
                break
            rows = np.tile(idx, len(fractions))
            p = np.repeat(np.asarray(fractions, dtype=float), idx.size)
            k = i[rows] + np.clip(np.rint(p * span[rows]).astype(np.int64), 1, span[rows] - 1)
            e = self.frame_errors(i[rows], j[rows], k, ctx, rows, screen=True)
            alive[rows[e > 1.0]] = False
        return alive

    def feasible_edges(self, i, j) -> np.ndarray:
        """Boolean mask of the feasible spans ``i[e] → j[e]``: screened at probes, then every frame."""
        j = np.asarray(j, dtype=np.int64)
        i = np.broadcast_to(np.asarray(i, dtype=np.int64), j.shape)
        alive = self.screen_edges(i, j)
        idx = np.flatnonzero(alive)
        if idx.size:
            alive[idx] = self.edge_errors(i[idx], j[idx]) <= 1.0
        return alive


class _ChannelSpans:
    """Interpolated channels of frames ``k`` inside spans ``i → j`` of a dense motion."""

    def __init__(self, ch: Channels, rates: Channels | None, rate: float, interpolation: str):
        self.ch = ch
        self.rates = rates
        self.rate = rate
        self.interpolation = interpolation

    def edge_tangents(self, i: np.ndarray, j: np.ndarray) -> tuple[Channels, Channels] | None:
        """Cubic tangents of spans ``i → j``, fitted exactly as :meth:`Keyframes.from_motion` fits them."""
        if self.interpolation != "cubic":
            return None
        if self.rates is None:
            raise ValueError("cubic spans need the channels' rates (span_rates)")
        return fit_span_tangents(self.ch, self.rates, i, j, self.rate)

    def nlerp(self, i: np.ndarray, j: np.ndarray, k: np.ndarray) -> Channels:
        """Blender's ``LINEAR``: quaternion components lerped (the second key in the first's hemisphere), normalised."""
        u = ((k - i) / (j - i))[:, None, None]
        a, b = self.ch.rot[i], self.ch.rot[j]
        b = np.where(np.sum(a * b, axis=-1, keepdims=True) < 0.0, -b, b)
        rot = (1.0 - u) * a + u * b
        ta, tb = self.ch.trans[i], self.ch.trans[j]
        return Channels(rot / np.linalg.norm(rot, axis=-1, keepdims=True), ta + u[:, :, 0] * (tb - ta))

    def __call__(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, tangents=None) -> Channels:
        u = (k - i) / (j - i)
        dt = (j - i) / self.rate
        if self.interpolation == "slerp":
            return interpolate_channels(self.ch.take(i), self.ch.take(j), u, dt, method="slerp")
        if tangents is None:
            tangents = self.edge_tangents(i, j)
        return interpolate_channels(self.ch.take(i), self.ch.take(j), u, dt, method="cubic",
                                    out_a=tangents[0], in_b=tangents[1])


def span_rates(motion: Motion, ch_layout, interpolation: str) -> Channels | None:
    if interpolation != "cubic":
        return None
    return channel_rates(ch_layout, motion.q, dof_rates(motion.skeleton, motion.q, motion.times))


class PoseSpanErrors(SpanErrors):
    """Every measured point, every joint interpolated between the same two keys.

    For slerp keys (``nlerp=True``, the default) a frame's error is the larger of slerp's (three.js
    plays glTF ``LINEAR`` rotations so) and nlerp's (Blender does), so that the bound holds in both.
    """

    def __init__(self, motion: Motion, interpolation: str, tolerance: float,
                 points: tuple[np.ndarray, np.ndarray], *, nlerp: bool = True):
        sk = motion.skeleton
        self.rate = motion.rate
        self.n_frames = motion.n_frames
        self.tolerance = float(tolerance)
        lay = channel_layout(sk)
        self.kin = ChannelKinematics(sk, points)
        self.spans = _ChannelSpans(channels_from_q(lay, motion.q), span_rates(motion, lay, interpolation),
                                   motion.rate, interpolation)
        self.ref = self.kin.positions(self.spans.ch)  # (F, P, 3), the reference FK's to ~1e-12 m
        self.batch = max(256, int(_BATCH * 24 / max(sk.n_joints, 1)))
        self.nlerp = bool(nlerp) and interpolation == "slerp"

    def _frame_errors(self, i, j, k, tangents, screen=False):
        ch = self.spans(i, j, k, tangents)
        ref = self.ref[k]
        nlerp = self.nlerp and not screen  # slerp's error alone is a lower bound: enough to reject
        if nlerp:  # the worse of slerp (three.js) and nlerp (Blender), in one evaluation
            nl = self.spans.nlerp(i, j, k)
            ch = Channels(np.concatenate([ch.rot, nl.rot]), np.concatenate([ch.trans, nl.trans]))
            ref = np.concatenate([ref, ref])
        pos = self.kin.positions(ch)
        err = np.sqrt(np.sum((pos - ref) ** 2, axis=-1)).max(axis=-1)
        if nlerp:
            err = np.maximum(err[:k.size], err[k.size:])
        return err / self.tolerance


class JointSpanErrors(SpanErrors):
    """One joint's channels: ``max(θ / δ, |Δt| / ε)`` with rotation error angle ``θ``, translation error ``Δt``."""

    def __init__(self, motion: Motion, interpolation: str, joint: int, angle_budget: float,
                 trans_budget: float, ch: Channels, rates: Channels | None):
        lay = channel_layout(motion.skeleton)
        self.rate = motion.rate
        self.n_frames = motion.n_frames
        self.rot = np.array(lay.joint_rot[joint], dtype=np.int64)
        self.trans = np.flatnonzero(lay.trans_joint == joint)
        self.trans_axis = lay.trans_axis[self.trans]
        sub = _subset(ch, self.rot, self.trans)
        self.spans = _ChannelSpans(sub, None if rates is None else _subset(rates, self.rot, self.trans),
                                   motion.rate, interpolation)
        self.true_ch = sub
        self.true_quat = self._quat(sub)
        self.angle_budget = float(angle_budget)
        self.trans_budget = float(trans_budget)

    def _quat(self, ch: Channels) -> np.ndarray | None:
        """The joint's DOF rotation as a quaternion ``(B, 4)`` (None without rotation DOFs)."""
        if self.rot.size == 0:
            return None
        quat = ch.rot[:, 0]
        for m in range(1, self.rot.size):
            quat = quaternion_multiply(quat, ch.rot[:, m])
        return quat

    def _frame_errors(self, i, j, k, tangents, screen=False):
        ch = self.spans(i, j, k, tangents)
        err = np.zeros(k.size)
        quat = self._quat(ch)
        if quat is not None and self.true_quat is not None:  # both None without rotations
            d = np.abs(np.sum(quat * self.true_quat[k], axis=-1)) / np.linalg.norm(quat, axis=-1)
            err = np.maximum(err, 2.0 * np.arccos(np.clip(d, 0.0, 1.0)) / self.angle_budget)
        if self.trans.size:
            dt_vec = (ch.trans - self.true_ch.trans[k]) @ self.trans_axis
            err = np.maximum(err, np.linalg.norm(dt_vec, axis=-1) / self.trans_budget)
        return err

