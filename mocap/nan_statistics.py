"""Medians and quantiles that skip NaN (missing samples), vectorised.

``numpy.nanmedian`` on small axes goes through masked arrays and a warning per all-NaN slice: on a
capture's (frames, markers, 3, window) arrays it is ~100x slower than sorting once, which is what
these do (NaN sort last, so the k-th finite value of a slice is at index k).
"""

from __future__ import annotations

import numpy as np

__all__ = ["nanmedian", "nanquantile"]


def _sorted_and_counts(a: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    s = np.sort(np.asarray(a, dtype=float), axis=axis)
    return s, np.expand_dims(np.sum(np.isfinite(s), axis=axis), axis)


def nanmedian(a: np.ndarray, axis: int = 0) -> np.ndarray:
    """Median of ``a`` along ``axis`` ignoring NaN; NaN where a slice has no finite value.

    The result has ``a``'s shape without ``axis`` (as ``numpy.nanmedian``, to which it is equal).
    """
    s, n = _sorted_and_counts(a, axis)
    lo = np.clip((n - 1) // 2, 0, None)
    hi = np.clip(n // 2, 0, None)
    v = 0.5 * (np.take_along_axis(s, lo, axis=axis) + np.take_along_axis(s, hi, axis=axis))
    return np.squeeze(np.where(n > 0, v, np.nan), axis=axis)


def nanquantile(a: np.ndarray, q: float, axis: int = 0) -> np.ndarray:
    """Quantile ``q`` (0…1, nearest rank) of ``a`` along ``axis`` ignoring NaN; NaN where a slice has none."""
    s, n = _sorted_and_counts(a, axis)
    k = np.clip(np.round(q * (n - 1)).astype(np.int64), 0, None)
    return np.squeeze(np.where(n > 0, np.take_along_axis(s, k, axis=axis), np.nan), axis=axis)
