"""Foot contacts: when the points of a foot touch the floor.

**Contact points** — heel, ball and toe tip per foot — come from :mod:`retarget.foot_points`.

**Detection** (:func:`detect_contacts`) uses height above the floor and speed, with hysteresis: a point
*enters* contact when it is lower than ``height`` and slower than ``speed`` (the slower of its
backward and forward differences), and *leaves* it when it rises above ``height · exit_height_factor``,
moves faster than ``speed · exit_factor`` or has crept ``max_drift`` from the mean position of its
phase so far (a foot rolling over a point moves it slowly and close to the floor). Gaps shorter than
``min_gap`` are closed and contacts shorter than ``min_duration`` dropped. Thresholds are given for a
leg 0.85 m long and scaled with the skeleton (``size``), so a figure read in the wrong units still
gets its contacts. The floor is estimated per point as a low percentile of its height, unless given.

Those thresholds have to let a marker fit's noise through (its feet jitter at a few cm/s while they
stand), and so they also let through a point that is still settling as it lands, or already rolling
off the floor as the heel rises, when the motion is exact. Last, each phase is therefore **settled**:
its first and last frames are dropped while the point moves faster than ``settle`` (10) times the
motion's own noise speed — the median speed of the points over all their contacts, which is zero
for an exact (synthetic) motion and a few cm/s for a marker fit, whose phases this leaves as the
thresholds found them — so that a contact starts once the point has come to rest and ends when it
starts to leave, as far as the data can tell.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import rest_pose
from mocap.motion import Motion
from retarget.foot_points import ROLES, ContactPoint, foot_joints

__all__ = [
    "REFERENCE_LEG_LENGTH",
    "ContactOptions",
    "contact_key_frames",
    "contact_phases",
    "contacts_per_foot",
    "detect_contacts",
    "detect_foot_contacts",
    "point_speeds",
]

#: Leg length (hip to ankle, metres) the default thresholds are given for.
REFERENCE_LEG_LENGTH = 0.85


@dataclass(frozen=True)
class ContactOptions:
    """Detection thresholds (see the module docstring); lengths for a 0.85 m leg. ``settle``: a
    contact's first and last frames faster than this many times the motion's noise speed are not
    contact (``math.inf`` keeps the phases as the thresholds find them)."""

    height: float = 0.025
    speed: float = 0.15
    exit_factor: float = 1.5
    exit_height_factor: float = 1.25
    max_drift: float = 0.005
    min_duration: float = 0.05
    min_gap: float = 0.05
    floor_percentile: float = 5.0
    settle: float = 10.0

    def __post_init__(self) -> None:
        for name in ("height", "speed", "min_duration", "min_gap", "settle"):
            if not getattr(self, name) >= 0:
                raise SpecificationError(f"contact option {name} must be >= 0, got {getattr(self, name)}")
        for name in ("exit_factor", "exit_height_factor"):
            if getattr(self, name) < 1:
                raise SpecificationError(f"contact option {name} must be >= 1, got {getattr(self, name)}")


def contact_phases(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), …]`` of the runs of True in a ``(F,)`` mask (``stop`` exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def point_speeds(positions: np.ndarray, rate: float) -> np.ndarray:
    """Speeds ``(F, P)`` m/s of points ``(F, P, 3)``: at each frame the slower of the backward and forward
    differences, so a point that lands or lifts at a frame counts as still at that frame."""
    x = np.asarray(positions, float)
    if x.shape[0] < 2:
        return np.zeros(x.shape[:2])
    step = np.linalg.norm(np.diff(x, axis=0), axis=-1) * rate  # (F-1, P)
    return np.minimum(np.concatenate([step[:1], step]), np.concatenate([step, step[-1:]]))


def detect_contacts(positions: np.ndarray, rate: float, *, options: ContactOptions = ContactOptions(),
                    size: float = 1.0, floor: float | np.ndarray | None = None) -> np.ndarray:
    """Contacts of points over time.

    Parameters
    ----------
    positions : ndarray, shape (F, P, 3), metres, Z up
    rate : frames per second
    size : leg length / 0.85 m; scales the height and speed thresholds
    floor : floor height (scalar or ``(P,)``), or None to estimate per point

    Returns
    -------
    ndarray, shape (F, P), bool
    """
    x = np.asarray(positions, float)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"positions must have shape (F, P, 3), got {x.shape}")
    F, P, _ = x.shape
    if F == 0:
        return np.zeros((0, P), bool)
    if floor is None:
        floor_p = np.nanpercentile(x[..., 2], options.floor_percentile, axis=0)
    else:
        floor_p = np.broadcast_to(np.asarray(floor, float), (P,))
    h = x[..., 2] - floor_p
    v = point_speeds(x, rate)
    h_on, v_on = options.height * size, options.speed * size
    h_off, v_off = h_on * options.exit_height_factor, v_on * options.exit_factor
    drift = options.max_drift * size
    enter = ((h < h_on) & (v < v_on)).tolist()
    stay = ((h < h_off) & (v < v_off)).tolist()
    xy = x[..., :2].tolist()
    out = np.zeros((F, P), bool)
    # the hysteresis is a state machine over frames; on a handful of points, plain floats per point
    # run it ~10x faster than numpy operations on (P,) rows
    for p in range(P):
        state = enter[0][p]
        sx = sy = n = 0.0  # running sum and count of the phase's (x, y)
        column = out[:, p]
        for f in range(F):
            px, py = xy[f][p]
            if f and state:
                # a point that keeps creeping (a foot rolling over it) leaves contact once it is
                # ``max_drift`` from the mean of its phase so far (noise alone rarely gets that far)
                state = stay[f][p] and not (px - sx / n) ** 2 + (py - sy / n) ** 2 > drift * drift
                if not state:
                    sx = sy = n = 0.0
            elif f:
                state = enter[f][p]
            if state:
                sx, sy, n = sx + px, sy + py, n + 1.0
            column[f] = state
    gap, dur = round(options.min_gap * rate), max(round(options.min_duration * rate), 1)
    for p in range(P):
        phases = contact_phases(out[:, p])
        for (_, b0), (a1, _) in itertools.pairwise(phases):
            if a1 - b0 <= gap:
                out[b0:a1, p] = True
        for a, b in contact_phases(out[:, p]):
            if b - a < dur:
                out[a:b, p] = False
    return _settle(out, v, options.settle, size, dur)


#: m/s for a 0.85 m leg: the noise speed below which a point counts as at rest — far below any motion
#: a capture can show, far above the rounding of forward kinematics.
_REST_SPEED = 1e-7


def _settle(contacts: np.ndarray, v: np.ndarray, factor: float, size: float, min_frames: int) -> np.ndarray:
    """Each phase of ``contacts (F, P)`` without its first and last frames that move faster than
    ``factor`` times the median speed over all contacts (``v (F, P)``); phases left shorter than
    ``min_frames`` are dropped (module docstring)."""
    if not contacts.any() or not np.isfinite(factor):
        return contacts
    limit = factor * float(np.median(v[contacts])) + _REST_SPEED * size
    out = np.zeros_like(contacts)
    for p in range(contacts.shape[1]):
        for a, b in contact_phases(contacts[:, p]):
            rest = np.flatnonzero(v[a:b, p] <= limit)
            if rest.size and rest[-1] + 1 - rest[0] >= min_frames:
                out[a + rest[0]:a + rest[-1] + 1, p] = True
    return out


# --- contacts per foot --------------------------------------------------------------------------
def contacts_per_foot(contacts: np.ndarray, points: Sequence[ContactPoint]) -> np.ndarray:
    """``(F, 2)`` bool (left, right): a foot is in contact where any of its points is.

    ``contacts (F, P)`` bool on ``points`` (P contact points with a ``side`` of ``l`` or ``r``); points of
    other sides (hands) are ignored.
    """
    c = np.asarray(contacts, dtype=bool)
    out = np.zeros((c.shape[0], 2), dtype=bool)
    for p, point in enumerate(points):
        if point.side in ("l", "r") and point.role in ROLES:
            out[:, 0 if point.side == "l" else 1] |= c[:, p]
    return out


def detect_foot_contacts(motion: Motion, *, options: ContactOptions = ContactOptions(),
                         positions: np.ndarray | None = None) -> np.ndarray:
    """Foot contacts ``(F, 2)`` bool (left, right) of a motion on any skeleton, by :func:`detect_contacts`.

    For skeletons without sole points (a BVH file, a retargeted character): the foot joints found by
    name (:func:`foot_joints`) are the points, their own lowest level in the clip the floor, and the
    thresholds scale with the rest-pose height of the root above the feet (a leg length). A foot is in
    contact where any of its joints is; a side without foot joints never is. The transfer knows the
    contacts it planted: pass those on (:func:`contacts_per_foot`) rather than detecting them again.
    ``positions (F, J, 3)``: the motion's joint positions if the caller has them (default: its FK).
    """
    sk = motion.skeleton
    left, right = foot_joints(sk)
    out = np.zeros((motion.n_frames, 2), dtype=bool)
    joints = list(left) + list(right)
    if motion.n_frames < 2 or not joints:
        return out
    rest = rest_pose(sk)[0]
    leg = float(rest[sk.roots[0], 2] - rest[joints, 2].min())
    size = leg / REFERENCE_LEG_LENGTH if leg > 0 else 1.0
    pos = (motion.joint_positions() if positions is None else np.asarray(positions, float))[:, joints]
    found = detect_contacts(pos, motion.rate, options=options, size=size)
    out[:, 0] = found[:, :len(left)].any(axis=1)
    out[:, 1] = found[:, len(left):].any(axis=1)
    return out


def contact_key_frames(contacts: np.ndarray) -> np.ndarray:
    """Frames where a contact run begins or ends: ``(n,)`` int, sorted, from ``contacts (F, C)`` bool."""
    c = np.asarray(contacts, dtype=bool)
    if c.ndim == 1:
        c = c[:, None]
    pad = np.zeros((1, c.shape[1]), dtype=bool)
    before = np.vstack([pad, c[:-1]])
    after = np.vstack([c[1:], pad])
    starts = c & ~before
    ends = c & ~after
    return np.unique(np.flatnonzero((starts | ends).any(axis=1)))
