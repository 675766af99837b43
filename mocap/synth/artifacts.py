"""Capture artifacts on marker trajectories: noise, dropout gaps, label swaps, spikes.

Each function draws from the generator it is given and returns what it did (masks, events, offsets),
so the truth can record it. Positions are ``(F, M, 3)`` metres with NaN where missing.
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["apply_swaps", "draw_gaps", "draw_spikes", "draw_swaps", "gaussian_noise", "occlusion_weights"]

#: Markers a studio loses more often (hands, wrists, the pelvis front and back, the feet) weigh
#: more when gaps are drawn; the head markers, seen by every camera, weigh less.
_OFTEN_LOST = re.compile(r"(FIN|WR[AB]|ASI|PSI|HEE|TOE|MT5|ELB|FRM|ANK)$")
_RARELY_LOST = re.compile(r"(FHD|BHD)$")


def occlusion_weights(names) -> np.ndarray:
    """``(M,)`` relative chance of each marker to drop out, from its Plug-in-Gait-style name."""
    return np.array([2.0 if _OFTEN_LOST.search(n) else 0.5 if _RARELY_LOST.search(n) else 1.0 for n in names])


def gaussian_noise(shape: tuple[int, ...], sigma_m: float, rng: np.random.Generator) -> np.ndarray:
    """Isotropic Gaussian noise, σ ``sigma_m`` metres per coordinate, of ``shape`` (…, 3)."""
    return rng.normal(0.0, sigma_m, shape) if sigma_m > 0 else np.zeros(shape)


def draw_gaps(frames: int, markers: int, fraction: float, rng: np.random.Generator, *,
              median_frames: float = 8.0, long_share: float = 0.3, long_frames: tuple[int, int] = (60, 240),
              weights: np.ndarray | None = None, available: np.ndarray | None = None) -> np.ndarray:
    """``(F, M)`` bool: dropouts covering exactly ``round(fraction × F × M)`` samples (fewer if not available).

    Short gaps have log-normal lengths (median ``median_frames``, up to ten times that); a share
    ``long_share`` of the dropped samples comes as long stretches of ``long_frames`` (inclusive range)
    on a few markers, the way a marker vanishes behind the body or under a hand for seconds. Markers
    are chosen in proportion to ``weights (M,)``; ``available (F, M)`` marks the samples that may be
    dropped (not already missing). The last gap is cut short so the count is exact.
    """
    mask = np.zeros((frames, markers), dtype=bool)
    avail = np.ones((frames, markers), dtype=bool) if available is None else np.asarray(available, dtype=bool)
    target = min(int(round(fraction * frames * markers)), int(avail.sum()))
    if target <= 0:
        return mask
    w = np.ones(markers) if weights is None else np.asarray(weights, dtype=float)
    p = w / w.sum()
    count = 0

    def add(m: int, start: int, length: int, limit: int) -> int:
        nonlocal count
        stop = min(frames, start + length)
        new = np.flatnonzero(~mask[start:stop, m] & avail[start:stop, m]) + start
        new = new[: max(0, limit - count)]
        mask[new, m] = True
        count += new.size
        return new.size

    lo, hi = long_frames
    hi = max(lo, min(hi, frames))
    lo = min(lo, hi)
    long_target = int(round(long_share * target))
    for _ in range(10000):
        if count >= long_target:
            break
        length = int(rng.integers(lo, hi + 1))
        add(int(rng.choice(markers, p=p)), int(rng.integers(0, max(1, frames - length + 1))), length, long_target)
    cap = max(1, int(10 * median_frames))
    for _ in range(1000000):
        if count >= target:
            break
        length = int(np.clip(np.round(rng.lognormal(np.log(median_frames), 0.7)), 1, cap))
        add(int(rng.choice(markers, p=p)), int(rng.integers(0, max(1, frames - length + 1))), length, target)
    return mask


def draw_swaps(positions: np.ndarray, count: int, rng: np.random.Generator, *, span_frames: tuple[int, int] = (6, 60),
               max_distance: float = 0.15, attempts: int = 2000) -> np.ndarray:
    """``(K, 4)`` int swap events ``(start, stop, marker_a, marker_b)``: labels exchanged on ``[start, stop)``.

    Each swap picks a frame and, among the markers visible there, a pair closer than
    ``max_distance`` (closer pairs are likelier), as a labeller confuses neighbouring markers; the span
    length is uniform in ``span_frames``. Swaps that share a marker never overlap in time. Returns
    fewer than ``count`` events only if no more such pairs exist.
    """
    F, M, _ = positions.shape
    events: list[tuple[int, int, int, int]] = []
    busy = np.zeros((F, M), dtype=bool)
    lo, hi = span_frames
    for _ in range(attempts):
        if len(events) >= count:
            break
        length = int(rng.integers(lo, hi + 1))
        length = min(length, F)
        start = int(rng.integers(0, F - length + 1))
        p = positions[start]
        ok = np.isfinite(p[:, 0]) & ~busy[start:start + length].any(axis=0)
        idx = np.flatnonzero(ok)
        if idx.size < 2:
            continue
        d = np.linalg.norm(p[idx, None] - p[None, idx], axis=-1)
        iu = np.triu_indices(idx.size, 1)
        dist = d[iu]
        near = dist < max_distance
        if not near.any():
            continue
        w = 1.0 / np.maximum(dist[near], 0.01)
        k = rng.choice(np.flatnonzero(near), p=w / w.sum())
        a, b = int(idx[iu[0][k]]), int(idx[iu[1][k]])
        events.append((start, start + length, a, b))
        busy[start:start + length, [a, b]] = True
    return np.array(events, dtype=np.int64).reshape(-1, 4)


def apply_swaps(positions: np.ndarray, events: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exchange the labelled trajectories of each event; returns positions and the ``(F, M)`` swap mask."""
    out = np.array(positions, dtype=float, copy=True)
    mask = np.zeros(out.shape[:2], dtype=bool)
    for start, stop, a, b in events:
        out[start:stop, [a, b]] = out[start:stop, [b, a]]
        mask[start:stop, [a, b]] = True
    mask &= np.isfinite(out[..., 0])
    return out, mask


def draw_spikes(count: int, rng: np.random.Generator, *, available: np.ndarray,
                size_cm: tuple[float, float] = (3.0, 10.0)) -> tuple[np.ndarray, np.ndarray]:
    """Single-frame outliers: ``(N, 2)`` int ``(frame, marker)`` among ``available (F, M)``, ``(N, 3)`` offsets (m).

    Each offset has a uniformly random direction and a length uniform in ``size_cm``.
    """
    cand = np.flatnonzero(np.asarray(available, dtype=bool).ravel())
    n = min(count, cand.size)
    pick = np.sort(rng.choice(cand, size=n, replace=False)) if n else np.zeros(0, dtype=np.int64)
    frames, markers = np.unravel_index(pick, np.asarray(available).shape)
    direction = rng.normal(size=(n, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
    size = rng.uniform(size_cm[0], size_cm[1], n) / 100.0
    return np.stack([frames, markers], axis=1).astype(np.int64).reshape(-1, 2), direction * size[:, None]
