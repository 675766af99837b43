"""Keyframe extraction with a guaranteed bound on joint-position error.

Given a motion and a tolerance ``τ`` (metres), choose key frames so that interpolating between them
(:mod:`mocap.interpolation`: slerp of joint rotations and lerp of translations, or glTF-style cubic
Hermite) keeps every measured point within ``τ`` of where it was, on every frame. The measured points
are every joint origin in world space (root included) and, by default, a *tip* one bone-length beyond
each leaf joint that rotates (a hand, a head, a toe), so that a leaf's own rotation counts too.

Spans and feasibility
    A span ``i → j`` between two keys is *feasible* when every frame ``i < k < j`` is reconstructed
    within ``τ``; a key set is valid iff all its consecutive spans are. Feasibility is **not monotone**
    in ``j`` (a longer span can be feasible when a shorter one from the same key is not — even for
    plain linear interpolation of one coordinate), so no search below assumes it.

``method="greedy"``
    From each key, push the span as far as it stays feasible: the first 16 ends together (the next key
    goes before the first failure), then doubling and narrowing. O(keys · span · log span) frame
    evaluations, vectorised.
``method="optimal"``
    Fewest keys: breadth-first search over the DAG of frames whose edges are *all* the feasible spans.
    Every frame is expanded once, towards every end not reached yet, and the scan of ends is never cut
    at the first failing span. What keeps it fast without losing optimality:

    * an edge is tested only if it could improve its end's key count (BFS layers);
    * a sound cut-off from the root translation, which the interpolation makes a polynomial of time
      through ``x_i``: a line for slerp, a cubic for cubic. If no such polynomial can stay within ``τ``
      (per axis) of the interior frames ``i+1 … m``, no span from ``i`` ending after ``m`` can be
      feasible, since its interior contains those frames. For slerp the test is exact (the velocity
      ``(x_j − x_i)/(j − i)`` must lie in the intersection of ``[(x_k − x_i ∓ τ)/(k − i)]``, which only
      shrinks); for cubic it is a fourth-divided-difference test on four interior frames;
    * candidate spans are screened at a few probe frames, only survivors are checked on every frame.

    The greedy solution's spans are added to the graph, so the optimum is never worse than greedy.
    ``max_span`` (frames) optionally caps span lengths for both methods (the optimum is then over the
    capped graph, and the result says ``exhaustive=False``). A motion whose root hardly moves gets no
    help from the cut-off: then the cost grows with the square of the segment length between forced keys.

Foot contacts
    Keys are forced on the first and last frame of every foot-contact run (given ``(F, 2)`` booleans
    or found by :func:`detect_foot_contacts`), so the feet are exact where they plant and lift and the
    reduction does not bring back sliding. Forced keys split the clip into independent segments.

Per-joint keys (``per_joint=True``)
    Each joint gets its own key times. The position error of a point is bounded exactly by
    ``Σ_ancestors (θₙ·dₙ + |Δtₙ|)`` (``θₙ`` the joint's rotation error angle, ``dₙ`` the distance from
    that joint to the point, ``Δtₙ`` its translation error), so the tolerance is split into per-joint
    angle and translation budgets that guarantee the bound; the budgets are then relaxed by bisection on
    a common factor, each candidate verified on the real reconstruction.

Every result is measured independently of the search: the keys are reconstructed into ``q`` with
:meth:`mocap.interpolation.Keyframes.reconstruct` and run through :func:`mocap.kinematics.forward_kinematics`.
"""

from __future__ import annotations

import abc
import itertools
import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.errors import FormatError, SpecificationError
from mocap.interpolation import (
    Channels,
    Keyframes,
    channel_layout,
    channel_rates,
    channels_from_q,
    check_interpolation,
    dof_rates,
    fit_span_tangents,
    interpolate_channels,
    matrix_from_quaternion,
    quaternion_multiply,
    rate_tangents,
)
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.motion import Motion
from mocap.skeleton import Skeleton
from retarget.keyframe_contacts import (
    contact_key_frames,
    detect_foot_contacts,
    foot_joints,
)

__all__ = [
    "METHODS",
    "KeyframeResult",
    "UniformResult",
    "contact_key_frames",
    "detect_foot_contacts",
    "extract_keyframes",
    "foot_joints",
    "keyframe_errors",
    "load_keyframes_json",
    "measurement_points",
    "point_positions",
    "save_keyframes_json",
    "uniform_baseline",
    "uniform_frames",
    "uniform_keyframes",
]

