"""Motion transfer: a motion on one skeleton played by another character or robot, feet planted.

The steps, for a humanoid target (:func:`transfer`):

1. **Mapping** (:mod:`retarget.mapping`): corresponding joints by name and topology, completed or
   overridden by a TOML file.
2. **Rest-pose alignment** (:mod:`retarget.rest_alignment`): a reference pose of the target whose
   mapped bones point like the source's at rest (T vs A pose, bone axes and roll, facing, up axis).
3. **Rotations**: each source joint's world rotation from its rest, ``G = R_s(t) R_s,restᵀ``, is applied
   to the target's reference, ``R_t(t) = G · R_t,ref``; joints inside chains of different lengths get
   rotations interpolated along the source chain; unmapped joints keep their rest pose.
4. **DOFs** (:mod:`retarget.dof_projection`): top-down, each target joint's desired rotation relative
   to its (already solved) parent is projected onto the joint's own DOF axes within its limits.
5. **Root**: the pelvis follows the source's scaled by the ratio of leg lengths (hip-knee-ankle), and
   a vertical offset puts the target's soles on the floor (z = 0) where the source's were in contact.
6. **Contacts** (:mod:`retarget.contacts`, :mod:`retarget.contact_ik`): contacts detected on the
   source's sole points are given to the target's points of the same side and role (heel, ball, toe);
   a per-frame CasADi IK holds each contacting point fixed on the floor, keeps every sole point above
   it, respects the limits as hard bounds and otherwise stays as close as possible to step 5's pose.
   Corrections are ramped in and out over ``blend_time`` around each contact.

For a target that is a serial arm with an ``end_effector`` site (``robot_arm``), the source's right
hand is tracked instead (:mod:`retarget.effector_tracking`).

The *naive* result reported beside the final one is step 5's pose: a plain rotation copy with the
root scaled, as most tools produce it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import attached_point_positions, forward_kinematics, forward_kinematics_full
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, Rig, load_rig
from mocap.skeleton import Skeleton
from retarget.contact_ik import PointIK
from retarget.contacts import (REFERENCE_LEG_LENGTH, ContactOptions, ContactPoint, contact_phases,
                               detect_contacts, foot_points, leg_length, point_speeds)
from retarget.dof_projection import project_rotations, rotation_from_dofs, unwrap_within_limits
from retarget.mapping import JointMapping, MappingSpec, resolve_mapping
from retarget.rest_alignment import RestAlignment, align_rest_poses, interpolate_chain_rotations
from retarget import motion_metrics as mm

__all__ = [
    "TransferOptions",
    "TransferResult",
    "transfer",
    "transfer_rotations",
    "project_pose",
    "place_root",
    "source_rotations_from_rest",
]

MODES = ("auto", "humanoid", "end_effector")


@dataclass(frozen=True)
class TransferOptions:
    """How :func:`transfer` works; every field has a default that suits human captures.

    contacts : detect contacts on the source and hold them on the target (False: rotation copy only)
    contact : detection thresholds (:class:`~retarget.contacts.ContactOptions`)
    root_scale : factor for the root trajectory; None = target leg length / source leg length
    floor_offset : put the target's soles on z = 0 where the source was in contact (False: keep the
        scaled source height as it is)
    hands : also pull the target's wrists toward the source's (scaled) wrists, softly
    blend_time : seconds over which contact corrections are ramped in and out
    contact_weight, hand_weight : IK weights of point targets (per m²; joint corrections cost 1 per rad²)
    smooth_time : seconds; IK corrections fade with this time constant once nothing holds them
    creep_speed : m/s (for a 0.85 m leg); a contact whose source point moves this fast is held with
        half the weight, so that of two points of one foot the one that stays put wins
    mode : ``"auto"``, ``"humanoid"`` or ``"end_effector"`` (track the right hand with an arm's tool)
    effector_label : source label the end effector tracks (``wrist_r``)
    workspace_margin : fraction of the arm's reach the source's arm reach is scaled to
    """

    contacts: bool = True
    contact: ContactOptions = field(default_factory=ContactOptions)
    root_scale: float | None = None
    floor_offset: bool = True
    hands: bool = False
    blend_time: float = 0.15
    contact_weight: float = 1e6
    hand_weight: float = 1e2
    smooth_time: float = 0.05
    creep_speed: float = 0.05
    mode: str = "auto"
    effector_label: str = "wrist_r"
    workspace_margin: float = 0.9

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SpecificationError(f"unknown transfer mode {self.mode!r}; modes: {', '.join(MODES)}")
        if self.root_scale is not None and not self.root_scale > 0:
            raise SpecificationError(f"root_scale must be positive, got {self.root_scale}")
        if self.blend_time < 0:
            raise SpecificationError(f"blend_time must be >= 0, got {self.blend_time}")


class TransferResult(NamedTuple):
    """motion: on the target skeleton; report: metrics (see :func:`transfer`); contacts: ``(F, P)`` bool
    on ``contact_points``; naive: the plain rotation copy with scaled root, for comparison."""

    motion: Motion
    report: dict
    contacts: np.ndarray
    contact_points: tuple
    naive: Motion


def _target_parts(target: Rig | Skeleton | Motion | str) -> tuple[Skeleton, tuple, Motion | None]:
    if isinstance(target, str):
        target = load_rig(target)
    if isinstance(target, Rig):
        return target.skeleton, tuple(target.sites), None
    if isinstance(target, Motion):
        return target.skeleton, _builtin_sites(target.skeleton), target
    if isinstance(target, Skeleton):
        return target, _builtin_sites(target), None
    raise SpecificationError(f"target must be a Rig, a Skeleton, a Motion or a rig name, got {type(target).__name__}")


def _builtin_sites(skeleton: Skeleton) -> tuple:
    """The sites of the built-in rig this skeleton was made from, if any: same joint names and the
    same offsets, or offsets scaled uniformly (``Skeleton.scaled``), the sites scaled with them."""
    from dataclasses import replace

    if skeleton.name not in RIG_NAMES:
        return ()
    rig = load_rig(skeleton.name)
    if rig.skeleton.joint_names != skeleton.joint_names:
        return ()
    a, b = rig.skeleton.offsets, skeleton.offsets
    k = float(np.sum(a * b) / max(np.sum(a * a), 1e-12))
    if k <= 0 or not np.allclose(b, k * a, atol=1e-9, rtol=1e-9):
        return ()
    return tuple(replace(s, offset=tuple(k * np.asarray(s.offset))) for s in rig.sites)


def source_rotations_from_rest(skeleton: Skeleton, world_T_joint: np.ndarray, rest_R: np.ndarray) -> np.ndarray:
    """``G = R_world(t) · R_restᵀ``: each joint's world rotation from its rest, ``(F, J, 3, 3)``."""
    return world_T_joint[..., :3, :3] @ np.swapaxes(rest_R, -1, -2)[None]


def transfer_rotations(G: np.ndarray, mapping: JointMapping, alignment: RestAlignment) -> tuple[np.ndarray, np.ndarray]:
    """Desired target world rotations ``(F, J_t, 3, 3)`` and which joints have one ``(J_t,)`` bool."""
    tgt = mapping.target
    F = G.shape[0]
    desired = np.broadcast_to(np.eye(3), (F, tgt.n_joints, 3, 3)).copy()
    has = np.zeros(tgt.n_joints, bool)
    ref = alignment.target_reference
    for s, t in mapping.index_pairs():
        desired[:, t] = G[:, s] @ ref[t]
        has[t] = True
    for ch in alignment.chains:
        desired[:, ch.target] = interpolate_chain_rotations(G, ch) @ ref[ch.target]
        has[ch.target] = True
    return desired, has


def project_pose(skeleton: Skeleton, desired: np.ndarray, has: np.ndarray,
                 hints: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Rotation DOFs ``q (F, D)`` realising world rotations ``desired (F, J, 3, 3)`` for joints with
    ``has`` (rest elsewhere), top-down, each joint within its limits; translation DOFs are 0.

    ``hints`` maps a joint index to ``(F, d)`` angles preferred among equally good solutions (see
    :func:`~retarget.dof_projection.project_rotations`)."""
    hints = hints or {}
    F, J = desired.shape[0], skeleton.n_joints
    q = np.zeros((F, skeleton.n_dofs))
    W = np.empty((F, J, 3, 3))
    for j in range(J):
        p = int(skeleton.parents[j])
        base = (W[:, p] if p >= 0 else np.eye(3)) @ skeleton.rest_rotations[j]
        sl = skeleton.dof_slice(j)
        idx = [i for i in range(sl.start, sl.stop) if skeleton.dof_is_rotation[i]]
        if idx:
            axes = skeleton.dof_axis[idx]
            R_loc = np.swapaxes(base, -1, -2) @ desired[:, j] if has[j] else np.broadcast_to(np.eye(3), (F, 3, 3))
            q[:, idx] = project_rotations(axes, R_loc, skeleton.lower[idx], skeleton.upper[idx],
                                          hint=hints.get(j) if has[j] else None)
            W[:, j] = base @ rotation_from_dofs(axes, q[:, idx])
        else:
            W[:, j] = base
    rot = skeleton.dof_is_rotation
    q[:, rot] = unwrap_within_limits(q[:, rot], skeleton.lower[rot], skeleton.upper[rot])
    return q


def place_root(skeleton: Skeleton, q: np.ndarray, joint: int, position: np.ndarray) -> np.ndarray:
    """Set the translation DOFs above ``joint`` so that it sits at ``position (F, 3)`` (least squares)."""
    trans = [i for i in range(skeleton.n_dofs)
             if not skeleton.dof_is_rotation[i] and skeleton.ancestors[joint, skeleton.dof_joint[i]]]
    out = np.array(q, float)
    if not trans:
        return out
    out[:, trans] = 0.0
    fk = forward_kinematics_full(skeleton, out)
    delta = position - fk.world_T_joint[:, joint, :3, 3]
    A = np.swapaxes(fk.dof_axis_world[:, trans], -1, -2)  # (F, 3, k)
    out[:, trans] = np.einsum("fka,fa->fk", np.linalg.pinv(A), delta)
    out[:, trans] = np.clip(out[:, trans], skeleton.lower[trans], skeleton.upper[trans])
    return out


def _point_arrays(points: Sequence[ContactPoint]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([p.joint for p in points], int),
            np.array([p.offset for p in points], float).reshape(-1, 3))


def _positions(world_T: np.ndarray, points: Sequence[ContactPoint]) -> np.ndarray:
    pj, po = _point_arrays(points)
    if pj.size == 0:
        return np.zeros((world_T.shape[0], 0, 3))
    return attached_point_positions(world_T, pj, po)


def transfer(motion: Motion, target: Rig | Skeleton | Motion | str, *,
             mapping: JointMapping | MappingSpec | None = None,
             options: TransferOptions = TransferOptions(),
             source_sites: Sequence | None = None,
             source_contacts: dict | None = None) -> TransferResult:
    """Retarget ``motion`` to ``target`` (a rig, a rig name, a skeleton or a motion whose skeleton is used;
    a motion also lends a standing frame when the skeleton's rest pose is not a pose).

    Parameters
    ----------
    mapping : a :class:`JointMapping`, a :class:`MappingSpec` read from a file, or None (automatic)
    options : :class:`TransferOptions`
    source_sites : the source rig's sites (sole points); default: those of the built-in rig the
        source skeleton comes from, if any
    source_contacts : ``{source contact point name: (F,) bool}`` to use instead of detecting them
        (e.g. the truth of a synthetic motion, keyed by site name); points not listed are detected

    Returns
    -------
    TransferResult
        ``report`` holds ``foot_skating_mm`` (mean sliding per contact phase) and
        ``foot_skating_naive_mm`` (the same for the plain rotation copy), ``floor_penetration_mm`` (max),
        ``limit_violations``, ``end_effector_error_mm``, ``jitter`` (rad/s²), ``joint_angle_difference_deg``
        and ``mapping`` (source → target joint names), among others.
    """
    tgt, tgt_sites, tgt_motion = _target_parts(target)
    src = motion.skeleton
    if source_sites is None:
        source_sites = _builtin_sites(src)
    if not isinstance(mapping, JointMapping):
        mapping = resolve_mapping(src, tgt, mapping)
    elif mapping.source is not src and mapping.source.joint_names != src.joint_names:
        raise SpecificationError("the mapping was made for another source skeleton")
    mode = options.mode
    if mode == "auto":
        legs = all(k in mapping.target_labels for k in ("hip_l", "hip_r", "ankle_l", "ankle_r"))
        arm = any(s.name == "end_effector" for s in tgt_sites)
        mode = "end_effector" if (arm and not legs) else "humanoid"
    if mode == "end_effector":
        from retarget.effector_tracking import track_end_effector

        return track_end_effector(motion, tgt, tgt_sites, mapping, options)
    if not mapping.pairs:
        raise SpecificationError(
            f"no joints of {src.name!r} correspond to joints of {tgt.name!r}; give a mapping file (--map)")
    return _transfer_humanoid(motion, mapping, tgt_sites, tuple(source_sites), options, source_contacts or {},
                              tgt_motion)


def _pelvis(skeleton: Skeleton, labels: dict) -> int:
    return skeleton.joint_index(labels["pelvis"]) if "pelvis" in labels else skeleton.roots[0]


def _transfer_humanoid(motion: Motion, mapping: JointMapping, tgt_sites: tuple, src_sites: tuple,
                       options: TransferOptions, given: dict, tgt_motion: Motion | None) -> TransferResult:
    src, tgt = mapping.source, mapping.target
    F, rate = motion.n_frames, motion.rate
    fk_s = forward_kinematics(src, motion.q)
    # a skeleton whose rest pose does not stand is aligned from a standing frame of its motion
    src_base = _standing_frame(src, mapping.source_labels, fk_s)
    tgt_base = None if tgt_motion is None else _standing_frame(
        tgt, mapping.target_labels, forward_kinematics(tgt, tgt_motion.q))
    level_feet = _feet_stand_flat(tgt, mapping.target_labels, tgt_sites)
    align = align_rest_poses(mapping, source_pose=src_base, target_pose=tgt_base, level_feet=level_feet)
    G = source_rotations_from_rest(src, fk_s, align.source_rest)
    desired, has = transfer_rotations(G, mapping, align)
    q = project_pose(tgt, desired, has, _same_dof_hints(motion, mapping))

    leg_s = leg_length(src, mapping.source_labels)
    leg_t = leg_length(tgt, mapping.target_labels)
    if options.root_scale is not None:
        scale = float(options.root_scale)
    elif leg_s > 0 and leg_t > 0:
        scale = leg_t / leg_s
    else:
        scale = _size(tgt) / max(_size(src), 1e-9)
    ps, pt = _pelvis(src, mapping.source_labels), _pelvis(tgt, mapping.target_labels)
    pelvis_path = scale * fk_s[:, ps, :3, 3]
    q = place_root(tgt, q, pt, pelvis_path)

    # contacts on the source, given to the target's points of the same side and role
    src_points = foot_points(src, mapping.source_labels, src_sites, **_sole_pose(
        src, mapping.source_labels, None, _feet_stand_flat(src, mapping.source_labels, src_sites)))
    sole_kw = _sole_pose(tgt, mapping.target_labels, align.target_reference, level_feet)
    tgt_points = foot_points(tgt, mapping.target_labels, tgt_sites, **sole_kw)
    tgt_flat = _flat_positions(tgt, tgt_points, sole_kw)
    xs = _positions(fk_s, src_points)
    size_s = (leg_s if leg_s > 0 else REFERENCE_LEG_LENGTH) / REFERENCE_LEG_LENGTH
    src_contacts = (detect_contacts(xs, rate, options=options.contact, size=size_s)
                    if src_points else np.zeros((F, 0), bool))
    for i, p in enumerate(src_points):
        if p.name in given:
            src_contacts[:, i] = np.asarray(given[p.name], bool).reshape(F)
    unknown = set(given) - {p.name for p in src_points}
    if unknown:
        raise SpecificationError(f"source_contacts names {sorted(unknown)} are not contact points of "
                                 f"{src.name!r}; its points: {', '.join(p.name for p in src_points)}")
    key = {(p.side, p.role): i for i, p in enumerate(src_points)}
    counterpart = np.array([key.get((p.side, p.role), -1) for p in tgt_points], int)
    tgt_contacts = np.zeros((F, len(tgt_points)), bool)
    # how firmly each contact is held: a point that creeps or lifts in the source (a foot rolling over
    # it) yields to a point of the same foot that stays put, where the two cannot both be held
    src_speeds = point_speeds(xs, rate) / size_s
    src_firm = 1.0 / (1.0 + (src_speeds / options.creep_speed) ** 2)
    # within a contact phase a point may still rise a little (a heel peeling off): the target follows
    # its rise above the lowest height of the phase, scaled, instead of being pinned down
    src_lift = np.zeros_like(src_firm)
    for k in range(len(src_points)):
        for a, b in contact_phases(src_contacts[:, k]):
            src_lift[a:b, k] = xs[a:b, k, 2] - xs[a:b, k, 2].min()
    firmness = np.ones((F, len(tgt_points)))
    lift = np.zeros((F, len(tgt_points)))
    for i, k in enumerate(counterpart):
        if k >= 0:
            tgt_contacts[:, i] = src_contacts[:, k]
            firmness[:, i] = src_firm[:, k]
            lift[:, i] = scale * src_lift[:, k]

    # contact heights: 0 for points on the soles; a joint centre keeps its counterpart's height above
    # the source's floor, scaled
    contact_height = np.zeros(len(tgt_points))
    if src_points and src_contacts.any():
        zs = xs[..., 2]
        sole_s = np.array([p.on_sole for p in src_points])
        pick = src_contacts & sole_s[None] if (src_contacts & sole_s[None]).any() else None
        floor_s = float(np.median(zs[pick])) if pick is not None else float(
            np.median(np.where(src_contacts, zs, np.inf).min(axis=1)[src_contacts.any(axis=1)]))
        for i, k in enumerate(counterpart):
            if k >= 0 and not tgt_points[i].on_sole and src_contacts[:, k].any():
                contact_height[i] = scale * max(float(np.median(zs[src_contacts[:, k], k])) - floor_s, 0.0)
    tgt_heights = contact_height[None] + lift
    offset = 0.0
    if options.floor_offset and tgt_points:
        xt = _positions(forward_kinematics(tgt, q), tgt_points)
        z = (xt[..., 2] - contact_height)[tgt_contacts]
        offset = -float(np.median(z)) if z.size else -float(np.percentile(xt[..., 2].min(axis=1), 5))
        q = place_root(tgt, q, pt, pelvis_path + np.array([0.0, 0.0, offset]))
    naive = q.copy()

    hand_points, hand_targets = _hand_targets(mapping, fk_s, scale, offset) if options.hands else ((), None)
    ik_stats = {"frames_solved": 0, "failures": 0}
    if options.contacts and (tgt_points or hand_points):
        q, ik_stats = _hold(tgt, naive, tgt_points, tgt_contacts, tgt_heights, firmness, tgt_flat, rate,
                            options, hand_points, hand_targets)

    out = Motion(tgt, q, rate, {"source": src.name, "retargeted_from": motion.meta.get("source_path", src.name)})
    naive_motion = Motion(tgt, naive, rate, dict(out.meta))
    report = _report(motion, out, naive_motion, mapping, align, G, tgt_points, tgt_contacts, fk_s, scale,
                     offset, ik_stats)
    return TransferResult(out, report, tgt_contacts, tgt_points, naive_motion)


def _feet_stand_flat(skeleton: Skeleton, labels: dict, sites: tuple) -> bool:
    """Whether the rest pose's feet can be trusted to stand flat: it stands, and on sole sites or on
    the floor (its lowest foot joint a little above z = 0, as in the built-in rigs)."""
    from retarget.contacts import is_standing
    from retarget.rest_alignment import rest_pose

    pos, _ = rest_pose(skeleton)
    if not is_standing(skeleton, labels, pos):
        return False
    feet = [j for s in "lr" if f"ankle_{s}" in labels for j in skeleton.subtree(labels[f"ankle_{s}"])]
    if any("heel" in s.name.lower() and skeleton.joint_index(s.joint) in feet for s in sites):
        return True
    leg = leg_length(skeleton, labels, pos)
    return bool(feet) and -0.01 * leg <= float(pos[feet, 2].min()) <= 0.08 * leg


def _standing_frame(skeleton: Skeleton, labels: dict, world_T: np.ndarray | None) -> tuple | None:
    """``(positions (J, 3), rotations (J, 3, 3))`` of the motion's most upright standing frame, or
    None when the rest pose stands (it is used then) or no frame does."""
    from retarget.contacts import is_standing
    from retarget.rest_alignment import rest_pose

    if is_standing(skeleton, labels, rest_pose(skeleton)[0]) or world_T is None:
        return None
    if not all(k in labels for k in ("hip_l", "hip_r", "ankle_l", "ankle_r")):
        return None
    P = world_T[..., :3, 3]
    legs = sum(P[:, skeleton.joint_index(labels[f"hip_{s}"]), 2] - P[:, skeleton.joint_index(labels[f"ankle_{s}"]), 2]
               for s in "lr")
    for f in np.argsort(-legs)[:50]:
        if is_standing(skeleton, labels, P[f]):
            return P[f].copy(), world_T[f, :, :3, :3].copy()
    return None


def _sole_pose(skeleton: Skeleton, labels: dict, reference: np.ndarray | None, flat_rest: bool) -> dict:
    """``foot_points`` keyword arguments: where to find the soles. The rest pose if its feet stand
    flat (``flat_rest``); else the aligned reference pose (a target's, whose feet were turned like the
    source's standing feet); else nowhere — joint centres are used as they are and their contact
    heights come from the data."""
    from retarget.contacts import is_standing
    from retarget.rest_alignment import positions_from_orientations

    if flat_rest:
        return {}
    if reference is not None:
        p = positions_from_orientations(skeleton, reference)
        if is_standing(skeleton, labels, p):
            return {"pose": (p, reference), "on_floor": False}
    return {"drop": False}


def _flat_positions(skeleton: Skeleton, points: tuple, sole_kw: dict) -> np.ndarray | None:
    """World positions ``(P, 3)`` of the contact points in the standing pose they were placed in."""
    from retarget.rest_alignment import rest_pose

    if sole_kw.get("drop", True) is False or not points:
        return None
    pos, rot = sole_kw.get("pose") or rest_pose(skeleton)
    return np.array([pos[p.joint] + rot[p.joint] @ np.asarray(p.offset) for p in points])


def _same_dof_hints(motion: Motion, mapping: JointMapping) -> dict[int, np.ndarray]:
    """The source's own angles for target joints whose rotation DOFs have the same axes as their
    source joint's (a skeleton and its scaled or renamed copies)."""
    src, tgt = mapping.source, mapping.target
    hints = {}
    for s, t in mapping.index_pairs():
        ss, st = src.dof_slice(int(s)), tgt.dof_slice(int(t))
        rs = [i for i in range(ss.start, ss.stop) if src.dof_is_rotation[i]]
        rt = [i for i in range(st.start, st.stop) if tgt.dof_is_rotation[i]]
        if rs and len(rs) == len(rt) and np.allclose(src.dof_axis[rs], tgt.dof_axis[rt], atol=1e-9) \
                and np.allclose(src.rest_rotations[s], tgt.rest_rotations[t], atol=1e-9):
            hints[int(t)] = motion.q[:, rs]
    return hints


def _size(skeleton: Skeleton) -> float:
    from retarget.rest_alignment import rest_pose

    p = rest_pose(skeleton)[0]
    return float(np.max(np.ptp(p, axis=0)))


def _hand_targets(mapping: JointMapping, fk_s: np.ndarray, scale: float, offset: float):
    pts, tg = [], []
    for lab in ("wrist_l", "wrist_r"):
        if lab in mapping.source_labels and lab in mapping.target_labels:
            j = mapping.target.joint_index(mapping.target_labels[lab])
            pts.append(ContactPoint(mapping.target_labels[lab], j, (0.0, 0.0, 0.0), lab[-1], "hand", "joints"))
            tg.append(scale * fk_s[:, mapping.source.joint_index(mapping.source_labels[lab]), :3, 3]
                      + np.array([0.0, 0.0, offset]))
    return tuple(pts), (np.stack(tg, axis=1) if tg else None)


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def contact_targets(x: np.ndarray, contacts: np.ndarray, points: Sequence[ContactPoint], blend: int,
                    weight: float, heights: np.ndarray | None = None,
                    firmness: np.ndarray | None = None,
                    flat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """IK targets ``(F, P, 3)`` and weights ``(F, P)`` that hold each contact phase at one spot.

    A point's anchor is its mean (x, y) over the phase, weighted by ``firmness (F, P)`` (how still the
    source point is; weights are multiplied by it too) — unless another point on the same segment
    (heel and ball on the ankle) is already held when it lands, in which case it is put where it
    would be if the foot stood flat at
    the foot's current heading: ``flat (P, 3)`` are the points' positions in a standing pose (without
    it, the offset at landing is kept). A rolling foot stays rigid. Its height is ``heights (F, P)``: 0 for a point on the sole (the default), the
    contact height of a joint centre otherwise. Within ``blend`` frames before a phase the
    target is the point's own path plus the correction it will need at landing, ramped in smoothly
    (after a phase the IK lets its correction decay, see :class:`~retarget.contact_ik.PointIK`).
    """
    F, P, _ = x.shape
    z = np.zeros((F, P)) if heights is None else np.asarray(heights, float)
    firm = np.ones((F, P)) if firmness is None else np.asarray(firmness, float)
    targets = x.copy()
    weights = np.zeros((F, P))
    phases = sorted((a, b, p) for p in range(P) for a, b in contact_phases(contacts[:, p]))
    held: list[tuple[int, int, int, np.ndarray]] = []
    for a, b, p in phases:
        partner = next((h for h in held if h[2] != p and points[h[2]].joint == points[p].joint
                        and h[0] <= a < h[1]), None)
        if partner is not None:
            A = partner[3] + _flat_offset(x[a], points, partner[2], p, flat)
        else:
            w = firm[a:b, p] + 1e-9
            A = (w[:, None] * x[a:b, p, :2]).sum(axis=0) / w.sum()
        held.append((a, b, p, A))
        targets[a:b, p, :2] = A
        targets[a:b, p, 2] = z[a:b, p]
        weights[a:b, p] = weight * firm[a:b, p]
        landing = targets[a, p] - x[a, p]
        for k in range(1, blend + 1):
            f = a - k
            if f < 0 or contacts[f, p] or weights[f, p] > 0:
                break
            alpha = float(_smoothstep(np.array(1.0 - k / (blend + 1.0))))
            targets[f, p] = x[f, p] + alpha * landing
            weights[f, p] = weight * alpha * firm[a, p]
    return targets, weights


def _flat_offset(x: np.ndarray, points: Sequence[ContactPoint], i: int, k: int, flat: np.ndarray | None) -> np.ndarray:
    """Horizontal offset of point ``k`` from point ``i`` of the same foot when the foot stands flat,
    turned to the foot's heading in ``x (P, 3)`` (the heel→ball line); the current offset without
    ``flat``."""
    here = x[k, :2] - x[i, :2]
    if flat is None:
        return here
    side = points[i].side
    heel = next((n for n, p in enumerate(points) if p.side == side and p.role == "heel"), None)
    ball = next((n for n, p in enumerate(points) if p.side == side and p.role == "ball"), None)
    if heel is None or ball is None:
        return here
    now, rest = x[ball, :2] - x[heel, :2], flat[ball, :2] - flat[heel, :2]
    if np.linalg.norm(now) < 1e-9 or np.linalg.norm(rest) < 1e-9:
        return here
    yaw = np.arctan2(now[1], now[0]) - np.arctan2(rest[1], rest[0])
    c, s = np.cos(yaw), np.sin(yaw)
    d = flat[k, :2] - flat[i, :2]
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def _dof_weights(skeleton: Skeleton, size: float) -> np.ndarray:
    w = np.ones(skeleton.n_dofs)
    root_joints = skeleton.dof_joint == skeleton.roots[0]
    w[root_joints & skeleton.dof_is_rotation] = 10.0
    w[~skeleton.dof_is_rotation] = 100.0 / max(size, 1e-3) ** 2
    return w


def _hold(tgt: Skeleton, naive: np.ndarray, points: tuple, contacts: np.ndarray, heights: np.ndarray,
          firmness: np.ndarray, flat: np.ndarray | None, rate: float, options: TransferOptions,
          hand_points: tuple, hand_targets: np.ndarray | None):
    F = naive.shape[0]
    all_points = tuple(points) + tuple(hand_points)
    pj, po = _point_arrays(all_points)
    x = _positions(forward_kinematics(tgt, naive), all_points)
    P, Pf = len(all_points), len(points)
    targets = x.copy()
    weights = np.zeros((F, P))
    blend = int(round(options.blend_time * rate))
    if Pf:
        targets[:, :Pf], weights[:, :Pf] = contact_targets(x[:, :Pf], contacts, points, blend,
                                                           options.contact_weight, heights, firmness, flat)
    if hand_targets is not None:
        targets[:, Pf:] = hand_targets
        weights[:, Pf:] = options.hand_weight
    z_lo = np.full((F, P), -np.inf)
    z_hi = np.full((F, P), np.inf)
    z_lo[:, :Pf] = 0.0
    size = max(leg_length(tgt, {}) or 0.0, 0.0)
    # weight of the change of the correction: with nothing else acting it decays by r = w / (1 + w)
    # per frame, r = exp(-1 / (rate * smooth_time))
    r = float(np.exp(-1.0 / max(rate * options.smooth_time, 1e-9)))
    ik = PointIK(tgt, pj, po, w_ref=_dof_weights(tgt, size if size > 0 else REFERENCE_LEG_LENGTH),
                 w_smooth=r / max(1.0 - r, 1e-9))
    out = naive.copy()
    delta = np.zeros(ik.free.size)
    solved = failures = iters = 0
    for f in range(F):
        r = ik.solve(naive[f], targets=targets[f], w_target=weights[f], z_lower=z_lo[f], z_upper=z_hi[f],
                     delta_prev=delta)
        out[f] = r.q
        delta = r.q[ik.free] - naive[f, ik.free]
        solved += r.solved
        failures += r.solved and not r.success
        iters += r.iterations
    rot = tgt.dof_is_rotation
    out[:, rot] = unwrap_within_limits(out[:, rot], tgt.lower[rot], tgt.upper[rot])
    return out, {"frames_solved": solved, "failures": failures, "mean_iterations": iters / max(solved, 1)}


def _report(src_motion: Motion, out: Motion, naive: Motion, mapping: JointMapping, align: RestAlignment,
            G: np.ndarray, points: tuple, contacts: np.ndarray, fk_s: np.ndarray, scale: float, offset: float,
            ik_stats: dict) -> dict:
    tgt = out.skeleton
    fk_t, fk_n = out.world_transforms(), naive.world_transforms()
    x_t, x_n = _positions(fk_t, points), _positions(fk_n, points)
    skate, skate_n = mm.foot_skating(x_t, contacts), mm.foot_skating(x_n, contacts)
    # end effectors (wrists, ankles, head) against the source's, scaled like the root
    effectors = [lab for lab in ("wrist_l", "wrist_r", "ankle_l", "ankle_r", "head")
                 if lab in mapping.source_labels and lab in mapping.target_labels]
    ee_err = np.zeros((out.n_frames, 0))
    if effectors:
        js = [mapping.source.joint_index(mapping.source_labels[lab]) for lab in effectors]
        jt = [tgt.joint_index(mapping.target_labels[lab]) for lab in effectors]
        ref = scale * fk_s[:, js, :3, 3] + np.array([0.0, 0.0, offset])
        ee_err = mm.end_effector_error(fk_t[:, jt, :3, 3], ref)
    # joint-angle difference: each mapped joint's world rotation from the reference, source vs target
    per_joint = {}
    diffs = []
    for s, t in mapping.index_pairs():
        Gt = fk_t[:, t, :3, :3] @ align.target_reference[t].T
        d = np.degrees(mm.rotation_difference(Gt, G[:, s]))
        per_joint[tgt.joint_names[t]] = round(float(d.mean()), 4)
        diffs.append(d)
    diffs_all = np.concatenate(diffs) if diffs else np.zeros(0)
    rot_t = tgt.dof_is_rotation
    pairs = mapping.as_dict()
    chains = {tgt.joint_names[c.target]: [mapping.source.joint_names[k] for k in c.source_joints]
              for c in align.chains}
    mapped_t = set(pairs.values()) | set(chains)
    return {
        "mode": "humanoid",
        "source": mapping.source.name,
        "target": tgt.name,
        "frames": out.n_frames,
        "rate": out.rate,
        "mapping": pairs,
        "mapping_origin": dict(mapping.origin),
        "chains": chains,
        "unmapped_target_joints": [n for n in tgt.joint_names if n not in mapped_t],
        "root_scale": scale,
        "vertical_offset_m": offset,
        "contact_points": [p.name for p in points],
        "contact_phases": int(len(skate)),
        "foot_skating_mm": mm.summary(skate, 1e3)["mean"],
        "foot_skating_max_mm": mm.summary(skate, 1e3)["max"],
        "foot_skating_naive_mm": mm.summary(skate_n, 1e3)["mean"],
        "foot_skating_naive_max_mm": mm.summary(skate_n, 1e3)["max"],
        "floor_penetration_mm": 1e3 * mm.floor_penetration(x_t),
        "floor_penetration_naive_mm": 1e3 * mm.floor_penetration(x_n),
        "limit_violations": tgt.limit_violations(out.q),
        "limit_violations_naive": tgt.limit_violations(naive.q),
        "end_effector_error_mm": mm.summary(ee_err, 1e3)["mean"],
        "end_effector_error_max_mm": mm.summary(ee_err, 1e3)["max"],
        "end_effectors": effectors,
        "jitter": mm.jitter(out.q, out.rate, rot_t),
        "jitter_naive": mm.jitter(naive.q, out.rate, rot_t),
        "jitter_source": mm.jitter(src_motion.q, src_motion.rate, src_motion.skeleton.dof_is_rotation),
        "joint_angle_difference_deg": {"mean": float(diffs_all.mean()) if diffs_all.size else 0.0,
                                       "max": float(diffs_all.max()) if diffs_all.size else 0.0,
                                       "per_joint": per_joint},
        "ik": ik_stats,
    }
