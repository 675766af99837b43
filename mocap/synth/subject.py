"""The captured subject: a scaled copy of a rig with its markers where they really are.

:func:`draw_subject` scales a base rig segment by segment (left and right alike by default), scales
each marker and site with the segment it rides on, stands the result on the floor, and moves every
marker a little along the skin (the misplacement a real marker set-up has). The :class:`Subject`
keeps both the true offsets and the nominal ones (scaled, not misplaced), so a calibration can be
scored against either.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from mocap.arrays import vector3
from mocap.errors import SpecificationError
from mocap.kinematics import (
    attached_point_positions,
    rest_transforms,
)
from mocap.markers import MarkerSet
from mocap.rigs import Rig, Site, load_rig, rig_to_dict
from mocap.skeleton import Skeleton
from mocap.synth.spec import SubjectSpec

__all__ = ["SEGMENT_GROUPS", "SOLE_SITES", "Subject", "draw_subject", "subject_from_rig"]

#: Joints (by name without the ``_l``/``_r`` side) whose segments share one length factor.
SEGMENT_GROUPS = {
    "pelvis": "pelvis", "spine_lower": "trunk", "spine_mid": "trunk", "spine_upper": "trunk",
    "neck": "neck", "head": "head", "clavicle": "clavicle", "shoulder": "upper_arm",
    "elbow": "forearm", "forearm": "forearm", "wrist": "hand", "hip": "thigh", "knee": "shank",
    "ankle": "foot", "toe": "foot",
}

#: Sites the floor is defined by: they are at z = 0 when the subject stands in its rest pose.
SOLE_SITES = ("heel_sole_l", "ball_sole_l", "heel_sole_r", "ball_sole_r")

#: Markers stay at least this far above the floor in the rest pose (a 14 mm marker sits on its base).
_MARKER_FLOOR_CLEARANCE = 0.006

_SIDE = re.compile(r"^(?P<stem>.+)_(?P<side>[lr])$")


def _stem_side(name: str) -> tuple[str, str]:
    m = _SIDE.match(name)
    return (m["stem"], m["side"]) if m else (name, "")


@dataclass(frozen=True, eq=False)
class Subject:
    """A subject: skeleton, markers at their true offsets, and sites (metres, joint frames).

    Attributes
    ----------
    rig : Rig
        ``rig.markers`` holds the true (misplaced) offsets.
    segment_scales : ndarray (J,)
        Length factor of the segment that starts at each joint (markers and sites on joint ``j`` were
        scaled by ``segment_scales[j]``); 1 for a given subject.
    nominal_offsets : ndarray (M, 3), metres
        Marker offsets before misplacement (the base rig's offsets, scaled).
    height_scale : float
    """

    rig: Rig
    segment_scales: np.ndarray
    nominal_offsets: np.ndarray
    height_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("segment_scales", "nominal_offsets"):
            a = np.array(getattr(self, name), dtype=float, copy=True)
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        if self.segment_scales.shape != (self.skeleton.n_joints,):
            raise SpecificationError("Subject: segment_scales must have one entry per joint")
        if self.nominal_offsets.shape != (self.markers.n_markers, 3):
            raise SpecificationError("Subject: nominal_offsets must be (M, 3)")

    @property
    def skeleton(self) -> Skeleton:
        return self.rig.skeleton

    @property
    def markers(self) -> MarkerSet:
        return self.rig.markers

    @property
    def sites(self) -> tuple[Site, ...]:
        return self.rig.sites

    @property
    def misplacement(self) -> np.ndarray:
        """``(M, 3)`` metres, joint frames: true minus nominal marker offsets."""
        return self.markers.offsets - self.nominal_offsets

    def to_dict(self, *, description: str = "", meta: dict | None = None) -> dict:
        """The rig JSON structure (``mocap.rigs.rig_to_dict``) of the true subject."""
        m = {"synthetic": True, "height_scale": self.height_scale,
             "segment_scales": {j: float(s) for j, s in zip(self.skeleton.joint_names, self.segment_scales)}}
        m.update(meta or {})
        return rig_to_dict(self.skeleton, self.markers, self.sites,
                           description=description or "synthetic subject (true skeleton and marker offsets)",
                           meta=m)


def subject_from_rig(rig: Rig) -> Subject:
    """A given subject as it is (no scaling, no misplacement)."""
    return Subject(rig, np.ones(rig.skeleton.n_joints), rig.markers.offsets.copy(), 1.0)


def _segment_factors(skeleton: Skeleton, spec: SubjectSpec, rng: np.random.Generator) -> np.ndarray:
    """``(J,)`` length factor per segment (the segment starting at each joint)."""
    groups: dict[tuple[str, str], float] = {}
    out = np.empty(skeleton.n_joints)
    s = spec.segment_scale
    # Draw in a fixed order (sorted keys), one factor per (group, side), so the draw does not depend
    # on the joint order of the rig.
    keys = []
    for name in skeleton.joint_names:
        stem, side = _stem_side(name)
        group = SEGMENT_GROUPS.get(stem, stem)
        keys.append((group, "" if spec.symmetric else side))
    for key in sorted(set(keys)):
        groups[key] = spec.height_scale * (1.0 + rng.uniform(-s, s))
    for j, key in enumerate(keys):
        out[j] = groups[key]
    return out


def _bone_axes(skeleton: Skeleton, sites: tuple[Site, ...]) -> np.ndarray:
    """``(J, 3)`` unit axis of each joint's segment in its own frame (NaN where it has no single axis)."""
    axes = np.full((skeleton.n_joints, 3), np.nan)
    for j in range(skeleton.n_joints):
        kids = skeleton.children(j)
        if len(kids) == 1:
            v = skeleton.offsets[kids[0]]
        elif not kids:
            on = [np.asarray(s.offset) for s in sites if s.joint == skeleton.joint_names[j]]
            if not on:
                continue
            v = max(on, key=np.linalg.norm)
        else:
            continue
        n = np.linalg.norm(v)
        if n > 1e-9:
            axes[j] = v / n
    return axes


def _misplacements(offsets: np.ndarray, joints: np.ndarray, axes: np.ndarray, radius: float,
                   rng: np.random.Generator) -> np.ndarray:
    """``(M, 3)`` displacements uniform in a disc of ``radius`` tangent to the skin at each marker.

    The skin normal at a marker is its offset minus the part along the segment's bone axis (the
    marker sits on a roughly cylindrical limb); markers on segments without an axis use the offset
    direction.
    """
    M = int(offsets.shape[0])
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, M))
    theta = rng.uniform(0.0, 2.0 * np.pi, M)
    out = np.zeros((M, 3))
    for m in range(M):
        o = offsets[m]
        a = axes[joints[m]]
        n = o - (o @ a) * a if np.all(np.isfinite(a)) else o.copy()
        if np.linalg.norm(n) < 1e-6:
            n = o if np.linalg.norm(o) > 1e-6 else np.array([1.0, 0.0, 0.0])
        n = n / np.linalg.norm(n)
        helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        t1 = np.cross(n, helper)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        out[m] = r[m] * (np.cos(theta[m]) * t1 + np.sin(theta[m]) * t2)
    return out


