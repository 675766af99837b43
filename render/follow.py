"""A smoothed follow camera: where to look and from where, for every frame of a clip."""

from __future__ import annotations

import numpy as np

from render.transforms import look_at

__all__ = ["fill_gaps", "follow_poses", "framing_distance", "smooth_path"]


def fill_gaps(x: np.ndarray) -> np.ndarray:
    """``(F, C)`` with NaN rows filled by linear interpolation (ends held); all-NaN columns become 0."""
    x = np.array(x, dtype=float, copy=True)
    t = np.arange(len(x))
    for c in range(x.shape[1]):
        ok = np.isfinite(x[:, c])
        x[:, c] = np.interp(t, t[ok], x[ok, c]) if ok.any() else 0.0
    return x


def smooth_path(targets: np.ndarray, rate: float, time_constant: float = 0.5) -> np.ndarray:
    """Zero-lag smoothing of a path ``(F, C)``: exponential filter forwards then backwards.

    ``time_constant`` seconds (0 = no smoothing) at ``rate`` frames per second. Gaps (NaN) are filled
    first. The camera then drifts with the subject instead of jittering with every step.
    """
    x = fill_gaps(np.asarray(targets, dtype=float).reshape(len(targets), -1))
    if time_constant <= 0 or len(x) < 2:
        return x
    a = 1.0 - np.exp(-1.0 / (rate * time_constant))
    # odd reflection at both ends (as scipy's filtfilt): a steady walk keeps its speed to the last frame
    pad = min(len(x) - 1, int(np.ceil(3.0 * rate * time_constant)))
    y = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]])
    for direction in (1, -1):
        seq = y if direction == 1 else y[::-1]
        out = np.empty_like(seq)
        out[0] = seq[0]
        for i in range(1, len(seq)):
            out[i] = out[i - 1] + a * (seq[i] - out[i - 1])
        y = out if direction == 1 else out[::-1]
    return y[pad:pad + len(x)]


def framing_distance(extent: float, fov_y: float, fill: float = 0.6) -> float:
    """Camera distance (metres) at which an object ``extent`` metres tall fills ``fill`` of the height."""
    return float(0.5 * extent / fill / np.tan(0.5 * fov_y))


def follow_poses(targets: np.ndarray, *, distance: float, azimuth: float = np.radians(-60.0),
                 elevation: float = np.radians(12.0)) -> np.ndarray:
    """``world_T_camera (F, 4, 4)`` looking at ``targets (F, 3)`` from ``distance`` metres.

    ``azimuth`` (radians, about world Z from +X) and ``elevation`` (above the horizontal) give the
    direction from the target to the eye; the default looks at a subject walking along +X from its
    right-front side, slightly from above. World Z is up in the image.
    """
    targets = np.asarray(targets, dtype=float)
    offset = distance * np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                                  np.sin(elevation)])
    return np.stack([look_at(t + offset, t) for t in targets])
