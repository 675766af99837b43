"""The ``units=`` and ``up=`` options of the readers and writers, and a guess of a capture's up axis.

Every reader converts into the internal frame (metres, Z up, see ``docs/CONVENTIONS.md``) with
``p_internal = C · p_file · s`` where ``s`` is metres per file unit and ``C = zup_from_up(up)``; every
writer applies the inverse, ``p_file = Cᵀ · p_internal / s``.
"""

from __future__ import annotations

import math

import numpy as np

from mocap.errors import SpecificationError
from mocap.units import UP_AXES, metres_per_unit, zup_from_up

__all__ = ["UNIT_NAMES", "guess_up", "resolve_units", "resolve_up"]

#: Canonical short names of the length units the formats use.
UNIT_NAMES = ("m", "cm", "mm", "dm", "in", "ft")

_CANONICAL = {"meters": "m", "metres": "m", "millimeters": "mm", "centimeters": "cm"}


def resolve_units(units: str | float) -> tuple[str, float]:
    """``(name, metres per unit)`` for a unit name (``"mm"``) or a positive number of metres per unit.

    A number is for files in odd units, such as the CMU BVH conversions whose unit is
    ``0.0254 / 0.45`` m; its name is the number as text.
    """
    if isinstance(units, str):
        try:
            units = float(units)  # "0.05644": metres per unit written as text
        except ValueError:
            pass
    if isinstance(units, (int, float, np.floating)) and not isinstance(units, bool):
        value = float(units)
        if not (math.isfinite(value) and value > 0):
            raise SpecificationError(f"units as a number must be metres per unit > 0, got {units!r}")
        return f"{value:.12g}", value
    name = str(units).strip().lower()
    scale = metres_per_unit(name)  # raises SpecificationError listing the known units
    return _CANONICAL.get(name, name), scale


def resolve_up(up: str) -> tuple[str, np.ndarray]:
    """``(axis letter, C)`` with ``C`` the rotation taking the file's coordinates to Z up."""
    letter = str(up).strip().upper()
    if letter not in UP_AXES:
        raise SpecificationError(f"unsupported up axis {up!r}; use one of {', '.join(UP_AXES)}")
    return letter, zup_from_up(letter)


def guess_up(positions_file: np.ndarray) -> str | None:
    """Guess whether raw marker coordinates ``(F, M, 3)`` (file axes) of a person are Y-up or Z-up.

    The vertical axis is the one along which the figure is tallest within a frame (head to feet
    spans 1.5-1.9 m; shoulder width or stride rarely exceeds 1 m). Returns ``"Y"``, ``"Z"`` or
    ``None`` when the data do not decide (fewer than 3 valid markers in every frame, or the two
    extents within 20 % of each other). Meant for hints, not as a default: robots and cars are not
    people.
    """
    p = np.asarray(positions_file, dtype=float)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] == 0:
        return None
    valid = ~np.isnan(p).any(axis=-1)
    enough = valid.sum(axis=1) >= 3
    if not enough.any():
        return None
    with np.errstate(all="ignore"):
        q = np.where(valid[..., None], p, np.nan)[enough]
        extent = np.nanmax(q, axis=1) - np.nanmin(q, axis=1)  # (F', 3)
        med = np.nanmedian(extent, axis=0)
    ey, ez = float(med[1]), float(med[2])
    if not (math.isfinite(ey) and math.isfinite(ez)) or max(ey, ez) <= 0:
        return None
    if ez > 1.2 * ey:
        return "Z"
    if ey > 1.2 * ez:
        return "Y"
    return None

