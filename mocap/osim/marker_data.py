"""Marker files read as OpenSim reads them for IK: positions in the model's ground frame and the
file's own times.

:func:`mocap.io.trc.read` checks a TRC's ``NumFrames`` against its rows; OpenSim reads the rows
whatever the header says (OpenSim's own ``walk_free_01.trc`` says 900 and holds 73). So when only
that count disagrees the file is read again with the count of its rows, and ``meta["num_frames_header"]``
keeps what the header said.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.errors import FormatError
from mocap.io import load, trc
from mocap.io.textfile import read_source
from mocap.markers import Trajectories
from mocap.units import zup_from_up

__all__ = ["MarkerData", "marker_data_from_trajectories", "read_marker_data"]


class MarkerData(NamedTuple):
    """names (N,), positions (F, N, 3) metres in the model's ground frame (NaN where missing),
    times (F,) seconds, trajectories: the same data in the project's frame (Z up)."""

    names: tuple[str, ...]
    positions: np.ndarray
    times: np.ndarray
    trajectories: Trajectories


def _with_row_count(data: bytes) -> bytes:
    text = data.decode("utf-8", errors="replace")
    lines = text.splitlines()
    sep = "\t" if "\t" in lines[1] else None
    keys = [k.strip() for k in (lines[1].split(sep))]
    vals = lines[2].split(sep)
    rows = sum(1 for line in lines[5:] if line.strip())
    vals[keys.index("NumFrames")] = str(rows)
    lines[2] = (sep or " ").join(vals)
    return "\n".join(lines).encode("utf-8")


def read_trc_rows(path: str | Path) -> Trajectories:
    """A TRC file as OpenSim reads it (the rows, whatever ``NumFrames`` says)."""
    data = read_source(path)
    try:
        return trc.parse(data, source=path)
    except FormatError as exc:
        if "NumFrames is" not in exc.problem:
            raise
        traj = trc.parse(_with_row_count(data), source=path)
        traj.meta["num_frames_header"] = exc.problem
        return traj


def marker_data_from_trajectories(traj: Trajectories, up: str = "Y") -> MarkerData:
    """Trajectories (project frame, Z up) in a model's ground frame whose up axis is ``up``."""
    positions = traj.positions @ zup_from_up(up)  # the inverse of the reader's p = C · p_file
    times = np.asarray(traj.meta.get("times", np.arange(positions.shape[0]) / traj.rate), dtype=float)
    if times.shape != (positions.shape[0],):
        times = np.arange(positions.shape[0]) / traj.rate
    return MarkerData(traj.names, positions, times, traj)


def read_marker_data(path: str | Path, up: str = "Y") -> MarkerData:
    """Read a TRC (or anything :func:`mocap.io.load` reads into trajectories) for an OpenSim model."""
    path = Path(path)
    if path.suffix.lower() == ".trc":
        traj = read_trc_rows(path)
    else:
        loaded = load(path)
        if not isinstance(loaded, Trajectories):
            raise FormatError(path, None, "not a marker file (expected trajectories, e.g. TRC or C3D)")
        traj = loaded
    return marker_data_from_trajectories(traj, up)
