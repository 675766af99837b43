"""The parts of an OpenSim model that kinematics needs, as frozen dataclasses.

Every joint, whatever its OpenSim type, is stored as OpenSim's ``CustomJoint`` stores it: a spatial
transform of up to three rotations and three translations (:class:`TransformAxis`), each the value
of a function of one coordinate about (along) a fixed axis. The joint's transform from its parent
frame ``F`` to its child frame ``M`` is

    F_T_M(q) = Translate(Σₜ fₜ(q) · axisₜ) · R(axis₁, f₁(q)) · R(axis₂, f₂(q)) · R(axis₃, f₃(q))

(translation axes in ``F``; each rotation axis in the frame left by the rotations before it) and the
child body's pose is ``ground_T_parent · parent_T_F · F_T_M(q) · (child_T_M)⁻¹``. Units are
OpenSim's: metres and radians, in the model's own ground frame (Y up for OpenSim's models).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.osim.functions import PiecewisePolynomial

__all__ = [
    "COUPLED",
    "ROTATIONAL",
    "TRANSLATIONAL",
    "Coordinate",
    "CoordinateCoupler",
    "Joint",
    "Marker",
    "OsimModel",
    "TransformAxis",
]

ROTATIONAL, TRANSLATIONAL, COUPLED = "rotational", "translational", "coupled"


def _frozen(a, shape: tuple[int, ...] | None = None) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    if shape is not None and a.shape != shape:
        raise ValueError(f"expected shape {shape}, got {a.shape}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Coordinate:
    """A generalized coordinate (radians or metres).

    motion_type : ``"rotational"``, ``"translational"`` or ``"coupled"`` (OpenSim's rule: rotational
        if it drives a rotation axis of its joint, else translational; angles in ``.mot`` files are
        degrees only for rotational coordinates)
    range : (2,) lower, upper
    """

    name: str
    joint: str
    motion_type: str
    default: float
    range: np.ndarray
    clamped: bool
    locked: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "range", _frozen(self.range, (2,)))


@dataclass(frozen=True, eq=False)
class TransformAxis:
    """One axis of a spatial transform: ``function(coordinate)`` radians about, or metres along, ``axis``.

    coordinate : name of the coordinate the function takes, or None for a constant
    axis : (3,) unit vector
    """

    coordinate: str | None
    axis: np.ndarray
    function: PiecewisePolynomial
    is_rotation: bool

    def __post_init__(self) -> None:
        axis = np.array(self.axis, dtype=float).reshape(3)
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise ValueError("a transform axis must not be zero")
        object.__setattr__(self, "axis", _frozen(axis / norm))


@dataclass(frozen=True, eq=False)
class Joint:
    """A joint between two bodies, with its frames and spatial transform.

    parent_T_frame : (4, 4), the joint's parent frame ``F`` in the parent body
    child_T_frame : (4, 4), the joint's child frame ``M`` in the child body
    axes : rotations first (in order), then translations; constant-zero axes are left out
    coordinates : names of the coordinates the joint owns, in OpenSim's order
    """

    name: str
    kind: str
    parent: str
    child: str
    parent_T_frame: np.ndarray
    child_T_frame: np.ndarray
    axes: tuple[TransformAxis, ...]
    coordinates: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "parent_T_frame", _frozen(self.parent_T_frame, (4, 4)))
        object.__setattr__(self, "child_T_frame", _frozen(self.child_T_frame, (4, 4)))
        object.__setattr__(self, "axes", tuple(self.axes))
        object.__setattr__(self, "coordinates", tuple(self.coordinates))


@dataclass(frozen=True, eq=False)
class Marker:
    """A marker fixed on a body: ``location`` (3,) metres in the body's frame."""

    name: str
    body: str
    location: np.ndarray
    fixed: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "location", _frozen(self.location, (3,)))


@dataclass(frozen=True, eq=False)
class CoordinateCoupler:
    """OpenSim's ``CoordinateCouplerConstraint``: ``dependent = scale · function(independent)``."""

    name: str
    dependent: str
    independent: str
    function: PiecewisePolynomial
    scale: float = 1.0


@dataclass(frozen=True, eq=False)
class OsimModel:
    """An OpenSim model's kinematics.

    bodies : names, ``"ground"`` first
    joints : in topological order (a joint's parent body is ground or the child of an earlier joint)
    coordinates : in OpenSim's order (joint by joint, as the model lists its joints), which is the
        order of the ``q`` vectors of :mod:`mocap.osim.kinematics`
    """

    name: str
    bodies: tuple[str, ...]
    joints: tuple[Joint, ...]
    coordinates: tuple[Coordinate, ...]
    markers: tuple[Marker, ...]
    couplers: tuple[CoordinateCoupler, ...] = ()
    path: Path | None = None
    version: int = 40000
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("bodies", "joints", "coordinates", "markers", "couplers"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)

    @property
    def marker_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.markers)

    def coordinate_index(self, name: str) -> int:
        names = self.coordinate_names
        if name not in names:
            raise KeyError(f"no coordinate {name!r} in model {self.name!r}; coordinates: {', '.join(names)}")
        return names.index(name)

    @property
    def is_rotational(self) -> np.ndarray:
        """``(C,)`` bool: coordinates that ``.mot`` files store in degrees."""
        return np.array([c.motion_type == ROTATIONAL for c in self.coordinates])