#: Search methods of :func:`extract_keyframes`.
METHODS = ("greedy", "optimal")

#: A reconstruction may exceed the tolerance by this much (metres) through rounding alone.
ROUNDING_SLACK = 1e-9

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


# --- batched forward kinematics from channels ------------------------------------------------------
class _ChannelKinematics:
    """Point positions from interpolated channels, for batches of poses (the search's inner loop)."""

    def __init__(self, skeleton: Skeleton, points: tuple[np.ndarray, np.ndarray]):
        self.skeleton = skeleton
        self.layout = lay = channel_layout(skeleton)
        J = skeleton.n_joints
        self.R_rest = np.array(skeleton.rest_rotations)
        self.offsets = np.array(skeleton.offsets)
        depth = np.zeros(J, dtype=np.int64)
        for j in range(J):
            depth[j] = 0 if skeleton.parents[j] < 0 else depth[skeleton.parents[j]] + 1
        self.levels = [np.flatnonzero(depth == d) for d in range(int(depth.max()) + 1)]
        self.level_parents = [skeleton.parents[js] for js in self.levels]
        self.rot_groups = []  # rotation channels by their position within the joint
        for m in range(int(lay.rot_order.max()) + 1 if lay.n_rot else 0):
            chs = np.flatnonzero(lay.rot_order == m)
            self.rot_groups.append((chs, lay.rot_joint[chs]))
        A = np.zeros((lay.n_trans, J, 3))
        for c in range(lay.n_trans):
            A[c, lay.trans_joint[c]] = lay.trans_axis[c]
        self.trans_map = A
        self.point_joint, self.point_offset = points

    def positions(self, ch: Channels) -> np.ndarray:
        """``(B, P, 3)`` metres for channel values batched ``(B, …)``."""
        lay = self.layout
        B = ch.rot.shape[0]
        R = np.broadcast_to(self.R_rest, (B,) + self.R_rest.shape).copy()
        for chs, js in self.rot_groups:
            R[:, js] = R[:, js] @ matrix_from_quaternion(ch.rot[:, chs])
        t = np.broadcast_to(self.offsets, (B,) + self.offsets.shape).copy()
        if lay.n_trans:
            t += np.einsum("bc,cjx->bjx", ch.trans, self.trans_map)
        Rw = np.empty_like(R)
        tw = np.empty_like(t)
        for js, ps in zip(self.levels, self.level_parents):
            roots = ps < 0
            if np.all(roots):
                Rw[:, js] = R[:, js]
                tw[:, js] = t[:, js]
                continue
            jr, pr = js[roots], js[~roots]
            if jr.size:
                Rw[:, jr] = R[:, jr]
                tw[:, jr] = t[:, jr]
            pp = ps[~roots]
            Rp = Rw[:, pp]
            Rw[:, pr] = Rp @ R[:, pr]
            tw[:, pr] = np.einsum("bjxy,bjy->bjx", Rp, t[:, pr]) + tw[:, pp]
        pj = self.point_joint
        return np.einsum("bpxy,py->bpx", Rw[:, pj], self.point_offset) + tw[:, pj]


def _subset(ch: Channels, rot: np.ndarray, trans: np.ndarray) -> Channels:
    return Channels(ch.rot[:, rot], ch.trans[:, trans])


