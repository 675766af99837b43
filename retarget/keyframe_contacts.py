"""Foot contacts for keyframe extraction: which joints are feet, when they are planted.

Keys are forced where each contact begins and ends (:func:`contact_key_frames`) so that reducing a
motion does not bring back foot sliding. The detector works on any skeleton by its joint names
(:func:`foot_joints`); retargeting's contact handling (:mod:`retarget.contacts`) works on sole points
through a joint mapping instead.
"""

from __future__ import annotations

import itertools
import re

import numpy as np

from mocap.motion import Motion
from mocap.skeleton import Skeleton

__all__ = ["foot_joints", "detect_foot_contacts", "contact_key_frames"]


def _name_tokens(name: str) -> list[str]:
    name = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    name = re.sub(r"([A-Z])([A-Z][a-z])", r"\1 \2", name)
    return [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]


_FOOT_PARTS = {"foot", "ankle", "toe", "toes", "toebase", "heel", "ball"}


def foot_joints(skeleton: Skeleton) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Joints of the left and right foot, found by name (``ankle_l``, ``LeftFoot``, ``RightToeBase``…)."""
    left: list[int] = []
    right: list[int] = []
    for j, name in enumerate(skeleton.joint_names):
        tok = _name_tokens(name)
        if not _FOOT_PARTS.intersection(tok):
            continue
        if "left" in tok or "l" in tok:
            left.append(j)
        elif "right" in tok or "r" in tok:
            right.append(j)
    return tuple(left), tuple(right)


def _runs(c: np.ndarray) -> list[tuple[int, int, bool]]:
    """Maximal runs ``(start, stop, value)`` of a 1-D boolean array."""
    edges = np.flatnonzero(np.diff(c.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [c.size]])
    return [(int(a), int(b), bool(c[a])) for a, b in itertools.pairwise(bounds)]


def _clean_runs(c: np.ndarray, min_len: int) -> np.ndarray:
    """Fill interior gaps, then drop runs, shorter than ``min_len`` frames in a boolean sequence."""
    c = c.copy()
    for a, b, v in _runs(c):
        if not v and b - a < min_len and a > 0 and b < c.size:
            c[a:b] = True
    for a, b, v in _runs(c):
        if v and b - a < min_len:
            c[a:b] = False
    return c


def detect_foot_contacts(motion: Motion, *, feet: tuple[tuple[int, ...], tuple[int, ...]] | None = None,
                         height: float = 0.05, speed: float = 0.3, min_duration: float = 0.05) -> np.ndarray:
    """Foot contacts ``(F, 2)`` bool (left, right) from foot-joint height and speed.

    A foot joint is in contact where it is within ``height`` metres of its own lowest level in the clip
    (its 2nd percentile of Z) and moves slower than ``speed`` m/s; a foot is in contact where any of
    its joints is. Gaps and runs shorter than ``min_duration`` seconds are removed. ``feet`` defaults to
    :func:`foot_joints`; a side with no joints is never in contact.
    """
    sk = motion.skeleton
    feet = foot_joints(sk) if feet is None else feet
    F = motion.n_frames
    out = np.zeros((F, 2), dtype=bool)
    if F < 2:
        return out
    pos = motion.joint_positions()  # (F, J, 3)
    vel = np.gradient(pos, 1.0 / motion.rate, axis=0)
    min_len = max(2, round(min_duration * motion.rate))
    for side, js in enumerate(feet):
        if not js:
            continue
        js = list(js)
        z = pos[:, js, 2]
        floor = np.percentile(z, 2.0, axis=0)
        c = ((z - floor) < height) & (np.linalg.norm(vel[:, js], axis=-1) < speed)
        out[:, side] = _clean_runs(c.any(axis=1), min_len)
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
