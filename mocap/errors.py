"""The exception hierarchy of the project.

Every error a *user* can cause (a bad file, an unknown rig name, a marker set that does not match a
capture) is a :class:`MocapError`. The CLI prints these without a traceback; anything else is a bug.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FormatError", "FormatWarning", "FrameWarning", "MocapError", "MocapWarning", "SpecificationError"]


class MocapError(Exception):
    """Base class of errors caused by input, not by a bug."""


class SpecificationError(MocapError, ValueError):
    """An invalid skeleton, marker set, rig or option (also a ``ValueError``)."""


class FormatError(MocapError):
    """A file could not be read or written.

    The message always names the file and, where known, the place in it (line, block, parameter)::

        FormatError: walk.trc, line 7: expected 126 fields, found 90
    """

    def __init__(self, path: str | Path | None, place: str | None, problem: str):
        self.path = None if path is None else Path(path)
        self.place = place
        self.problem = problem
        where = str(self.path.name if self.path is not None else "<data>")
        if place:
            where += f", {place}"
        super().__init__(f"{where}: {problem}")


class MocapWarning(UserWarning):
    """Base class of the project's warnings: the input was used, but something in it deserves a look."""


class FormatWarning(MocapWarning):
    """A file was read although parts of it disagree (the header and the data, a count and the rows).

    The message names the file, the place, every stated value and the one that was used::

        FormatWarning: walk.trc, line 3: NumFrames says 900 but the file holds 73 data rows; read 73
    """


class FrameWarning(MocapWarning):
    """The data disagree with the up axis or the unit a file was read with, or cannot confirm them.

    The message names the file, what was used, what the data look like and the option that fixes it::

        FrameWarning: walk.trc: read as Y up, but the markers look Z up (…); … read it with --up Z
    """
