"""Foot contacts: which points of a skeleton touch the floor, and when.

**Contact points** (:func:`foot_points`) are points on the soles, per side: the ``heel``, the ``ball``
and the ``toe`` tip. A rig's sites are used where they exist (``heel_sole_l``, ``l_toe_sole``,
``Left_toe_tip`` …); otherwise the ankle joint gives the heel and the toe joint (or the ankle's end
site) the ball, and the toe's end site gives the tip. Where the foot has a toe joint the ball rides
on the toes, whatever segment a rig's ball site is on: while the heel rises the toes lie flat and the
foot turns about their joint, so the toes' point under the joint stays where it stands, while the
foot's point there rolls forward (a hold on it would flatten the toes at push-off). Every point is then *dropped* onto the sole
plane of a standing pose, so that all of them touch the floor when the foot stands flat. The sole
plane is the floor (z = 0) when the rest pose stands on it — its lowest foot joint a little above
z = 0, as in the built-in rigs — and otherwise the height of the lowest foot joint (a BVH skeleton
drawn around its root). Without a standing pose to find the soles in (``drop=False``) the joint
centres are used as they are (``on_sole=False``) and their contact heights come from the data
(:mod:`retarget.motion_transfer.contact_plan`).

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
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocap.arrays import vector3
from mocap.errors import SpecificationError
from mocap.kinematics import rest_pose
from mocap.motion import Motion
from mocap.skeleton import Skeleton

__all__ = [
    "REFERENCE_LEG_LENGTH",
    "ContactOptions",
    "ContactPoint",
    "contact_key_frames",
    "contact_phases",
    "contacts_per_foot",
    "detect_contacts",
    "detect_foot_contacts",
    "foot_joints",
    "foot_points",
    "is_standing",
    "leg_length",
    "point_speeds",
]

ROLES = ("heel", "ball", "toe")
#: Leg length (hip to ankle, metres) the default thresholds are given for.
REFERENCE_LEG_LENGTH = 0.85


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


# --- feet of any skeleton, and contacts per foot ---------------------------------------------------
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
