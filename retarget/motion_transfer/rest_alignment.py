"""Rest-pose alignment: a reference pose of the target whose mapped bones point like the source's rest.

Two skeletons rarely share a rest pose: T-pose against A-pose or arms down, a character facing −Y
after its Y-up file was turned Z up against a subject facing +X, bone frames with Y along the bone
against frames aligned with the world. Rotations can only be transferred once that difference is
taken out. :func:`align_rest_poses` poses the target, joint by joint from the root, so that

* each mapped joint's bone — the vector to the next mapped joint(s) down its chain — points the way
  the source's corresponding bone points in the source's rest pose. One bone: the smallest rotation
  that turns it; several (the pelvis to chest and hips, the chest to neck and clavicles): the first
  central bone exactly and the left−right line as close as possible, which also turns the whole
  figure to the source's facing direction and up axis;
* an ankle is only turned about the vertical (toe-out), so a foot that stands flat stays flat
  whatever the ankle height — for a target whose rest pose stands flat on the floor; a BVH
  skeleton's rest feet may point anywhere, and its ankle is aligned like the other joints;
* every other joint keeps its rest orientation relative to its parent.

The result, ``target_reference (J, 3, 3)``, is the target's world joint orientations in that common
reference pose. Transfer then applies each source joint's world rotation *from its rest*,
``G = world_R_source(t) · world_R_source_restᵀ``, to the reference:
``world_R_target(t) = G · target_reference`` (see :mod:`retarget.motion_transfer`).

:func:`chain_joints` finds the unmapped target joints that lie between two mapped ones (spine
segments, twist joints, ``LHipJoint``); their rotation is interpolated along the source's chain by
arc length (:func:`interpolate_chain_rotations`), so a 3-joint spine can drive a 1- or 5-joint one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mocap.kinematics import rest_pose
from mocap.rotations import matrix_from_axis_angle, rotation_vector_from_matrix
from mocap.skeleton import Skeleton
from retarget.foot_points import is_standing
from retarget.motion_transfer.mapping import JointMapping

__all__ = [
    "ChainJoint",
    "RestAlignment",
    "align_rest_poses",
    "chain_joints",
    "interpolate_chain_rotations",
    "positions_from_orientations",
    "rotation_between",
    "standing_frame",
]


class ChainJoint(NamedTuple):
    """An unmapped target joint inside a chain between two mapped joints.

    target : target joint index
    source_joints : (n,) source joints owning the bones of the corresponding source chain
    source_keys : (n,) arc-length position (0..1) of the middle of each of those bones
    position : arc-length position (0..1) of the middle of the target joint's own bone
    """

    target: int
    source_joints: np.ndarray
    source_keys: np.ndarray
    position: float


class RestAlignment(NamedTuple):
    """target_reference (J_t, 3, 3), source_rest (J_s, 3, 3): world orientations; facing (3, 3): the
    rotation that turns the target's rest figure to the source's facing and up; chains: ChainJoint list."""

    target_reference: np.ndarray
    source_rest: np.ndarray
    facing: np.ndarray
    chains: tuple[ChainJoint, ...]


def positions_from_orientations(skeleton: Skeleton, world_R: np.ndarray) -> np.ndarray:
    """Joint positions ``(J, 3)`` of the pose whose world orientations are ``world_R (J, 3, 3)``
    (translation DOFs at 0): ``p_j = p_parent + R_parent · offset_j``."""
    p = np.empty((skeleton.n_joints, 3))
    for j in range(skeleton.n_joints):
        k = int(skeleton.parents[j])
        p[j] = skeleton.offsets[j] if k < 0 else p[k] + world_R[k] @ skeleton.offsets[j]
    return p


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation ``R (3, 3)`` with ``R @ â = b̂`` (a half turn about a normal if opposite).

    Rodrigues' formula (:func:`mocap.rotations.matrix_from_axis_angle`), not scipy's ``Rotation``:
    ``scipy.spatial`` costs ~0.4 s to import, which the transfer itself then does not need (writing
    a BVH still does, for its Euler angles)."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        normal = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(normal) < 1e-6:
            normal = np.cross(a, [0.0, 1.0, 0.0])
        return matrix_from_axis_angle(normal / np.linalg.norm(normal), np.pi)
    return matrix_from_axis_angle(axis / s, np.arctan2(s, c))


def _frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray | None:
    x = primary / np.linalg.norm(primary)
    y = secondary - np.dot(secondary, x) * x
    if np.linalg.norm(y) < 1e-6 * np.linalg.norm(secondary) or np.linalg.norm(secondary) < 1e-12:
        return None
    y = y / np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def _downstream(skeleton: Skeleton, mapped: np.ndarray) -> dict[int, list[int]]:
    """For each mapped joint, the mapped joints whose nearest mapped proper ancestor it is."""
    out: dict[int, list[int]] = {int(j): [] for j in np.flatnonzero(mapped)}
    for k in np.flatnonzero(mapped):
        p = int(skeleton.parents[k])
        while p >= 0 and not mapped[p]:
            p = int(skeleton.parents[p])
        if p >= 0:
            out[p].append(int(k))
    return out


Pose = tuple[np.ndarray, np.ndarray]


def align_rest_poses(mapping: JointMapping, *, source_pose: Pose | None = None,
                     target_pose: Pose | None = None, level_feet: bool = True) -> RestAlignment:
    """The common reference pose (see the module docstring).

    ``source_pose``/``target_pose`` — ``(positions (J, 3), world rotations (J, 3, 3))`` — replace a
    skeleton's rest pose as the pose to align from, for a skeleton whose rest pose is not a pose
    (some BVH files draw every bone along one axis and turn them into place in every frame): a
    standing frame of its motion serves instead. ``level_feet`` (default) turns the ankles about the
    vertical only, for a target whose rest feet stand flat (a rig with sole sites standing on the
    floor); False aligns the ankle→toe bone like any other (a BVH skeleton's rest feet may point
    anywhere).
    """
    src, tgt = mapping.source, mapping.target
    ps, Rs = rest_pose(src) if source_pose is None else source_pose
    pt, Rt = rest_pose(tgt) if target_pose is None else target_pose
    t2s = {tgt.joint_index(t): src.joint_index(s) for s, t in mapping.pairs}
    mapped = np.zeros(tgt.n_joints, dtype=bool)
    mapped[list(t2s)] = True
    down = _downstream(tgt, mapped)
    side_of = {}
    for lab, name in mapping.target_labels.items():
        side_of[tgt.joint_index(name)] = lab[-1] if lab[-2:] in ("_l", "_r") else "c"
    ankles = {tgt.joint_index(mapping.target_labels[k]) for k in ("ankle_l", "ankle_r")
              if k in mapping.target_labels}
    up = _source_up(mapping, ps)

    W = np.empty((tgt.n_joints, 3, 3))
    facing = None
    for j in range(tgt.n_joints):
        p = int(tgt.parents[j])
        # the joint's orientation relative to its parent in the pose aligned from, on the parent
        # as aligned so far
        W_pre = (W[p] @ Rt[p].T @ Rt[j]) if p >= 0 else Rt[j]
        R_align = np.eye(3)
        kids = [k for k in down.get(j, []) if j in t2s and src.ancestors[t2s[k], t2s[j]]]
        if j in t2s and kids:
            # target bone vectors in the reference pose built so far, and the source's at rest
            v = [W_pre @ Rt[j].T @ (pt[k] - pt[j]) for k in kids]
            u = [ps[t2s[k]] - ps[t2s[j]] for k in kids]
            keep = [i for i in range(len(kids)) if np.linalg.norm(v[i]) > 1e-9 and np.linalg.norm(u[i]) > 1e-9]
            kids, v, u = [kids[i] for i in keep], [v[i] for i in keep], [u[i] for i in keep]
            if level_feet and j in ankles and kids and _level(v[0], up) and _level(u[0], up):
                vh, uh = v[0] - np.dot(v[0], up) * up, u[0] - np.dot(u[0], up) * up
                R_align = rotation_between(vh, uh)
            elif len(kids) == 1:
                R_align = rotation_between(v[0], u[0])
            elif kids:
                R_align = _align_many(kids, v, u, side_of)
        W[j] = R_align @ W_pre
        if facing is None and j in t2s:
            facing = R_align
    return RestAlignment(W, Rs, np.eye(3) if facing is None else facing,
                         tuple(chain_joints(mapping, source_positions=ps, target_positions=pt)))


def _level(v: np.ndarray, up: np.ndarray) -> bool:
    """Within 45° of the horizontal (a foot standing flat, whatever the ankle height)."""
    return abs(float(np.dot(v, up))) < np.sqrt(0.5) * float(np.linalg.norm(v))


def _align_many(kids: list[int], v: list[np.ndarray], u: list[np.ndarray], side_of: dict) -> np.ndarray:
    central = [i for i, k in enumerate(kids) if side_of.get(k, "c") == "c"]
    left = [i for i, k in enumerate(kids) if side_of.get(k) == "l"]
    right = [i for i, k in enumerate(kids) if side_of.get(k) == "r"]
    if central and left and right:
        c, a, b = central[0], left[0], right[0]
        Ft, Fs = _frame(v[c], v[a] - v[b]), _frame(u[c], u[a] - u[b])
        if Ft is not None and Fs is not None:
            return Fs @ Ft.T
    # Wahba's problem on the unit bone directions (Kabsch)
    V = np.array([x / np.linalg.norm(x) for x in v])
    U = np.array([x / np.linalg.norm(x) for x in u])
    H = V.T @ U
    Uh, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ Uh.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ Uh.T
    if np.linalg.matrix_rank(V, tol=1e-6) < 2:
        return rotation_between(v[0], u[0])
    return R


def _source_up(mapping: JointMapping, ps: np.ndarray) -> np.ndarray:
    labels = mapping.source_labels
    src = mapping.source
    if "pelvis" in labels:
        for top in ("head", "neck", "chest"):
            if top in labels:
                d = ps[src.joint_index(labels[top])] - ps[src.joint_index(labels["pelvis"])]
                if np.linalg.norm(d) > 1e-9:
                    return d / np.linalg.norm(d)
    return np.array([0.0, 0.0, 1.0])


def _path_keys(skeleton: Skeleton, positions: np.ndarray, path: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Owners (all but the last joint of ``path``) and arc-length midpoints of the path's bones."""
    seg = np.linalg.norm(np.diff(positions[path], axis=0), axis=1)
    total = seg.sum()
    if total < 1e-12:
        mids = (np.arange(len(seg)) + 0.5) / max(len(seg), 1)
    else:
        mids = (np.concatenate([[0.0], np.cumsum(seg)[:-1]]) + 0.5 * seg) / total
    return np.array(path[:-1], dtype=int), mids


