"""Foot points: which points of a skeleton's feet touch the floor when it stands.

**Contact points** (:func:`foot_points`) are points on the soles, per side: the ``heel``, the ``ball``
and the ``toe`` tip. A rig's sites are used where they exist (``heel_sole_l``, ``l_toe_sole``,
``Left_toe_tip`` …); otherwise the ankle joint gives the heel and the toe joint (or the ankle's end
site) the ball, and the toe's end site gives the tip. Where the foot has a toe joint the ball rides on
the toes, whatever segment a rig's ball site is on: while the heel rises the toes lie flat and the foot
turns about their joint, so the toes' point under the joint stays where it stands, while the foot's
point there rolls forward (a hold on it would flatten the toes at push-off). Every point is then
*dropped* onto the sole plane of a standing pose, so that all of them touch the floor when the foot
stands flat. The sole plane is the floor (z = 0) when the rest pose stands on it — its lowest foot joint
a little above z = 0, as in the built-in rigs — and otherwise the height of the lowest foot joint (a BVH
skeleton drawn around its root). Without a standing pose to find the soles in (``drop=False``) the joint
centres are used as they are (``on_sole=False``) and their contact heights come from the data
(:mod:`retarget.motion_transfer.contact_plan`).

For skeletons without sole points (a BVH file, a retargeted character) :func:`foot_joints` finds the
joints of each foot by name. When the points touch the floor is :mod:`retarget.contacts`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap.arrays import vector3
from mocap.kinematics import rest_pose
from mocap.skeleton import Skeleton

__all__ = ["ROLES", "ContactPoint", "foot_joints", "foot_points", "is_standing", "leg_length"]

#: The sole points of a foot, heel to toe tip.
ROLES = ("heel", "ball", "toe")


@dataclass(frozen=True)
class ContactPoint:
    """A sole point: ``offset`` (metres) in the frame of ``joint``; ``side`` ``l``/``r``; ``role`` in
    ``heel``, ``ball``, ``toe``; ``source`` says whether it is a rig site or derived from joints;
    ``on_sole`` whether it was placed on the sole plane (False: a joint centre, at some height above
    the floor when the foot stands)."""

    name: str
    joint: int
    offset: tuple[float, float, float]
    side: str
    role: str
    source: str = "site"
    on_sole: bool = True


def leg_length(skeleton: Skeleton, labels: dict, positions: np.ndarray | None = None) -> float:
    """Mean hip→knee→ankle length of the two legs (metres; rest pose unless ``positions (J, 3)``);
    0 without legs."""
    p = rest_pose(skeleton)[0] if positions is None else positions
    out = []
    for s in "lr":
        keys = [f"hip_{s}", f"knee_{s}", f"ankle_{s}"]
        if all(k in labels for k in keys):
            idx = [skeleton.joint_index(labels[k]) for k in keys]
            out.append(float(np.linalg.norm(p[idx[1]] - p[idx[0]]) + np.linalg.norm(p[idx[2]] - p[idx[1]])))
    return float(np.mean(out)) if out else 0.0


def _site_role(name: str) -> str | None:
    low = name.lower()
    if "heel" in low:
        return "heel"
    if "ball" in low or ("toe" in low and "sole" in low):
        return "ball"
    if "toe" in low and ("tip" in low or "end" in low):
        return "toe"
    return None


def is_standing(skeleton: Skeleton, labels: dict, positions: np.ndarray) -> bool:
    """Whether joint positions ``(J, 3)`` show the figure upright on its feet (Z up): head or chest
    above the pelvis, ankles well below the hips, and feet roughly level."""
    if not all(k in labels for k in ("pelvis", "ankle_l", "ankle_r", "hip_l", "hip_r")):
        return False
    p = {k: positions[skeleton.joint_index(v)] for k, v in labels.items()}
    leg = leg_length(skeleton, labels, positions)
    if leg <= 0:
        return False
    top = next((p[k] for k in ("head", "neck", "chest") if k in p), None)
    if top is None or top[2] - p["pelvis"][2] < 0.3 * leg:
        return False
    for s in "lr":
        if p[f"hip_{s}"][2] - p[f"ankle_{s}"][2] < 0.8 * leg:
            return False
        if f"toe_{s}" in p:
            d = p[f"toe_{s}"] - p[f"ankle_{s}"]
            if abs(d[2]) > 0.9 * np.linalg.norm(d) + 1e-9:
                return False
    return True


def foot_points(skeleton: Skeleton, labels: dict, sites: Sequence = (), *,
                pose: tuple[np.ndarray, np.ndarray] | None = None, on_floor: bool | None = None,
                drop: bool = True) -> tuple[ContactPoint, ...]:
    """Heel, ball and toe-tip points of both feet (module docstring).

    Parameters
    ----------
    sites : the rig's sites (those on a foot whose names say heel, ball, toe sole or toe tip are used)
    pose : ``(positions (J, 3), rotations (J, 3, 3))`` of a standing pose (default: the rest pose)
        in which the points are dropped onto the sole plane
    on_floor : whether that pose stands on z = 0 (default: it is the rest pose and its lowest foot
        joint is within 8 % of the leg length above z = 0)
    drop : False keeps joint-derived points at the joint centres (no standing pose to find the soles
        in); sites are used as they are
    """
    pos, rot = rest_pose(skeleton) if pose is None else pose
    foot_joints: dict[str, set[int]] = {}
    for s in "lr":
        if f"ankle_{s}" in labels:
            foot_joints[s] = set(skeleton.subtree(labels[f"ankle_{s}"]))
    found: dict[tuple[str, str], ContactPoint] = {}
    for site in sites:
        role = _site_role(site.name)
        j = skeleton.joint_index(site.joint)
        side = next((s for s, js in foot_joints.items() if j in js), None)
        if role is None or side is None or (side, role) in found:
            continue
        found[(side, role)] = ContactPoint(site.name, j, vector3(site.offset), side, role)
    if on_floor is None:
        on_floor = pose is None
    sole = _sole_height(skeleton, labels, pos, rot, found, foot_joints, on_floor)
    out: list[ContactPoint] = []
    for side in foot_joints:
        ankle = skeleton.joint_index(labels[f"ankle_{side}"])
        toe = skeleton.joint_index(labels[f"toe_{side}"]) if f"toe_{side}" in labels else None
        tip = None
        if toe is not None:
            leaves = [k for k in skeleton.subtree(toe) if k != toe and not skeleton.children(k)]
            tip = max(leaves, key=lambda k: np.linalg.norm(pos[k] - pos[toe])) if leaves else None
        derived = {"heel": (ankle, ankle), "ball": (toe, toe if toe is not None else ankle), "toe": (tip, toe)}
        for role in ROLES:
            point = found.get((side, role))
            if point is None:
                at, carrier = derived[role]
                if at is None or carrier is None:
                    continue
                name = f"{skeleton.joint_names[at]}_{role}"
                point = ContactPoint(name, carrier, tuple(rot[carrier].T @ (pos[at] - pos[carrier])), side, role,
                                     "joints")
            elif role == "ball" and toe is not None and point.joint not in skeleton.subtree(toe):
                # the ball rides on the toes: while the heel rises the toes lie flat and the foot turns
                # about their joint, so a point of the toe segment under it stays on the floor; a point
                # of the foot segment there rolls forward off it
                world = pos[point.joint] + rot[point.joint] @ np.asarray(point.offset)
                point = ContactPoint(point.name, toe, tuple(rot[toe].T @ (world - pos[toe])), side, role,
                                     point.source)
            if not drop:
                out.append(ContactPoint(point.name, point.joint, point.offset, side, role, point.source,
                                        point.source == "site"))
                continue
            # onto the sole plane of the standing pose
            world = pos[point.joint] + rot[point.joint] @ np.asarray(point.offset)
            world[2] = sole
            offset = rot[point.joint].T @ (world - pos[point.joint])
            out.append(ContactPoint(point.name, point.joint, vector3(offset), side, role,
                                    point.source))
    return tuple(out)


def _sole_height(skeleton: Skeleton, labels: dict, pos: np.ndarray, rot: np.ndarray, found: dict,
                 foot_joints: dict, on_floor: bool) -> float:
    heel_ball = [p for (s, r), p in found.items() if r in ("heel", "ball")]
    if heel_ball:
        return float(np.mean([(pos[p.joint] + rot[p.joint] @ np.asarray(p.offset))[2] for p in heel_ball]))
    joints = sorted(set().union(*foot_joints.values())) if foot_joints else []
    if not joints:
        return 0.0
    lowest = float(pos[joints, 2].min())
    size = max(leg_length(skeleton, labels, pos), 1e-6)
    return 0.0 if on_floor and -0.01 * size <= lowest <= 0.08 * size else lowest


_FOOT_PARTS = {"foot", "ankle", "toe", "toes", "toebase", "heel", "ball"}


def _name_tokens(name: str) -> list[str]:
    name = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", name)
    name = re.sub(r"([A-Z])([A-Z][a-z])", r"\1 \2", name)
    return [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]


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
