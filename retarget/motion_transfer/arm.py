"""A serial arm's end effector tracking the source's hand: the seed's IK example, frame by frame.

A robot arm has no legs or spine to map rotations to; what it can do is put its tool where the
performer's hand is. The source's wrist (``wrist_r`` by default) is taken relative to the shoulder of
the same side, in the frame of the pelvis's heading (so walking and turning do not move the target),
turned so that the source's rest arm direction becomes the arm's rest direction (centre to tool),
and scaled so that the source's arm reach becomes ``workspace_margin`` of the arm's reach::

    target(t) = centre + s · R_ws · H(t)ᵀ (wrist(t) − shoulder(t)),   s = margin · reach_arm / reach_source

The *centre* is the pivot of the first DOF that moves the tool sideways (the shoulder of a
yaw-pitch-pitch arm, not the base yaw, whose axis points at the tool). Each frame is one
:class:`~retarget.ik.point_ik.PointIK` solve with the joint limits as hard bounds, damped toward
the previous frame's pose; the first frame — and any frame where that start leaves the tool more
than 0.1 mm off (stuck against a limit) — tries a few elbow-bent starts and keeps the best.
"""

from __future__ import annotations

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import attached_point_positions, forward_kinematics, rest_pose
from mocap.motion import Motion
from mocap.skeleton import Skeleton
from retarget import metrics as mm
from retarget.ik.point_ik import PointIK
from retarget.motion_transfer.mapping import JointMapping
from retarget.motion_transfer.options import TransferResult
from retarget.motion_transfer.rest_alignment import rotation_between

__all__ = ["arm_workspace", "hand_targets", "track_end_effector"]


def arm_workspace(skeleton: Skeleton, joint: int, offset: np.ndarray) -> tuple[np.ndarray, float]:
    """``(centre (3,), reach)`` of the tool point ``offset`` on ``joint`` in the rest pose (metres)."""
    pos, rot = rest_pose(skeleton)
    tool = pos[joint] + rot[joint] @ np.asarray(offset, float)
    for j in skeleton.chain(joint):
        sl = skeleton.dof_slice(j)
        for i in range(sl.start, sl.stop):
            if not skeleton.dof_is_rotation[i]:
                continue
            axis = rot[j] @ skeleton.dof_axis[i]
            lever = tool - pos[j]
            n = np.linalg.norm(lever)
            if n > 1e-9 and abs(np.dot(axis, lever)) < 0.5 * n:
                return pos[j].copy(), float(n)
    raise SpecificationError(f"{skeleton.name!r}: no rotation DOF moves the end effector sideways")


def _heading(G_pelvis: np.ndarray) -> np.ndarray:
    """Yaw-only rotations ``(F, 3, 3)`` of the pelvis from its rest (about world Z)."""
    fwd = G_pelvis[:, :, 0]  # where the rest +X axis went
    yaw = np.arctan2(fwd[:, 1], fwd[:, 0])
    c, s = np.cos(yaw), np.sin(yaw)
    H = np.zeros((len(yaw), 3, 3))
    H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1], H[:, 2, 2] = c, -s, s, c, 1.0
    return H