def chain_joints(mapping: JointMapping, *, source_positions: np.ndarray | None = None,
                 target_positions: np.ndarray | None = None) -> list[ChainJoint]:
    """Unmapped target joints between a mapped ancestor and a mapped descendant (module docstring);
    arc lengths from the rest poses unless positions ``(J, 3)`` are given."""
    src, tgt = mapping.source, mapping.target
    t2s = {tgt.joint_index(t): src.joint_index(s) for s, t in mapping.pairs}
    mapped = np.zeros(tgt.n_joints, dtype=bool)
    mapped[list(t2s)] = True
    ps = rest_pose(src)[0] if source_positions is None else source_positions
    pt = rest_pose(tgt)[0] if target_positions is None else target_positions
    down = _downstream(tgt, mapped)
    out: list[ChainJoint] = []
    done: set[int] = set()
    for a, kids in down.items():
        # shallowest mapped descendant first, so a branching unmapped joint follows the main chain
        for b in sorted(kids, key=lambda k: (int(tgt.ancestors[k].sum()), k)):
            sa, sb = t2s[a], t2s[b]
            if not src.ancestors[sb, sa]:
                continue
            tpath = tgt.chain(b, start=a)
            if len(tpath) <= 2:
                continue
            owners, keys = _path_keys(src, ps, src.chain(sb, start=sa))
            towners, tmids = _path_keys(tgt, pt, tpath)
            for t, u in zip(towners[1:], tmids[1:]):
                if int(t) not in done:
                    done.add(int(t))
                    out.append(ChainJoint(int(t), owners, keys, float(u)))
    return out


