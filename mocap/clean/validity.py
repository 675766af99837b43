"""Zero and frozen samples: measurements that are not measurements.

NOTE for merging: ``mocap/sample_validity.py`` (another branch) detects the same two things for the
readers; when it lands, :func:`invalid_samples` should call it and this module go. Kept here, in one
place, so the cleaning stage does not depend on that branch.
"""

from __future__ import annotations

import numpy as np

from mocap.clean.runs import runs

__all__ = ["frozen_samples", "invalid_samples", "zero_samples"]


def zero_samples(positions: np.ndarray) -> np.ndarray:
    """``(F, M)`` bool: samples exactly at ``(0, 0, 0)`` (no marker sits exactly on the lab origin)."""
    p = np.asarray(positions, dtype=float)
    return np.all(p == 0.0, axis=-1)


def frozen_samples(positions: np.ndarray, min_frames: int) -> np.ndarray:
    """``(F, M)`` bool: samples in runs of at least ``min_frames`` bit-identical consecutive values.

    A measured marker carries noise, so it never repeats exactly for long; a stuck tracker or a
    "hold last value" exporter does. All samples of the run are flagged but the first (the last real one).
    """
    p = np.asarray(positions, dtype=float)
    F, M = p.shape[:2]
    out = np.zeros((F, M), dtype=bool)
    if min_frames < 2 or F < 2:
        return out
    same = np.all(p[1:] == p[:-1], axis=-1)  # (F-1, M), NaN compares unequal
    for m in range(M):
        for a, b in runs(same[:, m]):
            if b - a + 1 >= min_frames:
                out[a + 1:b + 1, m] = True
    return out


def invalid_samples(positions: np.ndarray, *, zeros: bool = True, frozen_frames: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """``(zero (F, M), frozen (F, M))`` masks of :func:`zero_samples` and :func:`frozen_samples`."""
    p = np.asarray(positions, dtype=float)
    z = zero_samples(p) if zeros else np.zeros(p.shape[:2], dtype=bool)
    fr = frozen_samples(np.where(z[..., None], np.nan, p), frozen_frames) if frozen_frames else np.zeros_like(z)
    return z, fr