# --- span evaluators --------------------------------------------------------------------------
class _SpanErrors(abc.ABC):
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
    def _frame_errors(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, tangents) -> np.ndarray:
        """Error (m) of frame ``k`` inside span ``i → j`` interpolated with ``tangents``."""

    def frame_errors(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, ctx=None,
                     edge: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(k.size)
        for s in range(0, k.size, self.batch):
            sl = slice(s, s + self.batch)
            tg = None if ctx is None else (ctx[0].take(edge[sl]), ctx[1].take(edge[sl]))
            out[sl] = self._frame_errors(i[sl], j[sl], k[sl], tg)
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

    def screen_edges(self, i, j, *, probes=(0.5, 0.25, 0.75, 0.125, 0.375, 0.625, 0.875)) -> np.ndarray:
        """Mask of the spans ``i[e] → j[e]`` not yet refuted at the probe fractions (a cheap first pass)."""
        j = np.asarray(j, dtype=np.int64)
        i = np.broadcast_to(np.asarray(i, dtype=np.int64), j.shape)
        ctx = self.edge_context(i, j)
        alive = np.ones(j.size, dtype=bool)
        span = j - i
        for p in probes:
            idx = np.flatnonzero(alive & (span >= 2))
            if idx.size == 0:
                break
            k = i[idx] + np.clip(np.rint(p * span[idx]).astype(np.int64), 1, span[idx] - 1)
            e = self.frame_errors(i[idx], j[idx], k, ctx, idx)
            alive[idx[e > 1.0]] = False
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
        return fit_span_tangents(self.ch, self.rates, i, j, self.rate)

    def __call__(self, i: np.ndarray, j: np.ndarray, k: np.ndarray, tangents=None) -> Channels:
        u = (k - i) / (j - i)
        dt = (j - i) / self.rate
        if self.interpolation == "slerp":
            return interpolate_channels(self.ch.take(i), self.ch.take(j), u, dt, method="slerp")
        if tangents is None:
            tangents = self.edge_tangents(i, j)
        return interpolate_channels(self.ch.take(i), self.ch.take(j), u, dt, method="cubic",
                                    out_a=tangents[0], in_b=tangents[1])


def _rates(motion: Motion, ch_layout, interpolation: str) -> Channels | None:
    if interpolation != "cubic":
        return None
    return channel_rates(ch_layout, motion.q, dof_rates(motion.skeleton, motion.q, motion.times))


class _PoseSpanErrors(_SpanErrors):
    """Every measured point, every joint interpolated between the same two keys."""

    def __init__(self, motion: Motion, interpolation: str, tolerance: float,
                 points: tuple[np.ndarray, np.ndarray]):
        sk = motion.skeleton
        self.rate = motion.rate
        self.n_frames = motion.n_frames
        self.tolerance = float(tolerance)
        lay = channel_layout(sk)
        self.kin = _ChannelKinematics(sk, points)
        self.spans = _ChannelSpans(channels_from_q(lay, motion.q), _rates(motion, lay, interpolation),
                                   motion.rate, interpolation)
        self.ref = point_positions(sk, motion.q, points)
        self.batch = max(256, int(_BATCH * 24 / max(sk.n_joints, 1)))

    def _frame_errors(self, i, j, k, tangents):
        pos = self.kin.positions(self.spans(i, j, k, tangents))
        err = np.sqrt(np.sum((pos - self.ref[k]) ** 2, axis=-1)).max(axis=-1)
        return err / self.tolerance


class _JointSpanErrors(_SpanErrors):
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

    def _frame_errors(self, i, j, k, tangents):
        ch = self.spans(i, j, k, tangents)
        err = np.zeros(k.size)
        quat = self._quat(ch)
        if quat is not None:
            d = np.abs(np.sum(quat * self.true_quat[k], axis=-1)) / np.linalg.norm(quat, axis=-1)
            err = np.maximum(err, 2.0 * np.arccos(np.clip(d, 0.0, 1.0)) / self.angle_budget)
        if self.trans.size:
            dt_vec = (ch.trans - self.true_ch.trans[k]) @ self.trans_axis
            err = np.maximum(err, np.linalg.norm(dt_vec, axis=-1) / self.trans_budget)
        return err


# --- the two searches on one segment ---------------------------------------------------------------
def _greedy_segment(ev: _SpanErrors, a: int, b: int, max_span: int, first_block: int = 16) -> list[int]:
    """Keys ``a … b``, each span pushed as far as a quick search finds it feasible.

    From key ``i`` the ends ``i+2 … i+first_block`` are tested together and, if one fails, the next
    key goes just before the first failure. If all pass, the span is doubled while it stays feasible
    and the last feasible end is then narrowed down between the last success and the first failure
    (eight ends tested per round). Every chosen span is checked on every frame, so the bound holds;
    because feasibility is not monotone the result is a good solution, not the fewest keys.
    """
    keys = [a]
    i = a
    while i < b:
        limit = min(b, i + max_span)
        js = np.arange(i + 2, min(i + first_block, limit) + 1)
        reach = i + 1
        if js.size:
            bad = np.flatnonzero(ev.edge_errors(i, js) > 1.0)
            reach = int(js[bad[0]]) - 1 if bad.size else int(js[-1])
            if not bad.size and reach < limit:
                good, step, fail = reach, first_block, None
                while fail is None and good < limit:
                    nxt = min(limit, good + step)
                    if ev.edge_errors(i, [nxt])[0] <= 1.0:
                        good = nxt
                        step *= 2
                    else:
                        fail = nxt
                while fail is not None and fail - good > 1:
                    cand = np.unique(np.linspace(good, fail, 10).round().astype(np.int64)[1:-1])
                    cand = cand[(cand > good) & (cand < fail)]
                    ok = ev.edge_errors(i, cand) <= 1.0
                    first_bad = np.flatnonzero(~ok)
                    if first_bad.size:
                        fail = int(cand[first_bad[0]])
                        prior = cand[:first_bad[0]]
                        good = int(prior[-1]) if prior.size else good
                    else:
                        good = int(cand[-1])
                reach = good
        keys.append(reach)
        i = reach
    return keys


def _root_cone_limits(root_xyz: np.ndarray, a: int, b: int, tolerance: float, max_span: int) -> np.ndarray:
    """Slerp: for each start ``i`` in ``[a, b)``, the last end ``j`` the root-translation cone allows.

    ``root_xyz (F, R, 3)`` world positions of the root joints, which slerp interpolates linearly: the
    reconstruction at ``k`` is ``x_i + (k − i)·v`` and must lie within ``τ`` of ``x_k`` per axis, so ``v``
    lies in the intersection of ``[(x_k − x_i ∓ τ)/(k − i)]`` over the interior frames. Once it is empty
    for the interior ``i+1 … m``, no span from ``i`` ending after ``m`` is feasible.
    """
    limits = np.full(b - a, b, dtype=np.int64)
    for i in range(a, b - 1):
        ks = np.arange(i + 1, min(b, i + max_span))  # interior frames of the longest span considered
        if ks.size == 0:
            continue
        d = (root_xyz[ks] - root_xyz[i]) / (ks - i)[:, None, None]
        r = tolerance / (ks - i)[:, None, None]
        lo = np.maximum.accumulate(d - r, axis=0)
        hi = np.minimum.accumulate(d + r, axis=0)
        empty = np.any(lo > hi, axis=(1, 2))
        if empty.any():
            limits[i - a] = int(ks[int(np.argmax(empty))])
    return limits


def _root_cubic_limits(root_xyz: np.ndarray, rate: float, a: int, b: int, tolerance: float,
                       max_span: int) -> np.ndarray:
    """Cubic: for each start ``i``, the last end ``j`` not ruled out for the root translation.

    Cubic Hermite makes the root's path over a span a cubic polynomial of time through ``x_i``. If no
    such cubic (whatever its other coefficients) can stay within ``τ`` per axis at the interior frames
    ``i+1 … m``, no span from ``i`` ending after ``m`` can be feasible, because longer spans keep those
    frames inside. The test used is sound but not sharp: a cubic has zero fourth divided difference on
    ``t_i`` and four interior frames ``k₁…k₄``, so ``|Σ wₙ xₙ| ≤ τ Σ_{n≥1} |wₙ|`` (the divided-difference
    weights ``w``) must hold; it is checked on frames spread at ¼, ½, ¾ and 1 of ``i+1 … m``.
    """
    limits = np.full(b - a, b, dtype=np.int64)
    for i in range(a, b - 1):
        m = np.arange(i + 5, min(b, i + max_span))  # last interior frame; needs 4 distinct interior frames
        if m.size == 0:
            continue
        L = (m - i).astype(float)
        ks = np.stack([i + np.maximum(np.rint(L * f).astype(np.int64), n + 1)
                       for n, f in enumerate((0.25, 0.5, 0.75, 1.0))], axis=1)
        ks = np.maximum.accumulate(ks, axis=1)
        ks[:, 1:] = np.maximum(ks[:, 1:], ks[:, :-1] + 1)
        ks = np.minimum(ks, m[:, None])
        ok = np.all(np.diff(ks, axis=1) > 0, axis=1)
        pts = np.concatenate([np.full((m.size, 1), i), ks], axis=1)  # (M, 5) frames
        t = pts / rate
        w = np.ones_like(t)
        for p in range(5):
            for q in range(5):
                if p != q:
                    w[:, p] /= (t[:, p] - t[:, q])
        x = root_xyz[pts]  # (M, 5, R, 3)
        dd = np.abs(np.einsum("mp,mprx->mrx", w, x))
        bound = tolerance * np.abs(w[:, 1:]).sum(axis=1)
        empty = ok & np.any(dd > bound[:, None, None] * (1 + 1e-9), axis=(1, 2))
        if empty.any():
            limits[i - a] = int(m[int(np.argmax(empty))])
    return limits


def _optimal_segment(ev: _SpanErrors, a: int, b: int, max_span: int, greedy: list[int],
                     cone: np.ndarray | None, chunk: int = 8) -> list[int]:
    """Fewest keys ``a … b``: breadth-first search over the DAG of feasible spans.

    Layer ``L`` holds the frames first reached with ``L`` keys. Each frame is expanded once, towards
    every end not yet reached (within ``max_span`` and the root cut-off ``cone``), never stopping at
    the first infeasible span. The frames of a layer are expanded in chunks, farthest first: a chunk's
    candidate spans are screened together at probe frames, then checked on every frame start by start,
    so that ends already reached from a farther frame are not checked again. The search stops as
    soon as the segment's end is reached. Spans ``i → i+1`` and the greedy
    solution's spans are known to be feasible and added without a test.
    """
    n = b - a + 1
    big = np.iinfo(np.int64).max // 4
    count = np.full(n, big, dtype=np.int64)
    prev = np.full(n, -1, dtype=np.int64)
    count[0] = 1
    greedy_next = dict(itertools.pairwise(greedy))
    frontier = np.array([a], dtype=np.int64)
    level = 1
    while count[n - 1] >= big and frontier.size:
        nxt = level + 1
        for i in frontier:
            for j in (i + 1, greedy_next.get(int(i))):
                if j is not None and j <= b and count[j - a] > nxt:
                    count[j - a] = nxt
                    prev[j - a] = i
        order = frontier[::-1]
        for c0 in range(0, order.size, chunk):
            starts, ends = [], []
            for i in order[c0:c0 + chunk]:
                jmax = min(b, int(i) + max_span)
                if cone is not None:
                    jmax = min(jmax, int(cone[i - a]))
                if jmax < i + 2:
                    continue
                cand = np.arange(i + 2, jmax + 1)
                cand = cand[count[cand - a] > nxt]
                starts.append(np.full(cand.size, i))
                ends.append(cand)
            if not starts:
                continue
            si = np.concatenate(starts)
            ej = np.concatenate(ends)
            if si.size == 0:
                continue
            alive = ev.screen_edges(si, ej)
            # full checks start by start, skipping ends an earlier (farther) start already reached
            for i in order[c0:c0 + chunk]:
                sel = alive & (si == i)
                sel[sel] = count[ej[sel] - a] > nxt
                if not sel.any():
                    continue
                js = ej[sel]
                for j in js[ev.edge_errors(i, js) <= 1.0]:
                    if count[j - a] > nxt:
                        count[j - a] = nxt
                        prev[j - a] = i
                if count[n - 1] <= nxt:
                    break
            if count[n - 1] <= nxt:  # the end is reached: no later frame of this layer can do better
                break
        frontier = np.flatnonzero(count == nxt) + a
        level = nxt
    path = [b]
    while path[-1] != a:
        path.append(int(prev[path[-1] - a]))
    return path[::-1]


def _search(ev: _SpanErrors, method: str, forced: np.ndarray, max_span: int,
            cone_xyz: np.ndarray | None, tolerance: float, interpolation: str = "slerp") -> tuple[np.ndarray, int]:
    """Keys over the whole clip, segment by segment between forced keys: ``(frames, greedy count)``."""
    keys: list[int] = [int(forced[0])]
    n_greedy = 1
    for a, b in itertools.pairwise(forced):
        a, b = int(a), int(b)
        g = _greedy_segment(ev, a, b, max_span)
        n_greedy += len(g) - 1
        if method == "optimal":
            cone = None
            if cone_xyz is not None:
                cone = (_root_cone_limits(cone_xyz, a, b, tolerance, max_span) if interpolation == "slerp"
                        else _root_cubic_limits(cone_xyz, ev.rate, a, b, tolerance, max_span))
            seg = _optimal_segment(ev, a, b, max_span, g, cone)
            if len(seg) > len(g):  # cannot happen: greedy's spans are in the graph
                seg = g
        else:
            seg = g
        keys.extend(seg[1:])
    return np.array(keys, dtype=np.int64), n_greedy


# --- the public entry point ----------------------------------------------------------------------
class KeyframeResult(NamedTuple):
    """What :func:`extract_keyframes` found.

    keys : Keyframes; method, interpolation : str; tolerance : metres
    max_error, mean_error : metres, over every frame and measured point (mean over both), measured on
        the reconstruction independently of the search
    frame_errors : (F,) metres, the worst point per frame
    seconds : wall time of the search
    forced_frames : (n,) int, keys forced by contacts; contacts : (F, 2) bool or None
    greedy_keys : int, the greedy solution's key count (the same as ``keys`` for greedy)
    exhaustive : bool, the optimum is over every span (no ``max_span`` cut)
    """

    keys: Keyframes
    method: str
    interpolation: str
    tolerance: float
    max_error: float
    mean_error: float
    frame_errors: np.ndarray
    seconds: float
    forced_frames: np.ndarray
    contacts: np.ndarray | None
    greedy_keys: int
    exhaustive: bool

    @property
    def n_keys(self) -> int:
        return self.keys.n_keys

    @property
    def ratio(self) -> float:
        return self.keys.n_keys / self.keys.n_frames

    def report(self) -> dict:
        """The JSON report: ``frames``, ``keys``, ``ratio``, ``max_error_mm``, ``mean_error_mm``, ``seconds`` …"""
        out = {
            "frames": int(self.keys.n_frames),
            "keys": int(self.keys.n_keys),
            "ratio": float(self.ratio),
            "max_error_mm": float(self.max_error * 1e3),
            "mean_error_mm": float(self.mean_error * 1e3),
            "seconds": float(self.seconds),
            "tolerance_mm": float(self.tolerance * 1e3),
            "method": self.method,
            "interpolation": self.interpolation,
            "greedy_keys": int(self.greedy_keys),
            "forced_keys": int(self.forced_frames.size),
            "exhaustive": bool(self.exhaustive),
            "per_joint": self.keys.joint_frames is not None,
        }
        if self.keys.joint_frames is not None:
            out["joint_keys"] = self.keys.n_joint_keys()
        return out


def _check_motion(motion: Motion) -> None:
    if not isinstance(motion, Motion):
        raise SpecificationError(f"expected a mocap.motion.Motion, got {type(motion).__name__}")
    if motion.n_frames < 1:
        raise SpecificationError("the motion has no frames")
    if not np.all(np.isfinite(motion.q)):
        raise SpecificationError("the motion has non-finite DOF values (fill gaps before extracting keys)")


def _resolve_contacts(motion: Motion, contacts) -> np.ndarray | None:
    if contacts is None or contacts is False:
        return None
    if isinstance(contacts, str):
        if contacts == "auto":
            return detect_foot_contacts(motion)
        if contacts == "none":
            return None
        raise SpecificationError(f"contacts must be 'auto', 'none', None or an (F, 2) bool array, got {contacts!r}")
    c = np.asarray(contacts)
    if c.ndim != 2 or c.shape[0] != motion.n_frames:
        raise SpecificationError(f"contacts must have shape ({motion.n_frames}, 2), got {c.shape}")
    return c.astype(bool)


def extract_keyframes(motion: Motion, tolerance: float, *, method: str = "optimal",
                      interpolation: str = "cubic", contacts="auto", per_joint: bool = False,
                      tips: bool = True, max_span: int | None = None) -> KeyframeResult:
    """Choose keys reproducing ``motion`` within ``tolerance`` metres on every frame and measured point.

    Parameters
    ----------
    motion : Motion
    tolerance : float, metres (> 0)
    method : ``"greedy"`` or ``"optimal"`` (module docstring)
    interpolation : ``"cubic"`` (default: glTF CUBICSPLINE, 2–4× fewer keys) or ``"slerp"`` (glTF LINEAR)
    contacts : ``"auto"`` (detect), ``"none"``/None, or ``(F, 2)`` bool; keys are forced where each
        contact run begins and ends
    per_joint : each joint gets its own key times (``keys.joint_frames``)
    tips : also bound the leaf tips (:func:`measurement_points`)
    max_span : optional cap on span length in frames
    """
    _check_motion(motion)
    if method not in METHODS:
        raise SpecificationError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    check_interpolation(interpolation)
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise SpecificationError(f"tolerance must be a positive number of metres, got {tolerance}")
    if max_span is not None and int(max_span) < 1:
        raise SpecificationError(f"max_span must be at least 1 frame, got {max_span}")
    t0 = time.perf_counter()
    F = motion.n_frames
    c = _resolve_contacts(motion, contacts)
    forced_c = contact_key_frames(c) if c is not None else np.zeros(0, dtype=np.int64)
    forced = np.unique(np.concatenate([[0, F - 1], forced_c])).astype(np.int64)
    span = F if max_span is None else int(max_span)
    points = measurement_points(motion.skeleton, tips=tips)
    if F == 1:
        frames, n_greedy, jf = np.array([0]), 1, None
    elif not per_joint:
        ev = _PoseSpanErrors(motion, interpolation, tolerance, points)
        roots = np.array(motion.skeleton.roots)
        cone_xyz = ev.ref[:, roots]  # joint origins come first in the points
        frames, n_greedy = _search(ev, method, forced, span, cone_xyz, tolerance, interpolation)
        jf = None
    else:
        frames, jf, n_greedy = _per_joint_search(motion, tolerance, method, interpolation, forced, span, points,
                                               tips)
    keys = Keyframes.from_motion(motion, frames, interpolation=interpolation, joint_frames=jf)
    seconds = time.perf_counter() - t0
    err = keyframe_errors(motion, keys, tips=tips)
    max_err = float(err.max(initial=0.0))
    if max_err > tolerance + ROUNDING_SLACK:  # internal invariant: the search's bound is the real one
        raise AssertionError(f"keyframe reconstruction error {max_err * 1e3:.6f} mm exceeds the tolerance "
                             f"{tolerance * 1e3:.6f} mm (a bug)")
    exhaustive = max_span is None or span >= int(np.diff(forced).max(initial=0))
    return KeyframeResult(keys, method, interpolation, tolerance, max_err, float(err.mean()) if err.size else 0.0,
                          err.max(axis=1) if err.size else np.zeros(F), seconds, forced_c,
                          c, int(n_greedy), bool(exhaustive))


# --- per-joint keys ---------------------------------------------------------------------------------
def _joint_budgets(motion: Motion, tolerance: float, points) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotation (rad) and translation (m) budgets per joint whose sum over any point's chain is ≤ ``τ``."""
    sk = motion.skeleton
    J = sk.n_joints
    T = forward_kinematics(sk, motion.q)
    origins = T[..., :3, 3]
    pos = attached_point_positions(T, points[0], points[1])  # (F, P, 3)
    rotates = np.array([any(d.kind == "rotation" for d in dofs) for dofs in sk.joint_dofs])
    translates = np.array([any(d.kind == "translation" for d in dofs) for dofs in sk.joint_dofs])
    lever = np.zeros(J)
    terms = np.zeros(len(points[0]), dtype=np.int64)
    for p, (pj, off) in enumerate(zip(*points)):
        is_origin = not np.any(off)
        for n in sk.chain(int(pj)):
            if translates[n]:
                terms[p] += 1
            if rotates[n] and not (is_origin and n == pj):
                d = float(np.linalg.norm(pos[:, p] - origins[:, n], axis=-1).max())
                if d > 0:
                    lever[n] = max(lever[n], d)
                    terms[p] += 1
    share = tolerance / max(int(terms.max(initial=1)), 1)
    angle = np.where(lever > 0, share / np.where(lever > 0, lever, 1.0), np.inf)
    trans = np.full(J, share)
    return angle, trans, int(terms.max(initial=1))


def _per_joint_search(motion: Motion, tolerance: float, method: str, interpolation: str, forced: np.ndarray,
                      span: int, points, tips: bool) -> tuple[np.ndarray, tuple[np.ndarray, ...], int]:
    sk = motion.skeleton
    lay = channel_layout(sk)
    ch = channels_from_q(lay, motion.q)
    rates = _rates(motion, lay, interpolation)
    angle, trans, n_terms = _joint_budgets(motion, tolerance, points)
    F = motion.n_frames
    all_frames = np.arange(F)

    def solve(scale: float) -> tuple[tuple[np.ndarray, ...], int]:
        jf = []
        n_greedy = 0
        for j in range(sk.n_joints):
            if not sk.joint_dofs[j] or (np.isinf(angle[j]) and not np.any(lay.trans_joint == j)):
                jf.append(np.array([0, F - 1]) if F > 1 else np.array([0]))
                continue
            ev = _JointSpanErrors(motion, interpolation, j, angle[j] * scale, trans[j] * scale, ch, rates)
            f, g = _search(ev, method, forced, span, None, tolerance)
            jf.append(f)
            n_greedy += g
        return tuple(jf), n_greedy

    def valid(jf) -> bool:
        frames = np.unique(np.concatenate(jf))
        keys = Keyframes.from_motion(motion, frames, interpolation=interpolation, joint_frames=jf)
        return float(keyframe_errors(motion, keys, tips=tips).max()) <= tolerance

    best, best_greedy = solve(1.0)  # guaranteed by the triangle-inequality bound
    lo, hi = 1.0, float(max(n_terms, 1))
    cand, cand_greedy = solve(hi)
    if valid(cand):
        best, best_greedy = cand, cand_greedy
    else:
        for _ in range(4):
            mid = np.sqrt(lo * hi)
            cand, cand_greedy = solve(mid)
            if valid(cand):
                lo, best, best_greedy = mid, cand, cand_greedy
            else:
                hi = mid
    frames = np.unique(np.concatenate(best)) if best else all_frames
    return frames, best, best_greedy


# --- uniform sampling, the baseline ------------------------------------------------------------------
class UniformResult(NamedTuple):
    """Fewest uniformly spaced keys found by bisection whose max error is within the target."""

    n_keys: int
    max_error: float
    frames: np.ndarray


def uniform_frames(n_frames: int, n_keys: int) -> np.ndarray:
    """``n_keys`` frames evenly spread over ``[0, n_frames − 1]`` (both ends included)."""
    n_keys = max(2, min(int(n_keys), n_frames))
    return np.unique(np.rint(np.linspace(0, n_frames - 1, n_keys)).astype(np.int64))


def uniform_keyframes(motion: Motion, n_keys: int, *, interpolation: str = "slerp",
                      tangents: str = "resampled") -> Keyframes:
    """``n_keys`` evenly spaced keys of ``motion`` (:func:`uniform_frames`).

    For cubic, ``tangents="resampled"`` takes them from the keys alone (central differences of the
    subsampled poses, what down-sampling and cubic playback give); ``"fitted"`` fits them to the
    motion like :func:`extract_keyframes` does, so that only the choice of frames differs.
    """
    if tangents not in ("resampled", "fitted"):
        raise SpecificationError(f"tangents must be 'resampled' or 'fitted', got {tangents!r}")
    fr = uniform_frames(motion.n_frames, n_keys)
    if interpolation != "cubic" or tangents == "fitted" or fr.size < 2:
        return Keyframes.from_motion(motion, fr, interpolation=interpolation)
    sk = motion.skeleton
    q = motion.q[fr]
    tg = rate_tangents(channel_layout(sk), q, dof_rates(sk, q, fr / motion.rate))
    return Keyframes(sk, motion.rate, motion.n_frames, fr, q, "cubic", tg, None, dict(motion.meta))


def uniform_baseline(motion: Motion, target_error: float, *, interpolation: str = "slerp",
                     tangents: str = "resampled", tips: bool = True) -> UniformResult:
    """Fewest evenly spaced keys with max error ≤ ``target_error`` metres, by bisection on the count.

    ``tangents`` as in :func:`uniform_keyframes`. The error of uniform sampling is not strictly
    monotone in the count; bisection returns a count that meets the target (verified), the next
    smaller count it tried failing.
    """
    _check_motion(motion)
    check_interpolation(interpolation)
    F = motion.n_frames
    if F <= 2:
        return UniformResult(F, 0.0, np.arange(F))

    def err(n: int) -> tuple[float, np.ndarray]:
        keys = uniform_keyframes(motion, n, interpolation=interpolation, tangents=tangents)
        return float(keyframe_errors(motion, keys, tips=tips).max()), keys.frames

    lo, hi = 1, F  # err(F) == 0; a single key cannot span the clip
    e_hi, fr_hi = 0.0, np.arange(F)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        e, fr = err(mid)
        if e <= target_error:
            hi, e_hi, fr_hi = mid, e, fr
        else:
            lo = mid
    return UniformResult(int(fr_hi.size), e_hi, fr_hi)


# --- JSON keyframe files ---------------------------------------------------------------------------
def save_keyframes_json(keys: Keyframes, path: str | Path, *, report: dict | None = None) -> None:
    """Write ``keys`` (skeleton, key frames, poses, tangents) as JSON, atomically."""
    data = keys.to_dict()
    if report is not None:
        data["report"] = report
    atomic_write_text(path, json.dumps(data, indent=1))


def load_keyframes_json(path: str | Path) -> Keyframes:
    """Read a file written by :func:`save_keyframes_json`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(path, None, f"cannot read keyframe JSON: {exc}") from None
    if not isinstance(data, dict):
        raise FormatError(path, None, "a keyframe file holds a JSON object")
    return Keyframes.from_dict(data, source=path.name)

