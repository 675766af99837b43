"""Runs of True in boolean masks over frames: the gaps of a trajectory, the spans of an event."""

from __future__ import annotations

import numpy as np

__all__ = ["gap_runs", "run_lengths", "runs"]


def runs(mask: np.ndarray) -> np.ndarray:
    """``(R, 2)`` int ``[start, stop)`` of each run of True in a 1-D boolean ``mask``."""
    m = np.asarray(mask, dtype=bool).ravel()
    if m.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    return np.stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)], axis=1).astype(np.int64)


def gap_runs(missing: np.ndarray) -> np.ndarray:
    """``(G, 2)`` gaps of one marker that have present samples on both sides (edges cannot be interpolated)."""
    r = runs(missing)
    n = np.asarray(missing).size
    return r[(r[:, 0] > 0) & (r[:, 1] < n)]


def run_lengths(mask: np.ndarray) -> np.ndarray:
    """``(F,)`` int: for each True sample of a 1-D ``mask`` the length of the run it belongs to (0 elsewhere)."""
    m = np.asarray(mask, dtype=bool).ravel()
    out = np.zeros(m.size, dtype=np.int64)
    for a, b in runs(m):
        out[a:b] = b - a
    return out
