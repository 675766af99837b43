"""Motion transfer: a motion on one skeleton played by another character or robot, feet planted.

The steps, for a humanoid target (:func:`transfer`):

1. **Mapping** (:mod:`retarget.motion_transfer.mapping`): corresponding joints by name and topology, completed or
   overridden by a TOML file.
2. **Rest-pose alignment** (:mod:`retarget.motion_transfer.rest_alignment`): a reference pose of the target whose
   mapped bones point like the source's at rest (T vs A pose, bone axes and roll, facing, up axis).
3. **Rotations**: each source joint's world rotation from its rest, ``G = R_s(t) R_s,restᵀ``, is applied
   to the target's reference, ``R_t(t) = G · R_t,ref``; joints inside chains of different lengths get
   rotations interpolated along the source chain; unmapped joints keep their rest pose.
4. **DOFs** (:mod:`retarget.motion_transfer.dof_projection`): top-down, each target joint's desired rotation relative
   to its (already solved) parent is projected onto the joint's own DOF axes within its limits.
5. **Root**: the pelvis follows the source's scaled by the ratio of leg lengths (hip-knee-ankle), and
   a vertical offset puts the target's soles on the floor (z = 0) where the source's were in contact.
6. **Contacts** (:mod:`retarget.contacts`, :mod:`retarget.motion_transfer.contact_plan`, :mod:`retarget.ik.point_ik`):
   contacts detected on the source's sole points are given to the target's points of the same side
   and role (heel, ball, toe); a per-frame CasADi IK holds each contacting point fixed on the floor,
   keeps every sole point above it, respects the limits as hard bounds and otherwise stays as close
   as possible to step 5's pose. A contact's place on the floor is held with the full weight, its
   height (the source point's, scaled) with ``height_weight`` of it: a foot of other proportions
   cannot match the heights of its heel, ball and toe at every frame while two of them stay put.
   Corrections are ramped in over ``blend_time`` before a landing; after lift-off a correction fades
   with the time constant ``smooth_time``. A source that already holds a foot still, on its own
   skeleton, gets it back unchanged: the anchors are where its points rest, and a contact begins
   and ends where they come to rest and start to move (:mod:`retarget.contacts`).

A skeleton whose rest pose is not a standing pose (some BVH files draw every bone along one axis
and turn them into place in every frame) is aligned from its most upright standing frame instead —
the source's own, or the target's if the target is given as a motion.

For a target that is a serial arm with an ``end_effector`` site (``robot_arm``), the source's right
hand is tracked instead (:mod:`retarget.motion_transfer.arm`).

The *naive* result reported beside the final one is step 5's pose: a plain rotation copy with the
root scaled, as most tools produce it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import (
    forward_kinematics,
    rest_pose,
)
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, Rig, load_rig
from mocap.skeleton import Skeleton
from retarget import metrics as mm
from retarget.contacts import REFERENCE_LEG_LENGTH
from retarget.foot_points import ContactPoint, leg_length
from retarget.ik.point_ik import (
    PointIK,
    correction_weights,
    smoothing_weight,
    solve_frames,
)
from retarget.motion_transfer.arm import track_end_effector
from retarget.motion_transfer.contact_plan import (
    ContactPlan,
    contact_targets,
    feet_stand_flat,
    plan_contacts,
    point_positions,
    vertical_offset,
)
from retarget.motion_transfer.dof_projection import (
    project_rotations,
    rotation_from_dofs,
    unwrap_within_limits,
)
from retarget.motion_transfer.mapping import JointMapping, MappingSpec, resolve_mapping
from retarget.motion_transfer.options import TransferOptions, TransferResult
from retarget.motion_transfer.rest_alignment import (
    RestAlignment,
    align_rest_poses,
    interpolate_chain_rotations,
    positions_from_orientations,
    standing_frame,
)
from retarget.motion_transfer.root_placement import place_root, root_unplaced

__all__ = [
    "project_pose",
    "source_rotations_from_rest",
    "transfer",
    "transfer_rotations",
]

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
    :func:`~retarget.motion_transfer.dof_projection.project_rotations`)."""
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
        and ``mapping`` (source → target joint names), among others; ``seconds`` the wall time of the call.
    """
    t0 = time.perf_counter()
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
        result = track_end_effector(motion, tgt, tgt_sites, mapping, options)
    elif not mapping.pairs:
        raise SpecificationError(
            f"no joints of {src.name!r} correspond to joints of {tgt.name!r}; give a mapping file (--map)")
    else:
        result = _transfer_humanoid(motion, mapping, tgt_sites, tuple(source_sites), options, source_contacts or {},
                                    tgt_motion)
    result.report["seconds"] = time.perf_counter() - t0
    return result


def _pelvis(skeleton: Skeleton, labels: dict) -> int:
    return skeleton.joint_index(labels["pelvis"]) if "pelvis" in labels else skeleton.roots[0]


def _transfer_humanoid(motion: Motion, mapping: JointMapping, tgt_sites: tuple, src_sites: tuple,
                       options: TransferOptions, given: dict, tgt_motion: Motion | None) -> TransferResult:
    src, tgt = mapping.source, mapping.target
    rate = motion.rate
    fk_s = forward_kinematics(src, motion.q)
    # a skeleton whose rest pose does not stand is aligned from a standing frame of its motion
    src_base = standing_frame(src, mapping.source_labels, fk_s)
    tgt_base = None if tgt_motion is None else standing_frame(
        tgt, mapping.target_labels, forward_kinematics(tgt, tgt_motion.q))
    if tgt_base is None and src_base is not None and tgt.joint_names == src.joint_names:
        # the source's own skeleton, or a copy of it: the same standing frame serves both
        tgt_base = (positions_from_orientations(tgt, src_base[1]), src_base[1])
    level_feet = feet_stand_flat(tgt, mapping.target_labels, tgt_sites)
    align = align_rest_poses(mapping, source_pose=src_base, target_pose=tgt_base, level_feet=level_feet)
    G = source_rotations_from_rest(src, fk_s, align.source_rest)
    desired, has = transfer_rotations(G, mapping, align)
    q = project_pose(tgt, desired, has, _same_dof_hints(motion, mapping))

    leg_s, leg_t = leg_length(src, mapping.source_labels), leg_length(tgt, mapping.target_labels)
    if options.root_scale is not None:
        scale = float(options.root_scale)
    elif leg_s > 0 and leg_t > 0:
        scale = leg_t / leg_s
    else:
        scale = _size(tgt) / max(_size(src), 1e-9)
    pt = _pelvis(tgt, mapping.target_labels)
    pelvis_path = scale * fk_s[:, _pelvis(src, mapping.source_labels), :3, 3]
    unplaced = root_unplaced(tgt, q, pt)
    q, fk_naive = place_root(tgt, q, pt, pelvis_path, unplaced)

    plan = plan_contacts(mapping, align, fk_s, rate, source_sites=src_sites, target_sites=tgt_sites,
                         level_feet=level_feet, scale=scale, options=options.contact,
                         creep_speed=options.creep_speed, given=given)
    offset = vertical_offset(plan, fk_naive) if options.floor_offset else 0.0
    if offset:
        q, fk_naive = place_root(tgt, q, pt, pelvis_path + np.array([0.0, 0.0, offset]), unplaced)
    naive = q.copy()

    hand_points, hand_targets = _hand_targets(mapping, fk_s, scale, offset) if options.hands else ((), None)
    ik_stats = {"frames_solved": 0, "failures": 0}
    if options.contacts and (plan.points or hand_points):
        q, ik_stats = _hold(tgt, naive, fk_naive, plan, rate, options, hand_points, hand_targets)

    out = Motion(tgt, q, rate, {"source": src.name, "retargeted_from": motion.meta.get("source_path", src.name)})
    naive_motion = Motion(tgt, naive, rate, dict(out.meta))
    report = _report(motion, out, naive_motion, fk_naive, mapping, align, G, plan.points, plan.contacts, fk_s,
                     scale, offset, ik_stats)
    return TransferResult(out, report, plan.contacts, plan.points, naive_motion)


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


def _hold(tgt: Skeleton, naive: np.ndarray, fk_naive: np.ndarray, plan: ContactPlan, rate: float,
          options: TransferOptions, hand_points: tuple, hand_targets: np.ndarray | None) -> tuple[np.ndarray, dict]:
    """The contact IK over all frames: plan's contacts held, soles above the floor, hands if asked
    (``fk_naive (F, J, 4, 4)``: the world transforms of ``naive``)."""
    F = naive.shape[0]
    points = tuple(plan.points) + tuple(hand_points)
    x = point_positions(fk_naive, points)
    P, Pf = len(points), len(plan.points)
    targets, weights = x.copy(), np.zeros((F, P, 3))
    if Pf:
        targets[:, :Pf], w = contact_targets(
            x[:, :Pf], plan.contacts, plan.points, round(options.blend_time * rate), options.contact_weight,
            plan.heights, plan.firmness)
        weights[:, :Pf] = w[..., None] * np.array([1.0, 1.0, options.height_weight])
    if hand_targets is not None:
        targets[:, Pf:] = hand_targets
        weights[:, Pf:] = options.hand_weight
    z_lower = np.full((F, P), -np.inf)
    z_lower[:, :Pf] = 0.0  # every sole point above the floor, always
    size = leg_length(tgt, {}) or REFERENCE_LEG_LENGTH
    ik = PointIK(tgt, [p.joint for p in points], [p.offset for p in points],
                 w_ref=correction_weights(tgt, size), w_smooth=smoothing_weight(rate, options.smooth_time),
                 method=options.ik_method)
    t0 = time.perf_counter()
    q, stats = solve_frames(ik, naive, targets=targets, w_target=weights, z_lower=z_lower,
                            z_upper=np.full((F, P), np.inf))
    stats["seconds"] = time.perf_counter() - t0
    stats["method"] = options.ik_method
    stats["ipopt_fallbacks"] = ik.fallbacks
    rot = tgt.dof_is_rotation
    q[:, rot] = unwrap_within_limits(q[:, rot], tgt.lower[rot], tgt.upper[rot])
    return q, stats


def _report(src_motion: Motion, out: Motion, naive: Motion, fk_n: np.ndarray, mapping: JointMapping,
            align: RestAlignment, G: np.ndarray, points: tuple, contacts: np.ndarray, fk_s: np.ndarray, scale: float,
            offset: float, ik_stats: dict) -> dict:
    tgt = out.skeleton
    fk_t = out.world_transforms()
    x_t, x_n = point_positions(fk_t, points), point_positions(fk_n, points)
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
        "contact_phases": len(skate),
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
        "jitter": mm.mean_abs_acceleration(out.q, out.rate, rot_t),
        "jitter_naive": mm.mean_abs_acceleration(naive.q, out.rate, rot_t),
        "jitter_source": mm.mean_abs_acceleration(src_motion.q, src_motion.rate, src_motion.skeleton.dof_is_rotation),
        "joint_angle_difference_deg": {"mean": float(diffs_all.mean()) if diffs_all.size else None,
                                       "max": float(diffs_all.max()) if diffs_all.size else None,
                                       "per_joint": per_joint},
        "ik": ik_stats,
        "not_measured": {k: why for k, why in (
            ("foot_skating_mm", "no contact phase in the source: the feet never stand still on the floor"),
            ("end_effector_error_mm", "no end effector mapped"),
        ) if not (skate.size if k == "foot_skating_mm" else np.size(ee_err))},
    }
