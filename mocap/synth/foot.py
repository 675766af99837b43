"""Foot geometry of a subject: the sole, the pivots a foot rolls about, and its pose in the world.

A foot pose is the world position of the ankle joint and the world orientation of the ankle frame,
written as a yaw about Z and a *pitch* about the foot's lateral axis (positive = toes up, the sense of
``ankle_*_dorsi``). Pitch 0 is *flat*: heel and ball sole sites at the same height. A planted foot is
flat with its soles at z = 0; it rolls about the heel sole site at heel strike (heel rocker) and about
the toe joint with the toes flat on the floor at push-off (forefoot rocker).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mocap.errors import SpecificationError
from mocap.kinematics import rest_transforms
from mocap.rotations import matrix_from_axis_angle
from mocap.synth.subject import Subject

__all__ = ["Foot", "feet_of", "rotation_from_yaw_pitch"]

_Z = np.array([0.0, 0.0, 1.0])
_MINUS_Y = np.array([0.0, -1.0, 0.0])


def rotation_from_yaw_pitch(yaw: npt.ArrayLike, pitch: npt.ArrayLike) -> np.ndarray:
    """``Rz(yaw) @ R(−Y, pitch)``, ``(...) -> (..., 3, 3)``: pitch > 0 lifts the +X end."""
    return matrix_from_axis_angle(_Z, yaw) @ matrix_from_axis_angle(_MINUS_Y, pitch)


@dataclass(frozen=True, eq=False)
class Foot:
    """One leg of a subject with the ``human`` rig's naming (``hip_l``, ``knee_l``, ``ankle_l``, ``toe_l``).

    All vectors are metres; ``heel``, ``ball`` and ``toe_joint`` in the ankle frame, ``toe_tip`` in
    the toe frame.
    """

    side: str
    hip: int
    knee: int
    ankle: int
    toe: int
    leg_dofs: np.ndarray  # (6,) DOF indices of hip, knee and ankle, solved by IK
    toe_dof: int
    heel: np.ndarray
    ball: np.ndarray
    toe_joint: np.ndarray
    toe_tip: np.ndarray
    toe_axis: np.ndarray  # (3,) toe DOF axis in the toe frame
    toe_rest: np.ndarray  # (3, 3) rest rotation of the toe joint
    R0: np.ndarray  # (3, 3) world orientation of the ankle frame in the zero pose
    pitch_flat: float  # pitch of the ankle frame that makes the sole level
    toe_flat: float  # toe angle that puts the toe tip on the sole plane (0 for the human rig)
    reach: float  # thigh + shank length
    foot_points: np.ndarray  # (P, 3) ankle-frame points (sole sites, foot markers) kept above the floor
    toe_points: np.ndarray  # (Q, 3) toe-frame points (toe tip, toe markers)

    @property
    def position_columns(self) -> np.ndarray:
        """``(6,)`` bool over :attr:`leg_dofs`: the DOFs that place the ankle (hip flexion, hip abduction, knee)."""
        cols = np.zeros(len(self.leg_dofs), dtype=bool)
        cols[[0, 1, 3]] = True
        return cols

    @property
    def sign(self) -> float:
        """+1 for the left foot (+Y), −1 for the right."""
        return 1.0 if self.side == "l" else -1.0

    def rotation(self, yaw: npt.ArrayLike, pitch: npt.ArrayLike) -> np.ndarray:
        """World orientation ``(..., 3, 3)`` of the ankle frame for a foot yaw and pitch (radians)."""
        return rotation_from_yaw_pitch(yaw, np.asarray(pitch) + self.pitch_flat) @ self.R0

    def ankle_from_pivot(self, pivot_world: np.ndarray, pivot_local: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Ankle position ``(..., 3)`` that puts ``pivot_local`` (ankle frame) at ``pivot_world``."""
        return pivot_world - np.einsum("...ab,b->...a", R, pivot_local)

    def toe_rotation(self, R: np.ndarray, toe_angle: npt.ArrayLike) -> np.ndarray:
        return R @ self.toe_rest @ matrix_from_axis_angle(self.toe_axis, toe_angle)

    def lowest(self, ankle: np.ndarray, R: np.ndarray, toe_angle: np.ndarray) -> np.ndarray:
        """``(...)`` lowest world z of the foot's sites and markers for the given poses."""
        z1 = (np.einsum("...ab,pb->...pa", R, self.foot_points) + ankle[..., None, :])[..., 2]
        toe_origin = ankle + np.einsum("...ab,b->...a", R, self.toe_joint)
        Rt = self.toe_rotation(R, toe_angle)
        z2 = (np.einsum("...ab,pb->...pa", Rt, self.toe_points) + toe_origin[..., None, :])[..., 2]
        return np.minimum(z1.min(axis=-1), z2.min(axis=-1))

    def flat_ankle_height(self) -> float:
        """Height of the ankle joint above the floor when the foot is planted flat."""
        R = self.rotation(0.0, 0.0)
        return float(-(R @ self.heel)[2])


