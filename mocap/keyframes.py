"""Keys of a motion (:class:`Keyframes`): poses at chosen frames, the interpolation between them, and
their tangents; reconstructed densely by :func:`mocap.interpolation.interpolate_q`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.arrays import frozen_array
from mocap.channels import (
    Channels,
    Tangents,
    channel_layout,
    channel_rates,
    channels_from_q,
    dof_rates,
)
from mocap.errors import FormatError, SpecificationError
from mocap.interpolation import check_interpolation, fit_span_tangents, interpolate_q
from mocap.motion import Motion
from mocap.rigs import rig_from_dict, rig_to_dict
from mocap.skeleton import Skeleton

__all__ = ["Keyframes"]


def _frozen_int(a: np.ndarray) -> np.ndarray:
    return frozen_array(np.reshape(a, -1), np.int64)


def _frozen_tangents(t: Tangents) -> Tangents:
    return Tangents(Channels(frozen_array(t.into.rot), frozen_array(t.into.trans)),
                    Channels(frozen_array(t.out.rot), frozen_array(t.out.trans)))


@dataclass(frozen=True, eq=False)
class Keyframes:
    """Keys of a motion: poses at chosen frames, and how to interpolate between them.

    Attributes
    ----------
    skeleton : Skeleton
    rate : float, frames per second of the original motion (frame ``f`` is at ``f / rate`` s)
    n_frames : int, length of the original motion
    frames : (K,) int, strictly increasing key frames from 0 to ``n_frames − 1``
    q : (K, D) poses at the key frames (radians, metres)
    interpolation : ``"slerp"`` or ``"cubic"``
    tangents : :class:`Tangents` ``(K, …)`` for cubic (None for slerp). With per-joint keys, a channel's
        tangents are read only at its joint's own key frames.
    joint_frames : None (pose keys: every joint is keyed at every frame of ``frames``) or, per joint,
        the subset of ``frames`` where it is keyed (each from 0 to ``n_frames − 1``)
    meta : dict
    """

    skeleton: Skeleton
    rate: float
    n_frames: int
    frames: np.ndarray
    q: np.ndarray
    interpolation: str = "slerp"
    tangents: Tangents | None = None
    joint_frames: tuple[np.ndarray, ...] | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_interpolation(self.interpolation)
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise SpecificationError(f"rate must be positive, got {self.rate}")
        frames = _frozen_int(self.frames)
        n = int(self.n_frames)
        if frames.size == 0 or frames[0] != 0 or frames[-1] != n - 1 or np.any(np.diff(frames) <= 0):
            raise SpecificationError(f"key frames must increase strictly from 0 to {n - 1}")
        q = frozen_array(self.q)
        D = self.skeleton.n_dofs
        if q.shape != (frames.size, D):
            raise SpecificationError(f"q must have shape ({frames.size}, {D}), got {q.shape}")
        tangents = self.tangents
        if self.interpolation == "cubic":
            if tangents is None:
                raise SpecificationError("cubic keyframes need tangents")
            lay = channel_layout(self.skeleton)
            want = ((frames.size, lay.n_rot, 4), (frames.size, lay.n_trans))
            for part in (tangents.into, tangents.out):
                if (np.shape(part.rot), np.shape(part.trans)) != want:
                    raise SpecificationError(f"tangents must have shapes {want}, got "
                                             f"{(np.shape(part.rot), np.shape(part.trans))}")
            tangents = _frozen_tangents(tangents)
        else:
            tangents = None
        jf = None
        if self.joint_frames is not None:
            if len(self.joint_frames) != self.skeleton.n_joints:
                raise SpecificationError(f"joint_frames needs {self.skeleton.n_joints} entries, "
                                         f"got {len(self.joint_frames)}")
            jf_list = []
            for j, f in enumerate(self.joint_frames):
                f = _frozen_int(f)
                if (f.size == 0 or f[0] != 0 or f[-1] != n - 1 or np.any(np.diff(f) <= 0)
                        or not np.all(np.isin(f, frames))):
                    raise SpecificationError(f"joint {self.skeleton.joint_names[j]!r}: its key frames must "
                                             "increase from 0 to the last frame, within the key frames")
                jf_list.append(f)
            jf = tuple(jf_list)
        object.__setattr__(self, "rate", float(self.rate))
        object.__setattr__(self, "n_frames", n)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "tangents", tangents)
        object.__setattr__(self, "joint_frames", jf)

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_motion(cls, motion, frames: np.ndarray, *, interpolation: str = "slerp",
                    joint_frames: tuple[np.ndarray, ...] | None = None, meta: dict | None = None) -> Keyframes:
        """Keys of ``motion`` (a :class:`mocap.motion.Motion`) at ``frames``.

        Cubic tangents are fitted span by span to the motion (:func:`fit_span_tangents`), per joint
        for per-joint keys; the first in-tangent and the last out-tangent are the motion's rates.
        """
        check_interpolation(interpolation)
        frames = np.asarray(frames, dtype=np.int64)
        tangents = None
        if interpolation == "cubic":
            lay = channel_layout(motion.skeleton)
            dense = channels_from_q(lay, motion.q)
            rates = channel_rates(lay, motion.q, dof_rates(motion.skeleton, motion.q, motion.times))
            t_in = [rates.rot[frames].copy(), rates.trans[frames].copy()]
            t_out = [rates.rot[frames].copy(), rates.trans[frames].copy()]
            groups = [(np.arange(lay.n_rot), np.arange(lay.n_trans), frames)]
            if joint_frames is not None:
                groups = [(np.array(lay.joint_rot[j], dtype=np.int64), np.flatnonzero(lay.trans_joint == j),
                           np.asarray(joint_frames[j], dtype=np.int64)) for j in range(motion.skeleton.n_joints)]
            for rot_c, trans_c, jf in groups:
                if jf.size < 2 or (rot_c.size == 0 and trans_c.size == 0):
                    continue
                out_a, in_b = fit_span_tangents(dense, rates, jf[:-1], jf[1:], motion.rate)
                ra = np.searchsorted(frames, jf[:-1])
                rb = np.searchsorted(frames, jf[1:])
                t_out[0][ra[:, None], rot_c[None, :]] = out_a.rot[:, rot_c]
                t_out[1][ra[:, None], trans_c[None, :]] = out_a.trans[:, trans_c]
                t_in[0][rb[:, None], rot_c[None, :]] = in_b.rot[:, rot_c]
                t_in[1][rb[:, None], trans_c[None, :]] = in_b.trans[:, trans_c]
            tangents = Tangents(Channels(*t_in), Channels(*t_out))
        return cls(motion.skeleton, motion.rate, motion.n_frames, frames, motion.q[frames], interpolation,
                   tangents, joint_frames, dict(motion.meta if meta is None else meta))

    # --- queries ------------------------------------------------------------------------------
    @property
    def n_keys(self) -> int:
        """Number of key frames (pose keys; with per-joint keys, frames where any joint has one)."""
        return int(self.frames.size)

    @property
    def times(self) -> np.ndarray:
        return self.frames / self.rate

    def joint_key_frames(self, joint: int) -> np.ndarray:
        """The frames at which ``joint`` is keyed."""
        return self.frames if self.joint_frames is None else self.joint_frames[joint]

    def n_joint_keys(self) -> int:
        """Keys summed over the joints that have DOFs (what a per-channel curve editor shows)."""
        return int(sum(self.joint_key_frames(j).size for j in range(self.skeleton.n_joints)
                       if self.skeleton.joint_dofs[j]))

    def _rows_tangents(self, rows: np.ndarray) -> Tangents | None:
        if self.tangents is None:
            return None
        return Tangents(self.tangents.into.take(rows), self.tangents.out.take(rows))

    def reconstruct(self, frames: np.ndarray | None = None) -> np.ndarray:
        """The interpolated motion ``q (N, D)`` at ``frames`` (default: every original frame)."""
        f = np.arange(self.n_frames) if frames is None else np.asarray(frames)
        t = f / self.rate
        if self.joint_frames is None:
            return interpolate_q(self.skeleton, self.times, self.q, t, method=self.interpolation,
                                 tangents=self.tangents)
        out = np.zeros((t.size, self.skeleton.n_dofs))
        groups: dict[bytes, list[int]] = {}
        for j in range(self.skeleton.n_joints):
            groups.setdefault(self.joint_frames[j].tobytes(), []).append(j)
        for js in groups.values():
            rows = np.searchsorted(self.frames, self.joint_frames[js[0]])
            full = interpolate_q(self.skeleton, self.frames[rows] / self.rate, self.q[rows], t,
                                 method=self.interpolation, tangents=self._rows_tangents(rows))
            cols = np.isin(self.skeleton.dof_joint, js)
            out[:, cols] = full[:, cols]
        return out

    def to_motion(self):
        """The reconstruction as a :class:`mocap.motion.Motion` at the original rate."""
        return Motion(self.skeleton, self.reconstruct(), self.rate, dict(self.meta))

    # --- JSON structure ---------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-ready description: skeleton included, metres, Z up, radians, seconds."""
        out = {
            "format": "mocap-keyframes",
            "version": 1,
            "units": "m",
            "up": "Z",
            "angles": "radians",
            "quaternions": "x y z w",
            "rate": self.rate,
            "n_frames": self.n_frames,
            "interpolation": self.interpolation,
            "dof_names": list(self.skeleton.dof_names),
            "frames": [int(f) for f in self.frames],
            "q": self.q.tolist(),
        }
        if self.tangents is not None:
            out["tangents"] = {
                "note": "glTF CUBICSPLINE tangents per key and channel, per second: rotation channels as "
                        "quaternion derivatives (free joints first-class, other rotation DOFs one channel "
                        "each, in DOF order), translation DOFs in m/s",
                "in_rot": self.tangents.into.rot.tolist(), "in_trans": self.tangents.into.trans.tolist(),
                "out_rot": self.tangents.out.rot.tolist(), "out_trans": self.tangents.out.trans.tolist(),
            }
        if self.joint_frames is not None:
            out["joint_frames"] = {self.skeleton.joint_names[j]: [int(x) for x in f]
                                   for j, f in enumerate(self.joint_frames)}
        out["skeleton"] = rig_to_dict(self.skeleton)
        meta = {k: v for k, v in self.meta.items() if isinstance(v, (str, int, float, bool))}
        if meta:
            out["meta"] = meta
        return out

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>") -> Keyframes:
        """Inverse of :meth:`to_dict`; a malformed structure raises :class:`mocap.errors.FormatError`."""

        if not isinstance(data, dict) or data.get("format") != "mocap-keyframes":
            raise FormatError(source, None, "not a keyframe file (no \"format\": \"mocap-keyframes\")")
        try:
            skeleton = rig_from_dict(data["skeleton"], source=source).skeleton
            if list(data["dof_names"]) != list(skeleton.dof_names):
                raise FormatError(source, "dof_names", "do not match the skeleton's DOFs")
            jf = None
            if "joint_frames" in data:
                jf = tuple(np.asarray(data["joint_frames"][n], dtype=np.int64) for n in skeleton.joint_names)
            tangents = None
            if "tangents" in data:
                tg = data["tangents"]
                lay = channel_layout(skeleton)
                K = len(data["frames"])

                def arr(key, shape):
                    return np.asarray(tg[key], dtype=float).reshape(shape)

                tangents = Tangents(
                    Channels(arr("in_rot", (K, lay.n_rot, 4)), arr("in_trans", (K, lay.n_trans))),
                    Channels(arr("out_rot", (K, lay.n_rot, 4)), arr("out_trans", (K, lay.n_trans))))
            return cls(skeleton, float(data["rate"]), int(data["n_frames"]), np.asarray(data["frames"]),
                       np.asarray(data["q"], dtype=float), str(data["interpolation"]), tangents, jf,
                       dict(data.get("meta", {})))
        except SpecificationError as exc:
            raise FormatError(source, None, str(exc)) from None
        except (KeyError, TypeError, ValueError) as exc:
            raise FormatError(source, None, f"malformed keyframe file ({type(exc).__name__}: {exc})") from None
