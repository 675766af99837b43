"""A motion: a skeleton posed over time, ``q (F, D)`` at a frame rate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.errors import SpecificationError
from mocap.interpolation import resample_q
from mocap.kinematics import forward_kinematics
from mocap.skeleton import Skeleton

__all__ = ["Motion"]


@dataclass(frozen=True, eq=False)
class Motion:
    """Poses of ``skeleton`` over frames.

    Attributes
    ----------
    skeleton : Skeleton
    q : ndarray (F, D); radians and metres
    rate : float, frames per second
    meta : dict, e.g. ``source_units``/``source_up`` of the file it was read from
    """

    skeleton: Skeleton
    q: np.ndarray
    rate: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        q = np.array(self.q, dtype=float, copy=True)
        if q.ndim == 1:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != self.skeleton.n_dofs:
            raise SpecificationError(f"q must have shape (F, {self.skeleton.n_dofs}), got {q.shape}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise SpecificationError(f"rate must be positive, got {self.rate}")
        q.flags.writeable = False
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "rate", float(self.rate))

    @property
    def n_frames(self) -> int:
        return int(self.q.shape[0])

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.rate

    @property
    def duration(self) -> float:
        return (self.n_frames - 1) / self.rate

    def world_transforms(self) -> np.ndarray:
        """``world_T_joint (F, J, 4, 4)``."""
        return forward_kinematics(self.skeleton, self.q)

    def joint_positions(self) -> np.ndarray:
        """``(F, J, 3)`` metres."""
        return self.world_transforms()[..., :3, 3]

    def frames(self, sl: slice) -> Motion:
        return Motion(self.skeleton, self.q[sl], self.rate, dict(self.meta))

    def with_q(self, q: np.ndarray) -> Motion:
        return Motion(self.skeleton, q, self.rate, dict(self.meta))

    def resampled(self, rate: float) -> Motion:
        """Resample to ``rate`` Hz: rotations by slerp per joint, translations linearly."""
        if rate <= 0:
            raise SpecificationError(f"rate must be positive, got {rate}")
        n = int(np.floor(self.duration * rate + 1e-9)) + 1
        t_new = np.arange(n) / rate
        return Motion(self.skeleton, resample_q(self.skeleton, self.q, self.times, t_new), rate, dict(self.meta))
