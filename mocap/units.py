"""Units and up axes of files, and the conversions into the internal frame (metres, Z up)."""

from __future__ import annotations

import numpy as np

from mocap.errors import SpecificationError

__all__ = ["METRES_PER_UNIT", "UP_AXES", "YUP_FROM_ZUP", "ZUP_FROM_YUP", "metres_per_unit", "up_option", "zup_from_up"]

#: How many metres one file unit is.
METRES_PER_UNIT = {"m": 1.0, "mm": 1e-3, "cm": 1e-2, "dm": 0.1, "in": 0.0254, "ft": 0.3048,
                   "meters": 1.0, "metres": 1.0, "millimeters": 1e-3, "centimeters": 1e-2}

#: A Y-up point (x, y, z) is the Z-up point (x, −z, y): right-handed both, the Y-up scene stands up.
ZUP_FROM_YUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: The inverse: a Z-up world point (x, y, z) is written as (x, z, −y) in a Y-up file.
YUP_FROM_ZUP = ZUP_FROM_YUP.T.copy()

#: Up axes a file may have: Z and Y (the conventions of C3D and BVH/TRC/glTF) and the other signed axes
#: that lab exports and rotated copies use.
UP_AXES = ("Z", "Y", "X", "-X", "-Y", "-Z")

#: For each up axis, the rotation (columns: where the file's x, y, z axes go) that stands it up as +Z.
#: Y keeps the file's x as x (a Y-up scene stands up facing the same way); the others turn about the
#: axis that is horizontal in both frames.
_ZUP_FROM = {
    "Z": np.eye(3),
    "Y": ZUP_FROM_YUP,
    "-Y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "-Z": np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]),
    "X": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
    "-X": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
}


def metres_per_unit(units: str) -> float:
    """Scale of a unit name (``"mm"`` → 0.001); the error lists the known units."""
    key = str(units).strip().lower()
    if key not in METRES_PER_UNIT:
        raise SpecificationError(f"unknown length unit {units!r}; known: {', '.join(sorted(METRES_PER_UNIT))}")
    return METRES_PER_UNIT[key]


def zup_from_up(up: str) -> np.ndarray:
    """Rotation taking coordinates of a file with the given up axis (one of :data:`UP_AXES`) to Z up."""
    up = str(up).strip().upper().replace("+", "")
    if up in _ZUP_FROM:
        return _ZUP_FROM[up].copy()
    raise SpecificationError(f"unsupported up axis {up!r}; use one of {', '.join(UP_AXES)}")


def up_option(up: str) -> str:
    """The command-line option that reads a file with up axis ``up``: ``--up Z``, or ``--up=-Y`` for a
    negative axis (argparse takes a separate ``-Y`` for an option of its own)."""
    return f"--up={up}" if up.startswith("-") else f"--up {up}"
