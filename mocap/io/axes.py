"""The ``units=`` and ``up=`` options of the readers and writers, and a guess of a capture's up axis.

Every reader converts into the internal frame (metres, Z up, see ``docs/CONVENTIONS.md``) with
``p_internal = C · p_file · s`` where ``s`` is metres per file unit and ``C = zup_from_up(up)``; every
writer applies the inverse, ``p_file = Cᵀ · p_internal / s``.
"""

from __future__ import annotations

import math

import numpy as np

from mocap.errors import SpecificationError
from mocap.frame_guess import FrameGuess, guess_capture_frame
from mocap.units import UP_AXES, metres_per_unit, up_option, zup_from_up

__all__ = ["UNIT_NAMES", "frame_notes", "guess_up", "resolve_units", "resolve_up"]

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


def guess_up(positions_file: np.ndarray, names=()) -> str | None:
    """The up axis of raw marker coordinates ``(F, M, 3)`` (file axes) of a person, or None where the
    data do not decide (:func:`mocap.frame_guess.guess_capture_frame` with low confidence). Robots and
    cars are not people: this is a check, not a default."""
    g = guess_capture_frame(positions_file, names)
    return None if g.up_confidence < 0.5 else g.up


def frame_notes(g: FrameGuess, *, up: str, metres_per_unit: float, guessed: bool) -> list[str]:
    """The warnings a reader raises when the data (``g``) disagree with the ``up`` axis and unit it is
    about to use: each names the evidence and the option that fixes it. Where the reader acts on a
    guess (``guessed``: the file or the user did not state the unit or the up axis), a guess too weak
    to rely on says so too; a stated frame the data cannot confirm is used without a word."""
    notes: list[str] = []
    if g.up_confidence >= 0.5 and g.up != up:
        notes.append(f"read as {up} up, but the data look {g.up} up ({'; '.join(g.evidence)}); "
                     f"if the figure lies on its side, read it with {up_option(g.up)}")
    if g.units_confidence >= 0.5 and g.units is not None and not math.isclose(g.metres_per_unit, metres_per_unit,
                                                                              rel_tol=1e-6):
        notes.append(f"read in units of {metres_per_unit:g} m, which makes the figure "
                     f"{g.height_m / g.metres_per_unit * metres_per_unit:.3g} m tall; the data look like "
                     f"{g.units} ({g.height_m:.2f} m); if so, read it with --units {g.units}")
    if g.low_confidence and guessed:
        notes.append(f"the up axis and units could not be checked against the data ({g.describe()})")
    return notes