def interpolate_chain_rotations(G: np.ndarray, chain: ChainJoint) -> np.ndarray:
    """World rotations from rest ``(F, 3, 3)`` for a chain joint, from the source's ``G (F, J_s, 3, 3)``.

    Piecewise slerp between the source chain's bones, keyed at their arc-length midpoints, constant
    beyond the first and last; sampled at the middle of the target joint's bone.
    """
    keys, owners, u = chain.source_keys, chain.source_joints, chain.position
    if len(owners) == 1 or u <= keys[0]:
        return G[:, owners[0]].copy()
    if u >= keys[-1]:
        return G[:, owners[-1]].copy()
    i = int(np.searchsorted(keys, u) - 1)
    w = (u - keys[i]) / max(keys[i + 1] - keys[i], 1e-12)
    Ra, Rb = G[:, owners[i]], G[:, owners[i + 1]]
    delta = rotation_vector_from_matrix(np.swapaxes(Ra, -1, -2) @ Rb)  # log(Raᵀ Rb), (F, 3)
    angle = np.linalg.norm(delta, axis=1)
    # no rotation between the bones: a zero axis with a zero angle is the identity
    return Ra @ matrix_from_axis_angle(delta / np.maximum(angle, 1e-300)[:, None], w * angle)


def standing_frame(skeleton: Skeleton, labels: dict, world_T: np.ndarray | None) -> tuple | None:
    """``(positions (J, 3), rotations (J, 3, 3))`` of the motion's most upright standing frame, or
    None when the rest pose stands (it is used then) or no frame does."""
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