def _stand_on_floor(skeleton: Skeleton, sites: tuple[Site, ...]) -> Skeleton:
    """Move the root so that the lowest sole site is at z = 0 in the zero pose."""
    names = {s.name: s for s in sites}
    soles = [names[n] for n in SOLE_SITES if n in names]
    if not soles:
        return skeleton
    T = rest_transforms(skeleton)[None]
    pj = np.array([skeleton.joint_index(s.joint) for s in soles])
    z = attached_point_positions(T, pj, np.array([s.offset for s in soles]))[0, :, 2]
    offsets = skeleton.offsets.copy()
    for r in skeleton.roots:
        offsets[r, 2] -= z.min()
    return skeleton.with_offsets(offsets)


def draw_subject(spec: SubjectSpec | None = None, *, rng: np.random.Generator, base: Rig | None = None) -> Subject:
    """Draw a subject: scaled segments, markers and sites scaled with them, markers misplaced.

    Parameters
    ----------
    spec : SubjectSpec (default: the standard ``human`` subject, unchanged)
    rng : the random generator (scales first, then misplacements)
    base : the rig to start from (default: ``load_rig(spec.rig)``)
    """
    spec = SubjectSpec() if spec is None else spec
    base = load_rig(spec.rig) if base is None else base
    sk = base.skeleton
    seg = _segment_factors(sk, spec, rng)
    # The offset of joint j is the segment of its parent; roots scale with the whole figure.
    f = np.where(sk.parents >= 0, seg[np.maximum(sk.parents, 0)], spec.height_scale)
    scaled = sk.with_offsets(sk.offsets * f[:, None])
    sites = tuple(Site(s.name, s.joint, vector3(np.asarray(s.offset) * seg[sk.joint_index(s.joint)]))
                  for s in base.sites)
    scaled = _stand_on_floor(scaled, sites)
    mset = base.markers
    nominal = mset.offsets * seg[mset.joints][:, None]
    offsets = nominal + _misplacements(nominal, mset.joints, _bone_axes(scaled, sites), spec.misplace_m, rng)
    # Keep markers above the floor in the rest pose (a misplaced heel marker must not sink into it).
    T = rest_transforms(scaled)
    R = T[mset.joints, :3, :3]
    world = np.einsum("mab,mb->ma", R, offsets) + T[mset.joints, :3, 3]
    lift = np.maximum(0.0, _MARKER_FLOOR_CLEARANCE - world[:, 2])
    offsets = offsets + np.einsum("mba,b->ma", R, np.array([0.0, 0.0, 1.0])) * lift[:, None]
    markers = MarkerSet(scaled, mset.markers).with_offsets(offsets)
    rig = Rig(scaled, markers, sites, "m", "Z", f"synthetic subject drawn from {base.skeleton.name!r}",
              dict(base.meta))
    return Subject(rig, seg, nominal, spec.height_scale)
