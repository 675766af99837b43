"""Smooth scalar curves for procedural motion: easing, Hermite segments, keyframes, random wander.

All functions are pure and vectorised over NumPy arrays; times and phases are plain floats (seconds
or cycle fractions), values are whatever the caller animates (radians, metres).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["hermite", "keyframes", "minimum_jerk", "periodic", "smoothstep", "wander"]


def smoothstep(u: np.ndarray) -> np.ndarray:
    """``3u² − 2u³`` on ``u`` clipped to [0, 1]: 0 → 1 with zero slope at both ends."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def minimum_jerk(u: np.ndarray) -> np.ndarray:
    """``10u³ − 15u⁴ + 6u⁵`` on ``u`` clipped to [0, 1]: zero velocity and acceleration at both ends."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def hermite(s: np.ndarray, p0, m0, p1, m1) -> np.ndarray:
    """Cubic Hermite segment on ``s ∈ [0, 1]`` from ``p0`` (slope ``m0``) to ``p1`` (slope ``m1``).

    Slopes are derivatives with respect to ``s``. ``p*``/``m*`` broadcast against ``s[..., None]`` when
    they carry a trailing vector axis, else against ``s``.
    """
    s = np.asarray(s, dtype=float)
    p0, m0, p1, m1 = (np.asarray(v, dtype=float) for v in (p0, m0, p1, m1))
    if p0.ndim > s.ndim:  # vector-valued: (N, 3) values for (N,) parameters
        s = s[..., None]
    s2, s3 = s * s, s * s * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1


def keyframes(times: npt.ArrayLike, values: npt.ArrayLike, t: npt.ArrayLike) -> np.ndarray:
    """Minimum-jerk interpolation through keys, holding the first and last values outside.

    Parameters
    ----------
    times : (K,) increasing seconds
    values : (K, ...) the key values
    t : (F,) seconds

    Returns
    -------
    (F, ...) values; each segment rests (zero velocity) at its keys, so the curve never leaves the
    range spanned by its two keys (joint limits that hold at the keys hold in between).
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    t = np.asarray(t, dtype=float)
    if times.ndim != 1 or values.shape[0] != times.shape[0]:
        raise ValueError(f"keyframes: {times.shape[0]} times for {values.shape[0]} values")
    if np.any(np.diff(times) < 0):
        raise ValueError("keyframes: times must be non-decreasing")
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2) if len(times) > 1 else None
    if i is None:
        return np.broadcast_to(values[0], t.shape + values.shape[1:]).copy()
    t0, t1 = times[i], times[i + 1]
    span = np.where(t1 > t0, t1 - t0, 1.0)
    w = minimum_jerk((t - t0) / span)
    w = w.reshape(w.shape + (1,) * (values.ndim - 1))
    return values[i] * (1.0 - w) + values[i + 1] * w


def periodic(phase: np.ndarray, knots: Sequence[tuple[float, float]]) -> np.ndarray:
    """A smooth periodic curve of ``phase`` (cycles) through ``(phase, value)`` knots.

    Uses a periodic cubic spline (C² everywhere), the usual way to write a gait curve from a few
    landmark values (peak knee flexion at 73 % of the cycle, …).
    """
    from scipy.interpolate import CubicSpline

    k = np.array(sorted(knots), dtype=float)
    x = np.concatenate([k[:, 0], [k[0, 0] + 1.0]])
    y = np.concatenate([k[:, 1], [k[0, 1]]])
    spline = CubicSpline(x, y, bc_type="periodic")
    p = np.mod(np.asarray(phase, dtype=float) - x[0], 1.0) + x[0]
    return spline(p)


def wander(rng: np.random.Generator, *, amplitude: float, period: float,
           components: int = 4) -> Callable[[np.ndarray], np.ndarray]:
    """A smooth random curve ``f(t)`` with RMS about ``amplitude`` and features about ``period`` seconds long.

    A sum of ``components`` sinusoids with random periods in ``[period / 2, 2 period]`` and random
    phases, drawn now from ``rng``; the returned function maps ``t (…)`` seconds to values and is
    deterministic (ask it about the same instant twice, get the same answer).
    """
    periods = period * np.exp(rng.uniform(np.log(0.5), np.log(2.0), components))
    phases = rng.uniform(0.0, 2.0 * np.pi, components)
    scale = amplitude * np.sqrt(2.0 / components)

    def curve(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for p, ph in zip(periods, phases):
            out += np.sin(2.0 * np.pi * t / p + ph)
        return scale * out

    return curve
