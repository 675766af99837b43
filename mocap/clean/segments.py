"""Which markers ride on one rigid segment: from a marker set, or from the data (co-rigidity).

A segment is a tuple of capture-marker indices. With a :class:`~mocap.markers.MarkerSet` the markers
on the same joint form a segment (names matched exactly). Without one, markers whose mutual
distances stay constant over the capture are clustered (complete linkage, so every pair of a
cluster is rigid within the tolerance).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mocap.markers import MarkerSet
from mocap.nan_statistics import nanmedian, nanquantile

__all__ = ["distance_statistics", "segment_of", "segments_from_marker_set", "segments_from_rigidity"]


def distance_statistics(positions: np.ndarray, *, min_frames: int = 10) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust length and spread of every marker-to-marker distance.

    Parameters
    ----------
    positions : ndarray (F, M, 3), metres, NaN where missing

    Returns
    -------
    length : ndarray (M, M), metres, the median distance over frames where both are present
    spread : ndarray (M, M), metres, 1.4826 × the median absolute deviation of that distance
        (robust σ; a swap or a spike does not move it). NaN where fewer than ``min_frames`` frames
        have both.
    worst : ndarray (M, M), metres, the 95th percentile of the distance's deviation from its median
        divided by 1.96 (σ if it were Gaussian): what rigidity must hold *most of the time*, so a
        distance that is steady half the capture and swings the other half is not rigid
    """
    p = np.asarray(positions, dtype=float)
    F, M = p.shape[:2]
    length = np.full((M, M), np.nan)
    spread = np.full((M, M), np.nan)
    worst = np.full((M, M), np.nan)
    # long captures: a regular subsample of frames is enough for a median
    step = max(1, F // 1500)
    q = p[::step]
    for a in range(M):
        d = np.linalg.norm(q[:, a:a + 1] - q[:, a:], axis=-1)  # (F', M - a)
        n = np.sum(np.isfinite(d), axis=0)
        med = nanmedian(d)
        dev = np.abs(d - med)
        mad = nanmedian(dev) * 1.4826
        p95 = nanquantile(dev, 0.95) / 1.96
        ok = n >= min_frames
        length[a, a:] = np.where(ok, med, np.nan)
        spread[a, a:] = np.where(ok, mad, np.nan)
        worst[a, a:] = np.where(ok, p95, np.nan)
    length = np.fmin(length, length.T)
    spread = np.fmin(spread, spread.T)
    worst = np.fmin(worst, worst.T)
    for arr in (length, spread, worst):
        np.fill_diagonal(arr, 0.0)
    return length, spread, worst


def segments_from_marker_set(names: Sequence[str], marker_set: MarkerSet) -> tuple[tuple[int, ...], ...]:
    """Segments of capture markers ``names`` by the joint each rides on in ``marker_set``.

    Markers the set does not name are left out (a segment of their own is no segment).
    """
    joint_of = {m.name: m.joint for m in marker_set.markers}
    groups: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        if n in joint_of:
            groups.setdefault(joint_of[n], []).append(i)
    return tuple(tuple(g) for g in groups.values() if len(g) >= 2)


def segments_from_rigidity(spread: np.ndarray, tolerance: float) -> tuple[tuple[int, ...], ...]:
    """Clusters of markers whose pairwise distance spreads are all below ``tolerance`` metres.

    ``spread (M, M)``: the ``worst`` array of :func:`distance_statistics`; pairs never seen together
    count as not rigid.
    """
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    s = np.where(np.isfinite(spread), spread, 1e3)
    s = np.maximum(s, s.T)
    np.fill_diagonal(s, 0.0)
    if s.shape[0] < 2:
        return ()
    labels = fcluster(linkage(squareform(s, checks=False), method="complete"), t=tolerance, criterion="distance")
    groups: dict[int, list[int]] = {}
    for i, lb in enumerate(labels):
        groups.setdefault(int(lb), []).append(i)
    return tuple(tuple(g) for g in groups.values() if len(g) >= 2)


def segment_of(segments: tuple[tuple[int, ...], ...], n_markers: int) -> list[tuple[int, ...]]:
    """For each marker, the other markers of its segment (empty if it has none)."""
    out: list[tuple[int, ...]] = [() for _ in range(n_markers)]
    for g in segments:
        for i in g:
            out[i] = tuple(j for j in g if j != i)
    return out
