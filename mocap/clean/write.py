"""Writing a cleaned capture: C3D into a copy of its original file, TRC (or a new C3D) from the trajectories."""

from __future__ import annotations

import json
from pathlib import Path

from mocap.atomic import atomic_write_text
from mocap.clean.result import CleanResult
from mocap.errors import FormatError
from mocap.io import save
from mocap.io.c3d_clean_write import write_cleaned_c3d

__all__ = ["write_cleaned", "write_report"]


def write_cleaned(result: CleanResult, path: str | Path, *, original: str | Path | None = None) -> None:
    """Write ``result.trajectories`` to ``path`` by its extension.

    ``.c3d`` with ``original`` (the C3D it was read from): :func:`mocap.io.c3d_clean_write.write_cleaned_c3d`,
    which keeps everything else of that file and puts each fill's error estimate in the residual
    field. Otherwise :func:`mocap.io.save` (TRC, or a new C3D whose residuals carry the estimates
    when the source was a C3D).
    """
    path = Path(path)
    if path.suffix.lower() == ".c3d" and original is not None:
        if Path(original).suffix.lower() != ".c3d":
            raise FormatError(original, None, "the original of a cleaned C3D must be a C3D file")
        write_cleaned_c3d(original, path, result.trajectories, result.source_marker, result.filled,
                          result.uncertainty)
        return
    save(result.trajectories, path)


def write_report(result: CleanResult, path: str | Path) -> None:
    """The report as JSON (atomically)."""
    atomic_write_text(path, json.dumps(result.report, indent=1) + "\n")
