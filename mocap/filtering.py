"""Zero-phase low-pass filtering of a fitted motion, within its joint limits.

Marker noise passes through IK as frame-to-frame jitter of the joint angles. Biomechanics filters
it (a 4th-order Butterworth at ~6 Hz for walking, applied forward and backward so nothing lags);
the contact detector and the keyframe extractor downstream both see a cleaner source. The filtered
poses are clipped back into the limits (a filter can overshoot a bound the motion touches).
"""

from __future__ import annotations

import numpy as np

from mocap.errors import SpecificationError
from mocap.motion import Motion

__all__ = ["lowpass_motion", "lowpass_q"]


def lowpass_q(q: np.ndarray, rate: float, cutoff_hz: float, *, order: int = 4) -> np.ndarray:
    """Butterworth low-pass of each column of ``q (F, D)`` (radians/metres) forward and backward.

    Short clips (fewer frames than the filter's padding needs) are returned unchanged.
    """
    from scipy.signal import butter, sosfiltfilt

    q = np.asarray(q, dtype=float)
    if not (0 < cutoff_hz < rate / 2):
        raise SpecificationError(f"cutoff {cutoff_hz} Hz must lie between 0 and half the rate ({rate / 2} Hz)")
    sos = butter(order, cutoff_hz, btype="low", fs=rate, output="sos")
    pad = 3 * (2 * len(sos) + 1)
    if q.shape[0] <= pad:
        return q.copy()
    return sosfiltfilt(sos, q, axis=0, padlen=pad)


def lowpass_motion(motion: Motion, cutoff_hz: float = 6.0, *, order: int = 4) -> Motion:
    """``motion`` low-passed at ``cutoff_hz`` and clipped into its skeleton's limits."""
    sk = motion.skeleton
    q = sk.clip_to_limits(lowpass_q(motion.q, motion.rate, cutoff_hz, order=order))
    meta = dict(motion.meta, lowpass_hz=float(cutoff_hz))
    return Motion(sk, q, motion.rate, meta)
