"""Quality measures of a motion on its own skeleton or against its source: feet, limits, smoothness.

Pure functions over arrays (metres, radians, frames per second). :mod:`retarget.motion_transfer` puts them in
its report; ``retarget.metrics`` holds the marker-fit measures.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from retarget.contacts import contact_phases

__all__ = [
    "end_effector_error",
    "floor_penetration",
    "foot_skating",
    "jitter",
    "rotation_difference",
    "summary",
]


def foot_skating(positions: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """Horizontal distance each point slides during each of its contact phases.

    Parameters
    ----------
    positions : (F, P, 3) metres, Z up
    contacts : (F, P) bool

    Returns
    -------
    ndarray (N,) metres, one entry per contact phase (all points), the path length of the point's
    (x, y) from the phase's first frame to its last.
    """
    x = np.asarray(positions, float)
    c = np.asarray(contacts, bool)
    out = []
    for p in range(x.shape[1]):
        for a, b in contact_phases(c[:, p]):
            if b - a >= 2:
                out.append(float(np.linalg.norm(np.diff(x[a:b, p, :2], axis=0), axis=1).sum()))
            else:
                out.append(0.0)
    return np.array(out)


def floor_penetration(positions: np.ndarray, floor: float = 0.0) -> float:
    """Deepest point below the floor over all frames and points (metres, ≥ 0); ``positions (F, P, 3)``."""
    z = np.asarray(positions, float)[..., 2]
    return float(max(0.0, np.max(floor - z, initial=0.0)))


def jitter(q: np.ndarray, rate: float, mask: np.ndarray | None = None) -> float:
    """Mean absolute second difference of ``q (F, D)`` times ``rate²`` (rad/s² or m/s²) over the DOFs
    in ``mask (D,)`` (all if None); 0 for fewer than 3 frames."""
    q = np.asarray(q, float)
    if mask is not None:
        q = q[:, np.asarray(mask, bool)]
    if q.shape[0] < 3 or q.shape[1] == 0:
        return 0.0
    return float(np.mean(np.abs(np.diff(q, n=2, axis=0))) * rate ** 2)


def end_effector_error(positions: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Distances ``(F, P)`` metres between ``positions`` and ``reference``, both ``(F, P, 3)``."""
    return np.linalg.norm(np.asarray(positions, float) - np.asarray(reference, float), axis=-1)


def rotation_difference(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between rotation matrices ``(..., 3, 3)``: ``‖log(R_a R_bᵀ)‖``."""
    Ra = np.asarray(R_a, float)
    Rb = np.asarray(R_b, float)
    rel = np.einsum("...ab,...cb->...ac", Ra, Rb).reshape(-1, 3, 3)
    return np.linalg.norm(Rotation.from_matrix(rel).as_rotvec(), axis=1).reshape(Ra.shape[:-2])


def summary(values: np.ndarray, scale: float = 1.0) -> dict:
    """``{"mean", "median", "max", "count"}`` of ``values × scale`` (NaN entries ignored; zeros if empty)."""
    v = np.asarray(values, float).reshape(-1) * scale
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": 0.0, "median": 0.0, "max": 0.0, "count": 0}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max()), "count": int(v.size)}
