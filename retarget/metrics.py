"""Every quality measure, one name each: pure functions on arrays, no I/O.

Marker fits (marker errors, joint-angle and joint-position errors against a truth, limit violations,
noise, jerk) and motions on a skeleton (foot skating, floor penetration, end-effector error,
acceleration, rotation differences).

Conventions: batch axes first (``F`` frames, ``M`` markers, ``J`` joints, ``D`` DOFs), metres and
radians, NaN where a sample is missing. Means and maxima ignore NaN; a statistic over nothing is NaN.
"""

from __future__ import annotations

import warnings

import numpy as np

from mocap.rotations import rotation_angle_from_matrix, wrap_angle
from retarget.contacts import contact_phases

__all__ = [
    "end_effector_error",
    "floor_penetration",
    "foot_skating",
    "frames_at_bound",
    "frames_over",
    "joint_angle_error",
    "joint_position_error",
    "limit_violation_mask",
    "limit_violations",
    "marker_errors",
    "marker_max",
    "marker_noise_sigma",
    "marker_rms",
    "mean_abs_acceleration",
    "per_marker_max",
    "per_marker_rms",
    "rms_jerk",
    "rotation_difference",
    "summary",
]


def _quiet_nan(func, *args, **kwargs):
    """Call a nan-aware numpy reduction without the 'empty slice' RuntimeWarning (the answer is NaN)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return func(*args, **kwargs)


def marker_errors(model: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """Distance of each model marker from its measured position.

    Parameters
    ----------
    model : ndarray (F, M, 3), metres
    measured : ndarray (F, M, 3), metres, NaN where missing

    Returns
    -------
    ndarray (F, M), metres; NaN where the measurement is missing
    """
    model = np.asarray(model, dtype=float)
    measured = np.asarray(measured, dtype=float)
    if model.shape != measured.shape or model.shape[-1:] != (3,):
        raise ValueError(f"model and measured must have the same shape (F, M, 3), got {model.shape} "
                         f"and {measured.shape}")
    return np.linalg.norm(model - measured, axis=-1)


def marker_rms(errors: np.ndarray) -> np.ndarray:
    """Root-mean-square over the markers present in each frame: ``errors (F, M) -> (F,)`` metres."""
    e = np.asarray(errors, dtype=float)
    return np.sqrt(_quiet_nan(np.nanmean, e**2, axis=-1))


def marker_max(errors: np.ndarray) -> np.ndarray:
    """Largest marker error of each frame: ``errors (F, M) -> (F,)`` metres."""
    return _quiet_nan(np.nanmax, np.asarray(errors, dtype=float), axis=-1)


def per_marker_rms(errors: np.ndarray) -> np.ndarray:
    """RMS over the frames where each marker is present: ``errors (F, M) -> (M,)`` metres."""
    e = np.asarray(errors, dtype=float)
    return np.sqrt(_quiet_nan(np.nanmean, e**2, axis=0))


def per_marker_max(errors: np.ndarray) -> np.ndarray:
    """Largest error of each marker over the frames: ``errors (F, M) -> (M,)`` metres."""
    return _quiet_nan(np.nanmax, np.asarray(errors, dtype=float), axis=0)


def joint_angle_error(q: np.ndarray, q_true: np.ndarray, is_rotation: np.ndarray) -> np.ndarray:
    """Absolute error of each rotation DOF, wrapped (359° vs 1° is 2°).

    Parameters
    ----------
    q, q_true : ndarray (F, D), radians for rotation DOFs
    is_rotation : ndarray (D,) bool (``Skeleton.dof_is_rotation``); translation DOFs are dropped

    Returns
    -------
    ndarray (F, R) radians, R = number of rotation DOFs
    """
    q = np.asarray(q, dtype=float)
    q_true = np.asarray(q_true, dtype=float)
    rot = np.asarray(is_rotation, dtype=bool)
    if q.shape != q_true.shape or q.shape[-1] != rot.shape[0]:
        raise ValueError(f"q {q.shape}, q_true {q_true.shape} and is_rotation {rot.shape} do not match")
    return np.abs(wrap_angle(q[..., rot] - q_true[..., rot]))


def joint_position_error(positions: np.ndarray, positions_true: np.ndarray) -> np.ndarray:
    """Distance between joint centres: ``(F, J, 3), (F, J, 3) -> (F, J)`` metres."""
    p = np.asarray(positions, dtype=float)
    pt = np.asarray(positions_true, dtype=float)
    if p.shape != pt.shape or p.shape[-1:] != (3,):
        raise ValueError(f"positions must both have shape (F, J, 3), got {p.shape} and {pt.shape}")
    return np.linalg.norm(p - pt, axis=-1)


def limit_violation_mask(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, tol: float = 1e-9
                         ) -> np.ndarray:
    """``(F, D)`` bool, True where ``q`` lies outside ``[lower − tol, upper + tol]``."""
    q = np.asarray(q, dtype=float)
    return (q < np.asarray(lower) - tol) | (q > np.asarray(upper) + tol)


def frames_at_bound(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, tol: float = 1e-6) -> np.ndarray:
    """How many frames each DOF of ``q (F, D)`` sits on its lower or upper limit (within ``tol``):
    ``(D,)`` int. A joint held at its bound for many frames says the limit, not the data, set the pose."""
    q = np.asarray(q, dtype=float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    return np.count_nonzero((q <= lo + tol) | (q >= hi - tol), axis=0)


def limit_violations(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, *, tol: float = 1e-9) -> int:
    """Number of ``q (F, D)`` entries outside the limits (see :func:`limit_violation_mask`)."""
    return int(np.count_nonzero(limit_violation_mask(q, lower, upper, tol=tol)))


def rms_jerk(x: np.ndarray, rate: float) -> np.ndarray:
    """RMS jerk (third time derivative by finite differences) of each channel.

    Parameters
    ----------
    x : ndarray (F, ...), e.g. ``q (F, D)`` or joint positions ``(F, J, 3)``; NaN allowed
    rate : float, frames per second

    Returns
    -------
    ndarray (...), units of ``x`` per s³; NaN for channels with fewer than 4 consecutive samples
    """
    x = np.asarray(x, dtype=float)
    if not rate > 0:
        raise ValueError(f"rate must be positive, got {rate}")
    if x.shape[0] < 4:
        return np.full(x.shape[1:], np.nan)
    d3 = np.diff(x, n=3, axis=0) * rate**3
    return np.sqrt(_quiet_nan(np.nanmean, d3**2, axis=0))


def marker_noise_sigma(positions: np.ndarray) -> float:
    """Robust estimate of the measurement noise σ (per coordinate, metres) of marker trajectories.

    The fourth finite difference of white noise of σ has the standard deviation ``σ √70``, while a
    smooth motion sampled at motion-capture rates contributes almost nothing to it (and soft-tissue
    wobble at a few Hz very little), so ``1.4826 · median |Δ⁴x| / √70`` — the median absolute deviation,
    blind to the rare impacts — estimates σ. On synthetic captures it recovers 0.5 and 2 mm within
    1–3 % at 60–240 Hz, and gives < 0.02 mm without noise.

    Parameters
    ----------
    positions : ndarray (F, M, 3) metres, NaN gaps (differences across a gap are skipped)

    Returns
    -------
    float, metres; NaN when there are not 5 consecutive samples of any marker
    """
    x = np.asarray(positions, dtype=float)
    if x.shape[0] < 5:
        return float("nan")
    d4 = np.diff(x, n=4, axis=0)
    d4 = np.abs(d4[np.isfinite(d4)])
    if d4.size == 0:
        return float("nan")
    return float(1.4826 * np.median(d4) / np.sqrt(70.0))


def frames_over(values: np.ndarray, threshold: float) -> np.ndarray:
    """Indices of the frames whose value exceeds ``threshold`` (NaN never does): ``(F,) -> (K,)`` int."""
    v = np.asarray(values, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.flatnonzero(v > threshold)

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


def mean_abs_acceleration(q: np.ndarray, rate: float, mask: np.ndarray | None = None) -> float:
    """Mean absolute second difference of ``q (F, D)`` times ``rate²`` (rad/s² or m/s²) over the DOFs
    in ``mask (D,)`` (all if None); 0 for fewer than 3 frames. The transfer report's ``jitter``."""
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
    return rotation_angle_from_matrix(np.einsum("...ab,...cb->...ac", Ra, Rb))


def summary(values: np.ndarray, scale: float = 1.0) -> dict:
    """``{"mean", "median", "max", "count"}`` of ``values × scale`` (NaN entries ignored).

    Over nothing (no contact phase to measure skating on, no end effector) the statistics are None,
    never 0: a figure that could not be measured must not read as a perfect one.
    """
    v = np.asarray(values, float).reshape(-1) * scale
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "median": None, "max": None, "count": 0}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "max": float(v.max()), "count": int(v.size)}
