"""The body as capsules around its bones, and which markers it hides from a camera.

Each bone (a joint to its child, or to the farthest site on a leaf joint: hand tip, toe tip, head
top) is a capsule with a radius for its segment (scaled with the subject). A marker is hidden from a
camera when the line of sight to it passes through a capsule. A marker sits on the skin, so for the
capsules it is close to in the rest pose the radius is reduced to leave it just outside (it is then
hidden only by the far side of its own limb); the last 5 mm of the line of sight are ignored.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np

from mocap.kinematics import (
    attached_point_positions,
    rest_transforms,
)
from mocap.synth.subject import Subject

__all__ = ["Capsules", "body_capsules", "effective_radii", "hidden_from"]

#: Capsule radius (m) of the bone that starts at each joint (by name without side; child name for
#: joints with several children).
_RADIUS = {"pelvis>spine_lower": 0.12, "pelvis>hip": 0.09, "spine_lower": 0.12, "spine_mid": 0.12,
           "spine_upper>neck": 0.11, "spine_upper>clavicle": 0.06, "neck": 0.05, "head": 0.09, "clavicle": 0.05,
           "shoulder": 0.045, "elbow": 0.037, "forearm": 0.033, "wrist": 0.03, "hip": 0.07, "knee": 0.05,
           "ankle": 0.04, "toe": 0.02}
_SIDE = re.compile(r"_[lr]$")
_MARKER_RADIUS = 0.007  # a 14 mm marker
_SKIN_GAP = 0.008  # markers sit at least this far outside the capsules around them (rest pose)
_END_IGNORE = 0.005


class Capsules(NamedTuple):
    """``K`` capsules: each end a point on a joint (``joint (K,)``, ``offset (K, 3)`` metres), a radius (K,)."""

    joint_a: np.ndarray
    offset_a: np.ndarray
    joint_b: np.ndarray
    offset_b: np.ndarray
    radius: np.ndarray
    names: tuple[str, ...]

    def ends(self, world_T_joint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions of both ends, ``(F, K, 3)`` each."""
        return (attached_point_positions(world_T_joint, self.joint_a, self.offset_a),
                attached_point_positions(world_T_joint, self.joint_b, self.offset_b))


def body_capsules(subject: Subject) -> Capsules:
    sk = subject.skeleton
    rows = []
    for j, name in enumerate(sk.joint_names):
        stem = _SIDE.sub("", name)
        kids = sk.children(j)
        ends = [(sk.joint_names[c], sk.offsets[c]) for c in kids]
        if not kids:
            on = [np.asarray(s.offset) for s in subject.sites if s.joint == name]
            if on:
                ends = [("tip", max(on, key=np.linalg.norm))]
        for child, off in ends:
            key = f"{stem}>{_SIDE.sub('', child)}"
            r = _RADIUS.get(key, _RADIUS.get(stem, 0.05))
            rows.append((j, off, r * subject.height_scale, f"{name}>{child}"))
    return Capsules(np.array([r[0] for r in rows]), np.zeros((len(rows), 3)), np.array([r[0] for r in rows]),
                    np.array([r[1] for r in rows], dtype=float), np.array([r[2] for r in rows]),
                    tuple(r[3] for r in rows))


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    t = np.clip(np.einsum("...i,...i->...", p - a, d) / np.maximum(np.einsum("...i,...i->...", d, d), 1e-12), 0, 1)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


def effective_radii(subject: Subject, capsules: Capsules) -> np.ndarray:
    """``(M, K)`` radius of each capsule as an occluder of each marker (reduced near the marker's own skin)."""
    sk = subject.skeleton
    T = rest_transforms(sk)[None]
    a, b = capsules.ends(T)
    m = attached_point_positions(T, subject.markers.joints, subject.markers.offsets)[0]  # (M, 3)
    d = _point_segment_distance(m[:, None, :], a[0][None], b[0][None])  # (M, K)
    return np.clip(np.minimum(capsules.radius[None, :], d - _SKIN_GAP - _MARKER_RADIUS), 0.0, None)


def hidden_from(camera_centre: np.ndarray, points: np.ndarray, a: np.ndarray, b: np.ndarray,
                radii: np.ndarray, *, chunk: int = 64) -> np.ndarray:
    """``(F, M)`` bool: the line of sight from ``camera_centre (3,)`` to ``points (F, M, 3)`` passes a capsule.

    ``a, b (F, K, 3)`` capsule ends, ``radii (M, K)``; segment–segment distances, vectorised in chunks of frames.
    NaN points are reported as not hidden.
    """
    F, M, _ = points.shape
    out = np.zeros((F, M), dtype=bool)
    C = np.asarray(camera_centre, dtype=float)
    active = radii > 0  # (M, K)
    for f0 in range(0, F, chunk):
        X = points[f0:f0 + chunk]  # (n, M, 3)
        A, B = a[f0:f0 + chunk], b[f0:f0 + chunk]  # (n, K, 3)
        d1 = X - C  # (n, M, 3) from the camera to the marker
        length = np.linalg.norm(d1, axis=-1, keepdims=True)
        d1 = d1 * np.clip(1.0 - _END_IGNORE / np.maximum(length, 1e-9), 0.0, 1.0)
        d2 = (B - A)[:, None]  # (n, 1, K, 3)
        r = (C - A)[:, None]  # (n, 1, K, 3)
        d1 = d1[:, :, None]  # (n, M, 1, 3)
        aa = np.einsum("...i,...i->...", d1, d1)
        ee = np.einsum("...i,...i->...", d2, d2)
        ff = np.einsum("...i,...i->...", d2, r)
        cc = np.einsum("...i,...i->...", d1, r)
        bb = np.einsum("...i,...i->...", d1, d2)
        denom = aa * ee - bb * bb
        s = np.where(denom > 1e-12, np.clip((bb * ff - cc * ee) / np.where(denom > 1e-12, denom, 1.0), 0, 1), 0.0)
        t = (bb * s + ff) / np.maximum(ee, 1e-12)
        s = np.where(t < 0, np.clip(-cc / np.maximum(aa, 1e-12), 0, 1),
                     np.where(t > 1, np.clip((bb - cc) / np.maximum(aa, 1e-12), 0, 1), s))
        t = np.clip(t, 0, 1)
        p1 = C + s[..., None] * d1
        p2 = A[:, None] + t[..., None] * d2
        dist = np.linalg.norm(p1 - p2, axis=-1)  # (n, M, K)
        hit = (dist < radii[None]) & active[None]
        out[f0:f0 + chunk] = hit.any(axis=-1) & np.isfinite(X[..., 0])
    return out
