"""Rigid-body (pattern) fill: a marker rebuilt from at least three markers of its own segment.

For the frames of a gap where the same set of donors (other markers of the segment) is measured,
the segment's shape is averaged over the ``reference`` frames nearest the gap in which the marker
and all those donors are measured (each aligned to the first by Kabsch on the donors); in every gap
frame the shape is placed on the donors by Kabsch and the marker read off. Nothing is interpolated
in time, so the error does not grow with the gap's length — it is that of the donors' fit.

The error estimate of a filled sample: the scatter of the marker about the shape over the
reference frames (how rigid the segment really is, soft tissue included), and the donors' fit
residual in that frame amplified by how far the marker sits from the donors' centre relative to
their spread off a line (a rotation error grows with the lever arm). Donors (nearly) on one line
are refused: they do not fix the rotation about that line.
"""

from __future__ import annotations

import numpy as np

from mocap.clean.runs import runs

__all__ = ["kabsch", "rigid_fill"]


def kabsch(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations ``R (N, 3, 3)`` and translations ``t (N, 3)`` with ``B ≈ A Rᵀ + t`` (least squares).

    ``A``, ``B`` : ndarray (N, P, 3) corresponding point sets (P ≥ 3, not collinear).
    """
    ca, cb = A.mean(axis=1), B.mean(axis=1)
    H = np.einsum("npi,npj->nij", A - ca[:, None], B - cb[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", Vt, U)))
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)
    return R, cb - np.einsum("nij,nj->ni", R, ca)


def _shape(x: np.ndarray, frames: np.ndarray, donors: np.ndarray, m: int) -> tuple[np.ndarray, float]:
    """Mean shape ``(D + 1, 3)`` (donors, then the marker) over ``frames`` and the marker's RMS scatter about it."""
    pts = x[frames][:, list(donors) + [m]]  # (R, D+1, 3)
    base = np.broadcast_to(pts[0], pts.shape)
    R, t = kabsch(pts[:, :-1], base[:, :-1])
    aligned = np.einsum("nij,npj->npi", R, pts) + t[:, None]
    shape = aligned.mean(axis=0)
    scatter = float(np.sqrt(np.mean(np.sum((aligned[:, -1] - shape[-1]) ** 2, axis=-1)))) if len(frames) > 1 else np.nan
    return shape, scatter


def _smooth(v: np.ndarray, u: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Savitzky–Golay smoothing of a filled stretch ``v (G, 3)``; the per-frame part of ``u`` shrinks with it."""
    if window < 5 or v.shape[0] < window:
        return v, u
    from scipy.signal import savgol_filter

    # a quadratic over `window` samples passes σ² · (3(3w² − 7) / (4w(w² − 4))) of white noise at its centre
    w = window
    gain = np.sqrt(3.0 * (3 * w * w - 7) / (4.0 * w * (w * w - 4)))
    return savgol_filter(v, w, 2, axis=0, mode="interp"), u * max(gain, 0.5)


def rigid_fill(positions: np.ndarray, present: np.ndarray, fillable: np.ndarray,
               segment_mates: list[tuple[int, ...]], *, min_donors: int = 3, reference: int = 60,
               min_reference: int = 3, smooth: int = 9, min_spread: float = 0.01) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fill ``fillable (F, M)`` samples from measured segment mates.

    Parameters
    ----------
    positions : ndarray (F, M, 3) metres
    present : ndarray (F, M) bool, measured samples (donors and shapes use only these)
    segment_mates : for each marker the other markers of its segment
    min_donors : measured mates needed in a frame
    reference : frames nearest the gap to average the shape over
    min_reference : fewer reference frames than this: no fill
    min_spread : metres; donors closer than this to a common line are not used
    smooth : odd window (frames) of the quadratic Savitzky–Golay smoothing of a filled stretch at
        least that long (0: none); each frame's fit carries the donors' noise, which the motion of a
        segment at capture rates does not

    Returns
    -------
    values (F, M, 3), uncertainty (F, M) metres, filled (F, M) bool
    """
    x = np.asarray(positions, dtype=float)
    F, M = x.shape[:2]
    values = np.full((F, M, 3), np.nan)
    unc = np.full((F, M), np.nan)
    filled = np.zeros((F, M), dtype=bool)
    for m in range(M):
        mates = np.array(segment_mates[m], dtype=np.int64)
        if mates.size < min_donors:
            continue
        todo = fillable[:, m] & ~present[:, m]
        if not todo.any():
            continue
        avail = present[:, mates]  # (F, K)
        code = avail @ (1 << np.arange(mates.size))  # which donors each frame has
        code = np.where(todo & (avail.sum(axis=1) >= min_donors), code, -1)
        for value in np.unique(code[code >= 0]):
            donors = mates[(int(value) >> np.arange(mates.size)) & 1 == 1]
            ref_ok = present[:, m] & present[:, donors].all(axis=1)
            ref_frames = np.flatnonzero(ref_ok)
            if ref_frames.size < min_reference:
                continue
            for a, b in runs(code == value):
                centre = 0.5 * (a + b - 1)
                near = ref_frames[np.argsort(np.abs(ref_frames - centre), kind="stable")[:reference]]
                shape, scatter = _shape(x, np.sort(near), donors, m)
                c = shape[:-1].mean(axis=0)
                sv = np.linalg.svd(shape[:-1] - c, compute_uv=False)
                # spread of the donors off their principal line: markers on a line (two condyles and
                # the knee centre between them) leave the rotation about it undetermined
                off_line = float(np.sqrt(np.sum(sv[1:] ** 2) / len(donors)))
                if off_line < min_spread:
                    continue
                tgt = x[a:b][:, donors]  # (G, D, 3)
                R, t = kabsch(np.broadcast_to(shape[:-1], tgt.shape), tgt)
                fit = np.einsum("nij,pj->npi", R, shape[:-1]) + t[:, None]
                e = np.sqrt(np.mean(np.sum((fit - tgt) ** 2, axis=-1), axis=1))  # (G,) donors' RMS residual
                lever = np.linalg.norm(shape[-1] - c) / off_line
                v = np.einsum("nij,j->ni", R, shape[-1]) + t
                u = np.sqrt(np.nan_to_num(scatter) ** 2 + e**2 * (1.0 + lever**2))
                values[a:b, m], unc[a:b, m] = _smooth(v, u, smooth)
                filled[a:b, m] = True
    return values, unc, filled
