"""The reference posture of a calibration trial: what the subject was asked to hold, used as a prior.

Markers alone leave some joint angles without a zero. A segment's markers can all sit a little off
their nominal places; rotating all of them about a joint and turning the joint back by the same angle
moves no marker, so no trial tells the two apart. With two markers on a hand, 2 cm of misplacement is
~14° of wrist or forearm rotation; the three spine joints between the pelvis and thorax markers can
share a bend any way they like. Every protocol settles this the same way: the subject stands in a
stated posture at a stated moment (Vicon's T- or A-pose at the start of the ROM, Plug-in Gait's "foot
flat" static, OpenSim's Scale setup fixing ``subtalar``, ``mtp`` and ``lumbar_extension`` at 0 for the
static pose), and the calibration takes those joint values as known there.

Here that is a soft prior on the frames where the posture is held (by default the still stretch the
trial starts with): ``½ Σ (qₐ − rₐ)² / σ²`` on the named DOFs, and ``½ Σ ((R d)·ẑ)² / σ²`` for
directions ``d`` in a joint's frame that are level in the posture (a flat foot's forward and sideways
directions: that fixes the foot's pitch and roll without stating ankle angles, which depend on how
the subject stands). Where the markers do determine a DOF they outweigh it (σ of a few degrees is
loose next to what 40 markers say); where they do not, it fixes the gauge. Each held frame is its own
row of the joint problem, so marker noise averages out of the zeros it fixes. The report states how
far the fitted frames sit from the stated posture, so a subject who did not hold it is seen.

Built-in rigs state theirs in their JSON (``calibration_postures``, degrees; ``calibration_posture``
names the default); the synthetic range-of-motion trial (:mod:`mocap.synth.rom`) starts in the
``human`` rig's ``relaxed`` posture and its T- and A-pose trials are its ``T`` and ``A``, as real
ones would be.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import forward_kinematics_full
from mocap.skeleton import Skeleton
from retarget.ik.symbolic import forward_kinematics_sx

__all__ = ["PostureTerms", "ReferencePosture", "choose_reference_frames", "level_residuals", "parse_frames",
           "posture_cost", "posture_cost_sx", "posture_report", "posture_terms", "rig_reference_posture",
           "still_start"]


@dataclass(frozen=True)
class ReferencePosture:
    """Joint values a subject holds at one moment of a calibration trial.

    Attributes
    ----------
    values : tuple of (str, float)
        ``(DOF name, value)`` pairs, radians (metres for a translation DOF).
    sigma : float
        σ of the prior (radians): how exactly a subject holds such a posture.
    frames : tuple of int or None
        The trial frames where it is held; ``None``: the steadiest, best-seen frames of the still
        stretch the trial starts with (:func:`choose_reference_frames`; several, so that marker noise
        averages out). Ignored for a static trial (its median posture).
    description : str
        What the subject was asked to do, for the report.
    level : tuple of (str, (3,) direction)
        ``(joint name, direction in that joint's frame)`` pairs that are horizontal in the posture:
        a foot flat on the floor has its sole's forward and sideways directions level (Plug-in Gait's
        "foot flat"), which fixes the foot's pitch and roll without stating the ankle's angles (they
        depend on how the subject stands). σ as above (radians of tilt).
    """

    values: tuple[tuple[str, float], ...]
    sigma: float = math.radians(3.0)
    frames: tuple[int, ...] | None = None
    description: str = ""
    level: tuple[tuple[str, tuple[float, ...]], ...] = ()  # each direction checked to be 3 numbers

    def __post_init__(self) -> None:
        if not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise SpecificationError(f"reference posture sigma must be positive, got {self.sigma}")
        if self.frames is not None and (len(self.frames) == 0 or min(self.frames) < 0):
            raise SpecificationError(f"reference posture frames must be indices >= 0, got {self.frames}")
        names = [n for n, _ in self.values]
        if len(set(names)) != len(names):
            raise SpecificationError(f"reference posture names a DOF twice: {names}")
        for joint, d in self.level:
            if len(d) != 3 or not np.isfinite(d).all() or np.linalg.norm(d) < 1e-9:
                raise SpecificationError(f"reference posture: level direction of {joint!r} must be a nonzero "
                                         f"3-vector, got {d}")

    @classmethod
    def from_degrees(cls, degrees: Mapping[str, float], *, sigma_deg: float = 3.0,
                     frames: tuple[int, ...] | None = None, description: str = "",
                     level: Mapping[str, Sequence[Sequence[float]]] | None = None) -> ReferencePosture:
        """From ``{DOF name: degrees}`` and ``{joint: [direction, …]}`` (how rig files and users write it)."""
        lv = tuple((str(j), tuple(float(c) for c in d)) for j, dirs in (level or {}).items() for d in dirs)
        return cls(tuple((str(k), math.radians(float(v))) for k, v in degrees.items()),
                   math.radians(sigma_deg), None if frames is None else tuple(int(f) for f in frames), description,
                   lv)

    @classmethod
    def from_dict(cls, data: Mapping, *, source: str = "reference posture") -> ReferencePosture:
        """From the ``calibration_posture`` section of a rig file: ``degrees``, ``level``, ``sigma_deg``,
        ``description``."""
        unknown = set(data) - {"degrees", "level", "sigma_deg", "description", "frames"}
        if unknown:
            raise SpecificationError(f"{source}: unknown key(s) {', '.join(sorted(unknown))} "
                                     "(known: degrees, level, sigma_deg, description, frames)")
        try:
            return cls.from_degrees(dict(data.get("degrees", {})), sigma_deg=float(data.get("sigma_deg", 3.0)),
                                    frames=data.get("frames"), description=str(data.get("description", "")),
                                    level=dict(data.get("level", {})))
        except (TypeError, ValueError) as exc:
            raise SpecificationError(f"{source}: malformed ({exc})") from None

    def to_dict(self) -> dict:
        """The inverse of :meth:`from_dict` (degrees)."""
        level: dict[str, list] = {}
        for j, d in self.level:
            level.setdefault(j, []).append(list(d))
        out = {"description": self.description, "sigma_deg": math.degrees(self.sigma),
               "degrees": {n: math.degrees(v) for n, v in self.values}, "level": level}
        if self.frames is not None:
            out["frames"] = list(self.frames)
        return out

    def level_arrays(self, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
        """``(joint indices (L,), unit directions (L, 3))`` of the level constraints on ``skeleton``."""
        unknown = [j for j, _ in self.level if j not in skeleton.joint_names]
        if unknown:
            raise SpecificationError(
                f"reference posture levels joint(s) the skeleton {skeleton.name!r} does not have: {', '.join(unknown)}")
        joints = np.array([skeleton.joint_index(j) for j, _ in self.level], dtype=int)
        dirs = np.array([d for _, d in self.level], dtype=float).reshape(-1, 3)
        return joints, dirs / np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-12)

    def indices(self, skeleton: Skeleton) -> tuple[np.ndarray, np.ndarray]:
        """``(DOF indices (A,), values (A,))`` on ``skeleton``; unknown names are an error naming them."""
        known = set(skeleton.dof_names)
        unknown = [n for n, _ in self.values if n not in known]
        if unknown:
            raise SpecificationError(
                f"reference posture names DOF(s) the skeleton {skeleton.name!r} does not have: "
                f"{', '.join(unknown)}; its DOFs: {', '.join(skeleton.dof_names[:12])} …")
        idx = np.array([skeleton.dof_names.index(n) for n, _ in self.values], dtype=int)
        return idx, np.array([v for _, v in self.values], dtype=float)


def rig_reference_posture(meta: Mapping, name: str | None = None, *, frames: Sequence[int] | None = None,
                          source: str = "rig") -> ReferencePosture | None:
    """The calibration posture ``name`` a rig states (``Rig.meta``; ``None``: its default), held at
    ``frames`` if given. ``None`` if the rig states no postures and no name was asked for; asking for
    one it does not state is an error listing those it does."""
    postures = (meta or {}).get("calibration_postures") or {}
    key = name if name is not None else (meta or {}).get("calibration_posture")
    if key is None:
        return None
    if key not in postures:
        raise SpecificationError(f"{source} states no calibration posture {key!r}; it states: "
                                 f"{', '.join(postures) or 'none'}")
    posture = ReferencePosture.from_dict(postures[key], source=f"{source}: calibration posture {key!r}")
    if frames is not None:
        posture = dataclasses.replace(posture, frames=tuple(int(f) for f in frames))
    return posture


def parse_frames(text: str) -> tuple[int, ...]:
    """``"0:30"`` (a half-open range) or ``"0,5,10"`` as frame indices; a clear error otherwise."""
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            frames = tuple(range(int(a or 0), int(b)))
        else:
            frames = tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise SpecificationError(f"frames must look like 0:30 or 0,5,10, got {text!r}") from None
    if not frames or min(frames) < 0:
        raise SpecificationError(f"frames must be indices >= 0, got {text!r}")
    return frames


def still_start(positions: np.ndarray, rate: float, *, usable: np.ndarray | None = None,
                seconds: float = 1.0, drift: float = 0.015) -> tuple[int, int]:
    """``(start, stop)`` frames of the still stretch the trial starts with (``stop`` exclusive).

    ``positions (F, M, 3)`` metres with NaN gaps; ``usable (F,)`` marks frames that may be chosen.
    The stretch runs from the first usable frame for at most ``seconds``, and ends where the markers
    have moved more than ``drift`` (mean over the markers seen in both frames) from where they were
    at its start: postural sway stays inside it, the first movement of the trial does not (a pose
    held later in the trial is not the stated posture, however still).
    """
    F = positions.shape[0]
    ok = np.ones(F, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    first = np.flatnonzero(ok & np.isfinite(positions[..., 0]).any(axis=1))
    if first.size == 0:
        raise SpecificationError("no frame of the trial can serve as the reference posture")
    f0 = int(first[0])
    stop = min(F, f0 + max(1, int(round(seconds * rate)) + 1))
    with np.errstate(invalid="ignore"):
        moved = np.linalg.norm(positions[f0:stop] - positions[f0], axis=-1)  # (n, M)
    mean_moved = np.array([np.nanmean(m) if np.isfinite(m).any() else 0.0 for m in moved])
    away = np.flatnonzero(mean_moved > drift)
    return f0, (f0 + int(away[0]) if away.size else stop)


def choose_reference_frames(positions: np.ndarray, rate: float, *, usable: np.ndarray | None = None,
                            seconds: float = 1.0, count: int = 30, drift: float = 0.015) -> np.ndarray:
    """Up to ``count`` frames of the still stretch the trial starts with (:func:`still_start`): among
    its frames with the fewest gaps, the steadiest (mean marker speed over neighbouring frames).
    Returns sorted frame indices."""
    F = positions.shape[0]
    f0, stop = still_start(positions, rate, usable=usable, seconds=seconds, drift=drift)
    ok = np.ones(F, dtype=bool) if usable is None else np.asarray(usable, dtype=bool)
    cand = np.flatnonzero(ok[f0:stop]) + f0
    gaps = np.isnan(positions[cand, :, 0]).sum(axis=1)
    cand = cand[gaps == gaps.min()]
    lo, hi = np.clip(cand - 1, 0, F - 1), np.clip(cand + 1, 0, F - 1)
    with np.errstate(invalid="ignore"):
        step = np.linalg.norm(positions[hi] - positions[lo], axis=-1)  # (C, M), NaN at gaps
    speed = np.array([np.nanmean(s) if np.isfinite(s).any() else np.inf for s in step])
    return np.sort(cand[np.argsort(speed, kind="stable")[:count]])


class PostureTerms(NamedTuple):
    """The reference-posture prior of a joint problem over ``K`` frames (see :func:`posture_terms`).

    w, target : (K, D) weights ``1/σ²`` and stated values of the DOF-value part (0 weight elsewhere)
    level_rows, level_joints : (L,) the frame row and joint of each level constraint
    level_dirs : (L, 3) unit directions in the joint frames that should be horizontal
    level_weight : ``1/σ²`` of the level part (radians of tilt)
    up : (3,) the world up axis of the trial
    """

    w: np.ndarray
    target: np.ndarray
    level_rows: np.ndarray
    level_joints: np.ndarray
    level_dirs: np.ndarray
    level_weight: float
    up: np.ndarray


def posture_terms(skeleton: Skeleton, posture: ReferencePosture, n_frames: int, rows: np.ndarray,
                  up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> PostureTerms:
    """The prior of ``posture`` at the given rows of a ``K = n_frames`` joint problem."""
    idx, val = posture.indices(skeleton)
    rows = np.asarray(rows, dtype=int)
    w = np.zeros((n_frames, skeleton.n_dofs))
    r = np.zeros((n_frames, skeleton.n_dofs))
    w[np.ix_(rows, idx)] = 1.0 / posture.sigma ** 2
    r[np.ix_(rows, idx)] = val
    lj, ld = posture.level_arrays(skeleton)
    L = lj.size
    return PostureTerms(w, r, np.repeat(rows, L), np.tile(lj, rows.size), np.tile(ld, (rows.size, 1)),
                        1.0 / posture.sigma ** 2, np.asarray(up, dtype=float))


def level_residuals(skeleton: Skeleton, terms: PostureTerms, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(tilts (L,), jacobian (L, D))``: the up-component of each level direction in the world.

    The derivative of a world direction ``d`` by a rotation DOF of an ancestor is ``ω × d`` (the
    moving-axis formula without the lever: a direction has no position); translations do not turn it.
    Lengths do not enter either, so any scaled copy of the skeleton gives the same.
    """
    L = terms.level_rows.size
    D = skeleton.n_dofs
    if L == 0:
        return np.zeros(0), np.zeros((0, D))
    fk = forward_kinematics_full(skeleton, q[terms.level_rows])  # one pose per constraint
    sel = np.arange(L)
    d = np.einsum("lab,lb->la", fk.world_T_joint[sel, terms.level_joints, :3, :3], terms.level_dirs)
    cols = np.cross(fk.dof_axis_world, d[:, None, :])  # (L, D, 3)
    moves = skeleton.ancestors[terms.level_joints][:, skeleton.dof_joint] & skeleton.dof_is_rotation[None]
    return d @ terms.up, (cols @ terms.up) * moves


