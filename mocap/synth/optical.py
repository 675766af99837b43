"""An optical capture: project markers into the cameras, hide what they cannot see, triangulate.

For every frame each camera sees the markers in its field of view that the body does not hide
(:mod:`~mocap.synth.occlusion`); their image positions (``cv2.projectPoints``, with lens distortion)
get Gaussian pixel noise; every marker seen by at least ``min_cameras`` cameras is reconstructed by
a linear multi-view DLT on the undistorted normalized coordinates (``cv2.undistortPoints``, iterated
to convergence) refined by Gauss–Newton on the image residuals (weighted by each camera's focal
length, so in pixels). Without pixel noise the reconstruction is exact to round-off. The rest are
gaps, as in a real studio.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mocap.synth.cameras import Camera
from mocap.synth.occlusion import hidden_from

__all__ = ["OpticalResult", "optical_capture", "triangulate"]


class OpticalResult(NamedTuple):
    """positions (F, M, 3) metres, NaN where fewer than ``min_cameras`` saw the marker; views (F, M) int,
    how many cameras saw it; seen (C, F, M) bool; pixels (C, F, M, 2) measured (noisy) image points,
    NaN where not seen."""

    positions: np.ndarray
    views: np.ndarray
    seen: np.ndarray
    pixels: np.ndarray


def triangulate(cameras: tuple[Camera, ...], pixels: np.ndarray, seen: np.ndarray, *, min_views: int = 2,
                refine: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Points from their distorted pixel observations in several cameras.

    Parameters
    ----------
    pixels : (C, N, 2) image coordinates (ignored where not ``seen``)
    seen : (C, N) bool
    min_views : points seen by fewer cameras are NaN
    refine : Gauss–Newton iterations on the focal-weighted image residuals after the linear DLT

    Returns
    -------
    points : (N, 3) metres; views : (N,) int
    """
    C, N = seen.shape
    views = seen.sum(axis=0)
    out = np.full((N, 3), np.nan)
    ok = views >= min_views
    if not ok.any():
        return out, views
    idx = np.flatnonzero(ok)
    n = idx.size
    xy = np.zeros((C, n, 2))
    w = np.zeros((C, n))
    Rs = np.stack([c.R for c in cameras])  # (C, 3, 3)
    ts = np.stack([c.tvec for c in cameras])  # (C, 3)
    for c, cam in enumerate(cameras):
        s = seen[c, idx]
        if s.any():
            xy[c, s] = cam.undistort(pixels[c, idx[s]])
        w[c] = s * cam.focal
    P = np.concatenate([Rs, ts[:, :, None]], axis=2)  # (C, 3, 4) normalized projection matrices
    # linear DLT: for each view x·P3 − P1 = 0, y·P3 − P2 = 0 (rows of unseen views are zero)
    A = np.empty((n, 2 * C, 4))
    A[:, 0::2] = (xy[..., 0].T[:, :, None] * P[None, :, 2] - P[None, :, 0]) * (w.T > 0)[:, :, None]
    A[:, 1::2] = (xy[..., 1].T[:, :, None] * P[None, :, 2] - P[None, :, 1]) * (w.T > 0)[:, :, None]
    _, _, vt = np.linalg.svd(A)
    X = vt[:, -1, :3] / vt[:, -1, 3:4]
    for _ in range(refine):
        pc = np.einsum("cab,nb->cna", Rs, X) + ts[:, None, :]  # (C, n, 3)
        z = pc[..., 2:3]
        proj = pc[..., :2] / z
        r = (proj - xy) * w[..., None]  # (C, n, 2), in pixels
        # d proj / d X = (1/z) [I2 | −proj] R
        Jc = (np.concatenate([np.broadcast_to(np.eye(2), proj.shape[:2] + (2, 2)), -proj[..., None]], axis=-1)
              / z[..., None])
        J = np.einsum("cnij,cjk->cnik", Jc, Rs) * w[..., None, None]  # (C, n, 2, 3)
        H = np.einsum("cnij,cnik->njk", J, J)
        g = np.einsum("cnij,cni->nj", J, r)
        X = X - np.linalg.solve(H + 1e-12 * np.eye(3), g[..., None])[..., 0]
    out[idx] = X
    return out, views


def optical_capture(cameras: tuple[Camera, ...], markers: np.ndarray,
                    capsule_ends: tuple[np.ndarray, np.ndarray] | None, radii: np.ndarray | None, *,
                    pixel_noise: float, rng: np.random.Generator, min_cameras: int = 2) -> OpticalResult:
    """Film ``markers (F, M, 3)`` (where they physically are) with ``cameras`` and reconstruct them.

    ``capsule_ends`` ``(a, b)`` each ``(F, K, 3)`` and ``radii (M, K)`` are the body as occluders
    (None: nothing is hidden); ``pixel_noise`` is σ in pixels per image coordinate.
    """
    F, M, _ = markers.shape
    C = len(cameras)
    flat = markers.reshape(-1, 3)
    finite = np.isfinite(flat[:, 0])
    safe = np.where(finite[:, None], flat, 0.0)
    seen = np.zeros((C, F * M), dtype=bool)
    pixels = np.full((C, F * M, 2), np.nan)
    for c, cam in enumerate(cameras):
        px = cam.project(safe)
        vis = finite & cam.in_view(safe, px)
        if capsule_ends is not None and radii is not None:
            vis &= ~hidden_from(cam.centre, markers, capsule_ends[0], capsule_ends[1], radii).reshape(-1)
        noise = rng.normal(0.0, pixel_noise, px.shape) if pixel_noise > 0 else 0.0
        pixels[c, vis] = (px + noise)[vis]
        seen[c] = vis
    points, views = triangulate(cameras, pixels, seen, min_views=min_cameras)
    return OpticalResult(points.reshape(F, M, 3), views.reshape(F, M), seen.reshape(C, F, M),
                         pixels.reshape(C, F, M, 2))
