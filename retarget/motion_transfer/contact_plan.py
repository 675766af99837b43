"""Contacts from the source to the target: which target points touch the floor when, how firmly,
at what height — and the IK targets that hold them there.

The source's contacts are detected on its sole points (:func:`~retarget.contacts.detect_contacts`)
and given to the target's points of the same side and role (heel, ball, toe). For each target point
:func:`plan_contacts` also works out

* its **firmness** (``1 / (1 + (v / creep_speed)²)`` of the source point's speed ``v``): where a
  rigid foot cannot keep two points still — the source foot rolling over one of them — the planted
  one wins;
* its **height** while in contact: 0 for a point on the sole; a joint centre (a BVH foot without a
  standing rest pose) keeps its counterpart's height above the source's floor, scaled; in both cases
  plus the source point's rise above the lowest height of the phase (a heel peeling off is not pinned
  down).

:func:`contact_targets` turns that into IK targets (see its docstring); :func:`vertical_offset` is the
shift that puts the target's contacting soles on z = 0 on average.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import attached_point_positions, rest_pose
from mocap.skeleton import Skeleton
from retarget.contacts import REFERENCE_LEG_LENGTH, ContactOptions, contact_phases, detect_contacts, point_speeds
from retarget.foot_points import ContactPoint, foot_points, is_standing, leg_length
from retarget.motion_transfer.mapping import JointMapping
from retarget.motion_transfer.rest_alignment import (
    RestAlignment,
    positions_from_orientations,
)

__all__ = [
    "ContactPlan",
    "contact_targets",
    "feet_stand_flat",
    "plan_contacts",
    "point_positions",
    "vertical_offset",
]


class ContactPlan(NamedTuple):
    """points: the target's contact points (P); contacts, heights (m), firmness: ``(F, P)``;
    contact_height: ``(P,)`` m;
    source_points and source_contacts ``(F, P_s)``: what was detected on the source."""

    points: tuple
    contacts: np.ndarray
    heights: np.ndarray
    firmness: np.ndarray
    contact_height: np.ndarray
    source_points: tuple
    source_contacts: np.ndarray


def point_positions(world_T: np.ndarray, points: Sequence[ContactPoint]) -> np.ndarray:
    """World positions ``(F, P, 3)`` of points on joints, from ``world_T_joint (F, J, 4, 4)``."""
    if not points:
        return np.zeros((world_T.shape[0], 0, 3))
    return attached_point_positions(world_T, np.array([p.joint for p in points], int),
                                    np.array([p.offset for p in points], float).reshape(-1, 3))


def feet_stand_flat(skeleton: Skeleton, labels: dict, sites: Sequence) -> bool:
    """Whether the rest pose's feet can be trusted to stand flat: it stands, and on sole sites or on
    the floor (its lowest foot joint a little above z = 0, as in the built-in rigs)."""
    pos, _ = rest_pose(skeleton)
    if not is_standing(skeleton, labels, pos):
        return False
    feet = [j for s in "lr" if f"ankle_{s}" in labels for j in skeleton.subtree(labels[f"ankle_{s}"])]
    if any("heel" in s.name.lower() and skeleton.joint_index(s.joint) in feet for s in sites):
        return True
    leg = leg_length(skeleton, labels, pos)
    return bool(feet) and -0.01 * leg <= float(pos[feet, 2].min()) <= 0.08 * leg


def _sole_pose(skeleton: Skeleton, labels: dict, reference: np.ndarray | None, flat_rest: bool) -> dict:
    """``foot_points`` keyword arguments: where to find the soles. The rest pose if its feet stand
    flat (``flat_rest``); else the aligned reference pose (a target's, whose feet were turned like the
    source's standing feet); else nowhere — joint centres are used as they are and their contact
    heights come from the data."""
    if flat_rest:
        return {}
    if reference is not None:
        p = positions_from_orientations(skeleton, reference)
        if is_standing(skeleton, labels, p):
            return {"pose": (p, reference), "on_floor": False}
    return {"drop": False}


def plan_contacts(mapping: JointMapping, align: RestAlignment, fk_s: np.ndarray, rate: float, *,
                  source_sites: Sequence, target_sites: Sequence, level_feet: bool, scale: float,
                  options: ContactOptions, creep_speed: float, given: dict | None = None) -> ContactPlan:
    """Detect the source's contacts and give them to the target (module docstring).

    ``fk_s (F, J_s, 4, 4)`` is the source motion's forward kinematics; ``given`` maps source contact
    point names to ``(F,)`` bool contacts to use instead of detecting them.
    """
    src, tgt = mapping.source, mapping.target
    F = fk_s.shape[0]
    given = given or {}
    src_points = foot_points(src, mapping.source_labels, source_sites, **_sole_pose(
        src, mapping.source_labels, None, feet_stand_flat(src, mapping.source_labels, source_sites)))
    sole_kw = _sole_pose(tgt, mapping.target_labels, align.target_reference, level_feet)
    tgt_points = foot_points(tgt, mapping.target_labels, target_sites, **sole_kw)
    xs = point_positions(fk_s, src_points)
    leg_s = leg_length(src, mapping.source_labels)
    size_s = (leg_s if leg_s > 0 else REFERENCE_LEG_LENGTH) / REFERENCE_LEG_LENGTH
    src_contacts = (detect_contacts(xs, rate, options=options, size=size_s) if src_points
                    else np.zeros((F, 0), bool))
    unknown = set(given) - {p.name for p in src_points}
    if unknown:
        raise SpecificationError(f"source_contacts names {sorted(unknown)} are not contact points of "
                                 f"{src.name!r}; its points: {', '.join(p.name for p in src_points)}")
    for i, p in enumerate(src_points):
        if p.name in given:
            src_contacts[:, i] = np.asarray(given[p.name], bool).reshape(F)
    key = {(p.side, p.role): i for i, p in enumerate(src_points)}
    counterpart = np.array([key.get((p.side, p.role), -1) for p in tgt_points], int)

    src_firm = 1.0 / (1.0 + (point_speeds(xs, rate) / size_s / creep_speed) ** 2)
    src_lift = np.zeros_like(src_firm)
    for k in range(len(src_points)):
        for a, b in contact_phases(src_contacts[:, k]):
            src_lift[a:b, k] = xs[a:b, k, 2] - xs[a:b, k, 2].min()
    P = len(tgt_points)
    contacts = np.zeros((F, P), bool)
    firmness = np.ones((F, P))
    lift = np.zeros((F, P))
    for i, k in enumerate(counterpart):
        if k >= 0:
            contacts[:, i] = src_contacts[:, k]
            firmness[:, i] = src_firm[:, k]
            lift[:, i] = scale * src_lift[:, k]
    contact_height = np.zeros(P)
    if src_points and src_contacts.any():
        zs = xs[..., 2]
        sole_s = np.array([p.on_sole for p in src_points])
        on_sole = src_contacts & sole_s[None]
        floor_s = float(np.median(zs[on_sole])) if on_sole.any() else float(
            np.median(np.where(src_contacts, zs, np.inf).min(axis=1)[src_contacts.any(axis=1)]))
        for i, k in enumerate(counterpart):
            if k >= 0 and not tgt_points[i].on_sole and src_contacts[:, k].any():
                contact_height[i] = scale * max(float(np.median(zs[src_contacts[:, k], k])) - floor_s, 0.0)
    return ContactPlan(tgt_points, contacts, contact_height[None] + lift, firmness, contact_height, src_points,
                       src_contacts)


def vertical_offset(plan: ContactPlan, world_T: np.ndarray) -> float:
    """The vertical shift (m) that puts the target's contacting points at their contact heights on
    average (median); without contacts, its lowest foot point on the floor in most frames."""
    if not plan.points:
        return 0.0
    x = point_positions(world_T, plan.points)
    z = (x[..., 2] - plan.contact_height)[plan.contacts]
    return -float(np.median(z)) if z.size else -float(np.percentile(x[..., 2].min(axis=1), 5))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


#: Weight of the toe tip's hold relative to the other points: with the ball held, the tip's one job is to
#: keep the toes flat as the heel rises; at full weight a rigid toe segment that cannot keep two jittering
#: anchors at their exact distance rolled the ankle by degrees for a fraction of a millimetre.
TOE_TIP_WEIGHT = 0.1


def contact_targets(x: np.ndarray, contacts: np.ndarray, points: Sequence[ContactPoint], blend: int,
                    weight: float, heights: np.ndarray | None = None,
                    firmness: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """IK targets ``(F, P, 3)`` and weights ``(F, P)`` that hold each contact phase at one spot.

    ``x (F, P, 3)`` are the points' paths in the plain rotation copy. A point's anchor is its mean
    (x, y) over the phase, weighted by ``firmness (F, P)`` (how still the source point is, in [0, 1];
    the weights are multiplied by it too, so that where a rigid foot cannot keep two points still —
    the source foot rolling over one — the planted one wins). But when another point of the same foot
    is already held as it lands, the new point is moved, in the direction of its own anchor from that
    point's, to the distance the foot keeps between the two at their target heights (from their
    paths over the frames they share, the stiller frames counting more), so that a foot rolling from
    heel to ball stays rigid. (Both places come from the points' own phases: a source that holds its
    foot still gets it back, noise and all, instead of a shape taken from one frame or a standing
    pose, which a stiff hold on a near-straight leg turned into joint moves of centimetres.)
    The target height is ``heights (F, P)`` (0 for a point on the sole, a joint centre's contact
    height otherwise, plus any rise of the source point within the phase). Within ``blend`` frames
    before a phase the correction needed at landing is ramped in, unless another point of the same
    foot is held then (that hold places the foot; a ramp from a foot still pitched toward this
    point's landing correction rolled the ankle); after one, the IK lets its correction fade
    (:class:`~retarget.ik.point_ik.PointIK`). Toe tips are held with :data:`TOE_TIP_WEIGHT`.
    """
    F, P, _ = x.shape
    z = np.zeros((F, P)) if heights is None else np.asarray(heights, float)
    firm = np.ones((F, P)) if firmness is None else np.clip(np.asarray(firmness, float), 0.0, 1.0)
    targets = x.copy()
    weights = np.zeros((F, P))
    factor = [TOE_TIP_WEIGHT if pt.role == "toe" else 1.0 for pt in points]
    mates = [[k for k in range(P) if k != p and points[k].side == points[p].side] for p in range(P)]
    # by landing frame; of points landing together the stiller one first (it anchors the other)
    phases = sorted((a, -firm[a, p], b, p) for p in range(P) for a, b in contact_phases(contacts[:, p]))
    held: list[tuple[int, int, int, np.ndarray]] = []
    for a, _, b, p in phases:
        partner = next((h for h in held if h[2] != p and points[h[2]].side == points[p].side
                        and h[0] <= a < h[1]), None)
        w = firm[a:b, p] + 1e-9
        A = (w[:, None] * x[a:b, p, :2]).sum(axis=0) / w.sum()
        if partner is not None:
            # at the distance the foot keeps between the two points at their target heights (over the
            # frames they share, the stiller ones counting more), in the direction of the point's own
            # place from the partner's
            k, end = partner[2], min(b, partner[1])
            v = firm[a:end, p] * firm[a:end, k] + 1e-9
            L3 = float(np.sum(v * np.linalg.norm(x[a:end, p] - x[a:end, k], axis=1)) / v.sum())
            dz = float(np.sum(v * (z[a:end, p] - z[a:end, k])) / v.sum())
            d = A - partner[3]
            if np.linalg.norm(d) > 1e-9:
                A = partner[3] + d / np.linalg.norm(d) * np.sqrt(max(L3 * L3 - dz * dz, 0.0))
        held.append((a, b, p, A))
        targets[a:b, p, :2] = A
        targets[a:b, p, 2] = z[a:b, p]
        weights[a:b, p] = weight * firm[a:b, p] * factor[p]
        landing = targets[a, p] - x[a, p]
        for k in range(1, blend + 1):
            f = a - k
            # no ramp while another point of the foot is held: that hold places the foot, and a ramp
            # toward this point's landing correction from a foot still pitched rolled the ankle
            if f < 0 or contacts[f, p] or weights[f, p] > 0 or contacts[f, mates[p]].any():
                break
            alpha = float(_smoothstep(np.array(1.0 - k / (blend + 1.0))))
            targets[f, p] = x[f, p] + alpha * landing
            weights[f, p] = weight * alpha * firm[a, p] * factor[p]
    return targets, weights