def posture_cost(skeleton: Skeleton, terms: PostureTerms, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Cost, gradient ``(K, D)`` and Gauss–Newton Hessian ``(K, D, D)`` of the posture prior at ``q (K, D)``."""
    d = q - terms.target
    cost = 0.5 * float(np.sum(terms.w * d * d))
    g = terms.w * d
    H = terms.w[..., None] * np.eye(q.shape[1])
    if terms.level_rows.size:
        t, Jt = level_residuals(skeleton, terms, q)
        cost += 0.5 * terms.level_weight * float(t @ t)
        np.add.at(g, terms.level_rows, terms.level_weight * t[:, None] * Jt)
        np.add.at(H, terms.level_rows, terms.level_weight * Jt[:, :, None] * Jt[:, None, :])
    return cost, g, H


def posture_cost_sx(skeleton: Skeleton, terms: PostureTerms, Q):
    """The same cost as a CasADi expression of the poses ``Q (D, K)`` (for the IPOPT back end)."""
    dQ = Q - ca.DM(terms.target.T)
    f = 0.5 * ca.sum2(ca.sum1(ca.DM(terms.w.T) * dQ * dQ))
    for k in np.unique(terms.level_rows):
        rot = forward_kinematics_sx(skeleton, Q[:, int(k)])[0]
        for i in np.flatnonzero(terms.level_rows == k):
            tilt = ca.dot(ca.DM(terms.up), ca.mtimes(rot[int(terms.level_joints[i])], ca.DM(terms.level_dirs[i])))
            f += 0.5 * terms.level_weight * tilt ** 2
    return f


def posture_report(skeleton: Skeleton, posture: ReferencePosture, q_frames: np.ndarray, frames) -> dict:
    """What the report says: the frames, the stated and fitted values (degrees, mean over the frames)
    and the worst deviation of a frame from the stated posture."""
    idx, val = posture.indices(skeleton)
    fitted = np.atleast_2d(np.asarray(q_frames, dtype=float))[:, idx]  # (R, A)
    dev = np.degrees(np.abs(fitted - val)).max(axis=0)
    names = [skeleton.dof_names[i] for i in idx]
    worst = int(np.argmax(dev)) if dev.size else -1
    level = {}
    if posture.level:
        qf = np.atleast_2d(np.asarray(q_frames, dtype=float))
        rows = np.arange(qf.shape[0])
        terms = posture_terms(skeleton, posture, qf.shape[0], rows)
        tilt, _ = level_residuals(skeleton, terms, qf)
        tilt_deg = np.degrees(np.arcsin(np.clip(np.abs(tilt), 0.0, 1.0)))
        for i, (joint, d) in enumerate(posture.level):
            level[f"{joint} {list(d)}"] = float(tilt_deg[i::len(posture.level)].max())
    return {
        "description": posture.description,
        "frames": frames,
        "sigma_deg": math.degrees(posture.sigma),
        "stated_deg": {n: float(np.degrees(v)) for n, v in zip(names, val)},
        "fitted_deg": {n: float(np.degrees(v)) for n, v in zip(names, fitted.mean(axis=0))},
        "max_deviation_deg": float(dev.max()) if dev.size else 0.0,
        "max_deviation_dof": names[worst] if dev.size else None,
        "level_tilt_deg": level,
    }