def hand_targets(motion: Motion, labels: dict, side: str, centre: np.ndarray, reach: float,
                 arm_rest_direction: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """Tool targets ``(F, 3)`` for the source's wrist on ``side`` and the scale ``s`` (module docstring)."""
    src = motion.skeleton
    need = [f"shoulder_{side}", f"elbow_{side}", f"wrist_{side}", "pelvis"]
    missing = [k for k in need if k not in labels]
    if missing:
        raise SpecificationError(f"source skeleton {src.name!r} has no {', '.join(missing)} "
                                 "(needed to track a hand); give a mapping file with source_labels")
    sh, el, wr, pe = (src.joint_index(labels[k]) for k in need)
    fk = forward_kinematics(src, motion.q)
    pos0, rot0 = rest_pose(src)
    G_pelvis = fk[:, pe, :3, :3] @ rot0[pe].T
    rel = np.einsum("fba,fb->fa", _heading(G_pelvis), fk[:, wr, :3, 3] - fk[:, sh, :3, 3])
    reach_s = float(np.linalg.norm(pos0[el] - pos0[sh]) + np.linalg.norm(pos0[wr] - pos0[el]))
    R_ws = rotation_between(pos0[wr] - pos0[sh], arm_rest_direction)
    scale = margin * reach / max(reach_s, 1e-9)
    return centre + scale * rel @ R_ws.T, scale


def track_end_effector(motion: Motion, target: Skeleton, sites: tuple, mapping: JointMapping, options):
    """Retarget to an arm: its ``end_effector`` site (or last joint) follows the source's hand."""
    site = next((s for s in sites if s.name == "end_effector"), None)
    joint = target.joint_index(site.joint) if site is not None else target.n_joints - 1
    offset = np.zeros(3) if site is None else np.asarray(site.offset, float)
    centre, reach = arm_workspace(target, joint, offset)
    pos, rot = rest_pose(target)
    tool_rest = pos[joint] + rot[joint] @ offset
    label = options.effector_label
    side = label[-1] if label[-2:] in ("_l", "_r") else "r"
    goals, scale = hand_targets(motion, mapping.source_labels, side, centre, reach, tool_rest - centre,
                                options.workspace_margin)
    F = motion.n_frames
    ik = PointIK(target, [joint], [offset], w_ref=np.full(target.n_dofs, 1e-3), w_smooth=0.0,
                 method=options.ik_method)
    inf = np.full(1, np.inf)
    q = np.zeros((F, target.n_dofs))
    prev = _first_pose(target, ik, goals[0])
    for f in range(F):
        r = ik.solve(prev, targets=goals[f][None], w_target=np.array([1e6]), z_lower=-inf, z_upper=inf)
        qf = r.q
        if np.linalg.norm(ik.positions(qf)[0] - goals[f]) > 1e-4:
            # stuck against a limit on the way from the previous pose: start afresh, keep the better
            alt = _first_pose(target, ik, goals[f])
            if np.linalg.norm(ik.positions(alt)[0] - goals[f]) < np.linalg.norm(ik.positions(qf)[0] - goals[f]) - 1e-6:
                qf = alt
        q[f] = prev = qf
    out = Motion(target, q, motion.rate, {"source": motion.skeleton.name})
    tool = attached_point_positions(forward_kinematics(target, q), [joint], [offset])[:, 0]
    err = mm.end_effector_error(tool, goals)
    dist = np.linalg.norm(goals - centre, axis=1)
    reachable = dist <= reach * (1.0 - 1e-3)
    rot_mask = target.dof_is_rotation
    src_name = mapping.source_labels[f"wrist_{side}"]
    report = {
        "mode": "end_effector",
        "source": motion.skeleton.name,
        "target": target.name,
        "frames": F,
        "rate": motion.rate,
        "mapping": {src_name: site.name if site is not None else target.joint_names[joint]},
        "workspace": {"centre_m": centre.tolist(), "reach_m": reach, "scale": scale,
                      "margin": options.workspace_margin},
        "foot_skating_mm": None,
        "foot_skating_naive_mm": None,
        "floor_penetration_mm": 1e3 * mm.floor_penetration(tool[:, None]),
        "limit_violations": target.limit_violations(q),
        "end_effector_error_mm": mm.summary(err[reachable], 1e3)["mean"],
        "end_effector_error_median_mm": mm.summary(err[reachable], 1e3)["median"],
        "end_effector_error_max_mm": mm.summary(err[reachable], 1e3)["max"],
        "end_effector_error_all_max_mm": mm.summary(err, 1e3)["max"],
        "reachable_frames": int(reachable.sum()),
        "jitter": mm.mean_abs_acceleration(q, motion.rate, rot_mask),
        "jitter_source": mm.mean_abs_acceleration(motion.q, motion.rate, motion.skeleton.dof_is_rotation),
    }
    return TransferResult(out, report, np.zeros((F, 0), bool), (), out)


def _first_pose(target: Skeleton, ik: PointIK, goal: np.ndarray) -> np.ndarray:
    """The best of a few starts with the elbow-like joints bent (a straight arm is singular)."""
    inf = np.full(1, np.inf)
    best: np.ndarray | None = None
    best_err = np.inf
    rot = np.flatnonzero(target.dof_is_rotation)
    for bend in (0.6, -0.6, 1.2, -1.2):
        q0 = np.clip(np.where(np.isin(np.arange(target.n_dofs), rot[1:]), bend, 0.0), target.lower, target.upper)
        r = ik.solve(q0, targets=goal[None], w_target=np.array([1e6]), z_lower=-inf, z_upper=inf)
        err = float(np.linalg.norm(ik.positions(r.q)[0] - goal))
        if err < best_err - 1e-9:
            best, best_err = r.q, err
    assert best is not None, "no start of the arm IK reached a finite error"
    return best
