"""Marker trajectories (what a capture holds) and marker sets (how markers ride on a skeleton)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mocap.errors import SpecificationError
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.model_outputs import ModelOutputs
from mocap.skeleton import Skeleton

__all__ = ["MarkerSet", "MarkerSpec", "Trajectories", "unique_names"]


def unique_names(names: Sequence[str]) -> tuple[str, ...]:
    """Make duplicate labels distinguishable: the second ``RKNE`` becomes ``RKNE#2``, empty ones ``#7``.

    Real C3D files repeat labels (``RKNE`` twice in Vicon's MAC sample); the original labels stay in
    ``Trajectories.source_names``.
    """
    out: list[str] = []
    count: dict[str, int] = {}
    for i, raw in enumerate(names):
        nm = str(raw).strip() or f"#{i + 1}"
        count[nm] = count.get(nm, 0) + 1
        out.append(nm if count[nm] == 1 else f"{nm}#{count[nm]}")
    # a generated name may itself collide with a real label; resolve by appending the index
    seen: set[str] = set()
    final = []
    for i, nm in enumerate(out):
        if nm in seen:
            nm = f"{nm}@{i}"
        seen.add(nm)
        final.append(nm)
    return tuple(final)


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Marker trajectories in the internal frame.

    Attributes
    ----------
    names : tuple of str, length M, unique (see :func:`unique_names`)
    positions : ndarray (F, M, 3), metres, Z up; NaN where a marker is missing
    rate : float, frames per second
    source_units, source_up : str
        What the file used ("mm", "Y") before conversion; recorded for reports and round trips.
    source_names : tuple of str
        Labels exactly as in the file (may repeat).
    first_frame : int
        Frame number of the first sample in the source (C3D header, TRC ``Frame#``).
    meta : dict
        Anything else worth keeping (header values, analog data, processor type).
    model_outputs : ModelOutputs or None
        What the file holds besides markers (Plug-in Gait angles, forces, segment axes), with the
        same frames; ``None`` when there are none. Not counted in ``names``/``positions``.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    rate: float
    source_units: str = "m"
    source_up: str = "Z"
    source_names: tuple[str, ...] = ()
    first_frame: int = 1
    meta: dict = field(default_factory=dict)
    model_outputs: ModelOutputs | None = None

    def __post_init__(self) -> None:
        names = tuple(self.names)
        if len(set(names)) != len(names):
            raise SpecificationError("marker names must be unique (use unique_names)")
        pos = np.array(self.positions, dtype=float, copy=True)
        if pos.ndim != 3 or pos.shape[1:] != (len(names), 3):
            raise SpecificationError(f"positions must have shape (F, {len(names)}, 3), got {pos.shape}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise SpecificationError(f"rate must be positive, got {self.rate}")
        # a sample is missing as a whole: NaN in any coordinate makes the whole point NaN
        pos[np.isnan(pos).any(axis=-1)] = np.nan
        pos.flags.writeable = False
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "rate", float(self.rate))
        object.__setattr__(self, "source_names", tuple(self.source_names) or names)
        mo = self.model_outputs
        if mo is not None and mo.n_frames != pos.shape[0]:
            raise SpecificationError(f"model outputs have {mo.n_frames} frames, the markers {pos.shape[0]}")

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_markers(self) -> int:
        return len(self.names)

    @property
    def missing(self) -> np.ndarray:
        """``(F, M)`` bool, True where a sample is missing."""
        return np.isnan(self.positions[..., 0])

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.rate

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise SpecificationError(f"no marker {name!r}; markers: {', '.join(self.names)}") from None

    def select(self, names: Sequence[str]) -> Trajectories:
        idx = [self.index(n) for n in names]
        return Trajectories(tuple(names), self.positions[:, idx], self.rate, self.source_units,
                            self.source_up, tuple(self.source_names[i] for i in idx), self.first_frame,
                            dict(self.meta), self.model_outputs)

    def frames(self, sl: slice) -> Trajectories:
        mo = None if self.model_outputs is None else self.model_outputs.frames(sl)
        return Trajectories(self.names, self.positions[sl], self.rate, self.source_units, self.source_up,
                            self.source_names, self.first_frame, dict(self.meta), mo)


@dataclass(frozen=True)
class MarkerSpec:
    """One marker of a marker set: on which joint's segment it sits, where, and how much it counts."""

    name: str
    joint: str
    offset: tuple[float, float, float]  # metres, in the joint frame
    weight: float = 1.0

    def __post_init__(self) -> None:
        off = np.asarray(self.offset, dtype=float)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise SpecificationError(f"marker {self.name!r}: offset must be 3 finite numbers")
        if not (self.weight >= 0 and np.isfinite(self.weight)):
            raise SpecificationError(f"marker {self.name!r}: weight must be >= 0, got {self.weight}")
        object.__setattr__(self, "offset", tuple(float(v) for v in off))
        object.__setattr__(self, "weight", float(self.weight))


@dataclass(frozen=True, eq=False)
class MarkerSet:
    """Markers attached to the joints of a skeleton.

    ``joints (M,)`` are joint indices of ``skeleton``; ``offsets (M, 3)`` metres in those joint frames;
    ``weights (M,)``. Validated against the skeleton on construction.
    """

    skeleton: Skeleton
    markers: tuple[MarkerSpec, ...]
    names: tuple[str, ...] = field(init=False)
    joints: np.ndarray = field(init=False, repr=False)
    offsets: np.ndarray = field(init=False, repr=False)
    weights: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        markers = tuple(self.markers)
        names = tuple(m.name for m in markers)
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise SpecificationError(f"duplicate marker names: {', '.join(sorted(dup))}")
        unknown = [f"{m.name} -> {m.joint}" for m in markers if m.joint not in self.skeleton.joint_names]
        if unknown:
            raise SpecificationError(
                f"markers on joints that skeleton {self.skeleton.name!r} does not have: {', '.join(unknown)}"
            )
        joints = np.array([self.skeleton.joint_index(m.joint) for m in markers], dtype=np.int64)
        offsets = np.array([m.offset for m in markers], dtype=float).reshape(-1, 3)
        weights = np.array([m.weight for m in markers], dtype=float)
        for a in (joints, offsets, weights):
            a.flags.writeable = False
        object.__setattr__(self, "markers", markers)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "weights", weights)

    @property
    def n_markers(self) -> int:
        return len(self.markers)

    def with_offsets(self, offsets: np.ndarray) -> MarkerSet:
        offsets = np.asarray(offsets, dtype=float)
        return MarkerSet(self.skeleton, tuple(
            MarkerSpec(m.name, m.joint, tuple(o), m.weight) for m, o in zip(self.markers, offsets)))

    def on_skeleton(self, skeleton: Skeleton) -> MarkerSet:
        """The same markers on another skeleton with the same joint names (e.g. a scaled subject)."""
        return MarkerSet(skeleton, self.markers)

    def positions(self, q: np.ndarray) -> np.ndarray:
        """Model marker positions ``(F, M, 3)`` metres for poses ``q (F, D)``."""
        T = forward_kinematics(self.skeleton, np.atleast_2d(q))
        return attached_point_positions(T, self.joints, self.offsets)

    def to_trajectories(self, q: np.ndarray, rate: float) -> Trajectories:
        return Trajectories(self.names, self.positions(q), rate)
