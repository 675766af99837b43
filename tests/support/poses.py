"""Smooth random poses inside a skeleton's limits (range-of-motion-like trials) for calibration tests."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def random_poses(skeleton, rng, frames, *, knots=None, amplitude=0.8):
    """Smooth random poses inside the limits (a range-of-motion-like trial), turning on the spot."""
    knots = knots or max(4, frames // 50)
    lo = np.maximum(np.where(np.isfinite(skeleton.lower), skeleton.lower, 0.0), -1.9)
    hi = np.minimum(np.where(np.isfinite(skeleton.upper), skeleton.upper, 0.0), 1.9)
    mid = 0.5 * (lo + hi)
    t = np.linspace(0.0, 1.0, frames)
    q = CubicSpline(np.linspace(0, 1, knots), mid + amplitude * (rng.uniform(lo, hi, (knots, skeleton.n_dofs)) - mid))(t)
    q = np.clip(q, skeleton.lower, skeleton.upper)
    root = skeleton.dof_slice(skeleton.roots[0])
    q[:, root] = 0.0
    q[:, root.start:root.start + 2] = np.stack([0.3 * np.sin(2 * np.pi * t), 0.2 * np.cos(2 * np.pi * t)], 1)
    q[:, root.start + 3] = 0.8 * np.sin(2 * np.pi * t)
    return q