def _site(subject: Subject, name: str):
    for s in subject.sites:
        if s.name == name:
            return s
    raise SpecificationError(
        f"subject {subject.skeleton.name!r} has no site {name!r}, which the synthetic motions need; "
        f"sites: {', '.join(s.name for s in subject.sites) or 'none'}")


def feet_of(subject: Subject) -> tuple[Foot, Foot]:
    """The left and right :class:`Foot` of a subject with the ``human`` rig's joint and site names."""
    sk = subject.skeleton
    T0 = rest_transforms(sk)
    out = []
    for side in ("l", "r"):
        hip, knee, ankle, toe = (sk.joint_index(f"{n}_{side}") for n in ("hip", "knee", "ankle", "toe"))
        for j, parent in ((knee, hip), (ankle, knee), (toe, ankle)):
            if sk.parents[j] != parent:
                raise SpecificationError(f"{sk.joint_names[j]!r} must be a child of {sk.joint_names[parent]!r}")
        dofs = np.concatenate([np.flatnonzero(sk.dof_joint == j) for j in (hip, knee, ankle)])
        if len(dofs) != 6 or not np.all(sk.dof_is_rotation[dofs]):
            raise SpecificationError(f"leg {side!r}: hip, knee and ankle must have 6 rotation DOFs together, "
                                     f"found {len(dofs)}")
        toe_dofs = np.flatnonzero(sk.dof_joint == toe)
        if len(toe_dofs) != 1:
            raise SpecificationError(f"toe_{side} must have exactly one DOF, found {len(toe_dofs)}")
        heel_s, ball_s, tip_s = (_site(subject, f"{n}_{side}") for n in ("heel_sole", "ball_sole", "toe_tip"))
        for s, j in ((heel_s, ankle), (ball_s, ankle), (tip_s, toe)):
            if sk.joint_index(s.joint) != j:
                raise SpecificationError(f"site {s.name!r} must ride on {sk.joint_names[j]!r}, not {s.joint!r}")
        heel, ball, tip = (np.asarray(s.offset, float) for s in (heel_s, ball_s, tip_s))
        R0 = T0[ankle, :3, :3]
        d = R0 @ (ball - heel)
        pitch_flat = float(np.arctan2(-d[2], np.hypot(d[0], d[1])))
        mk = subject.markers
        foot_pts = np.vstack([heel, ball, mk.offsets[mk.joints == ankle]])
        toe_pts = np.vstack([tip[None], mk.offsets[mk.joints == toe]])
        axis = sk.dof_axis[toe_dofs[0]]
        rest = sk.rest_rotations[toe]
        toe_joint = sk.offsets[toe].copy()
        foot = Foot(side, hip, knee, ankle, toe, dofs, int(toe_dofs[0]), heel, ball, toe_joint, tip, axis, rest,
                    R0, pitch_flat, 0.0, float(np.linalg.norm(sk.offsets[knee]) + np.linalg.norm(sk.offsets[ankle])),
                    foot_pts, toe_pts)
        out.append(_with_toe_flat(foot, float(sk.lower[toe_dofs[0]]), float(sk.upper[toe_dofs[0]])))
    return out[0], out[1]


def _with_toe_flat(foot: Foot, lower: float, upper: float) -> Foot:
    """Raise the toes (if needed) so that the toe tip is not below the sole plane of a flat foot."""
    R = foot.rotation(0.0, 0.0)
    h = foot.flat_ankle_height()
    ankle = np.array([0.0, 0.0, h])

    def tip_z(a: float) -> float:
        Rt = foot.toe_rotation(R, a)
        return float((ankle + R @ foot.toe_joint + Rt @ foot.toe_tip)[2])

    if tip_z(0.0) >= -1e-9:
        return foot
    candidates = np.linspace(max(lower, -0.6), min(upper, 0.6), 241)
    z = np.array([tip_z(a) for a in candidates])
    ok = candidates[z >= 0.0]
    if ok.size == 0:
        return foot
    best = float(ok[np.argmin(np.abs(ok))])
    return Foot(**{**foot.__dict__, "toe_flat": best})
