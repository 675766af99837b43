"""Marker samples that are present but not data: exact zeros, frozen values, samples far from the body.

Exporters say "absent" in ways other than NaN. Three are common and each is detected here:

``zero``
    the sample is exactly (0, 0, 0) — Vicon and many converters write gaps so; a real marker at
    the lab origin to the last bit is not plausible.
``frozen``
    the sample repeats the previous one exactly (all three coordinates within ``frozen_tol_m``)
    for at least ``frozen_min_frames`` frames (and ``frozen_min_seconds``) *while every marker
    next to it moves relative to it* (for each of its 3 nearest markers, the distance to the held
    value changes by more than ``body_motion_m`` over the run): a tracker holding the last value of an
    occluded marker. A still subject (a static trial), a foot in stance, a toe planted while the heel
    rises (its forefoot neighbour keeps its distance; noise-free or quantised files repeat such values
    exactly) or a tool lying on a table is not flagged. The first sample of a run is genuine and kept.
``far``
    per frame, the sample's distance from the body's robust centre (the median of the valid
    markers) exceeds the marker's own median distance over the trial by more than
    ``max(far_min_m, far_mads × MAD)`` of that marker's distances (ghosts, a marker read in the
    wrong units, a swap onto a far object), or the sample is ``far_min_m`` away from the median of
    its neighbours within ±30 ms (a ghost for a few frames, in any direction). Frames with fewer
    than 4 valid markers are not judged by the first rule.

Positions are metres (any axes). :func:`detect_invalid_samples` returns the mask and a report;
:func:`mask_invalid_samples` returns trajectories with them set to NaN, so that every later step
counts them as missing.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import Trajectories
from mocap.nan_statistics import nanmedian

__all__ = ["REASONS", "SampleValidity", "detect_invalid_samples", "mask_invalid_samples"]

REASONS = ("zero", "frozen", "far")


class SampleValidity(NamedTuple):
    """What :func:`detect_invalid_samples` found.

    ``mask`` (F, M) bool, True where a present sample is not data (NaN samples are not in it);
    ``reasons`` reason -> (F, M) bool (a sample has one reason: zero, else frozen, else far);
    ``report`` marker name -> ``{"nan": n, "zero": n, "frozen": n, "far": n, "invalid": n}`` counts;
    ``names`` the marker names in column order.
    """

    mask: np.ndarray
    reasons: dict[str, np.ndarray]
    report: dict[str, dict[str, int]]
    names: tuple[str, ...]

    def flagged(self) -> dict[str, dict[str, int]]:
        """Only the markers with at least one invalid sample, for a warning naming them."""
        return {n: r for n, r in self.report.items() if r["invalid"]}

    def describe(self, limit: int = 12) -> str:
        """One line naming the flagged markers and their counts by reason (``""`` when none)."""
        items = [f"{n} ({', '.join(f'{r[k]} {k}' for k in REASONS if r[k])})" for n, r in self.flagged().items()]
        if not items:
            return ""
        total = int(self.mask.sum())
        more = f", … (+{len(items) - limit})" if len(items) > limit else ""
        return f"{total} samples are not data: " + ", ".join(items[:limit]) + more


def _frozen(p: np.ndarray, valid: np.ndarray, *, tol: float, min_run: int, body_motion: float,
            neighbours: int = 3) -> np.ndarray:
    """(F, M) True on the repeated samples of runs of held values while the body moves."""
    F, M = valid.shape
    out = np.zeros((F, M), dtype=bool)
    if F < 2:
        return out
    with np.errstate(invalid="ignore"):
        same = (np.abs(np.diff(p, axis=0)) <= tol).all(axis=-1) & valid[1:] & valid[:-1]  # (F-1, M)
    for m in np.flatnonzero(same.any(axis=0)):
        s = np.concatenate([[0], same[:, m].astype(np.int8), [0]])
        starts = np.flatnonzero(np.diff(s) == 1)  # run of equal steps k..e-1: frames k..e hold one value
        ends = np.flatnonzero(np.diff(s) == -1)
        for k, e in zip(starts, ends):
            if e - k + 1 < min_run:
                continue
            others = [j for j in range(M) if j != m and valid[k, j] and valid[e, j]]
            if not others:
                continue
            # the nearest markers, not the whole body: a foot in stance or a tool on a table is still
            # while the rest moves, and so are the markers next to it
            near = np.argsort(np.linalg.norm(p[k, others] - p[k, m], axis=-1))[:neighbours]
            others = [others[i] for i in near]
            # how much each neighbour's distance to the held value changes over the hold (noise ~1 mm):
            # a marker that really rests keeps its distance to a neighbour on its own segment (a toe
            # planted while the heel rises keeps the forefoot's), a tracker holding a stale value
            # loses it to every neighbour once the segment moves
            d = np.linalg.norm(p[k:e + 1, others] - p[k, m], axis=-1)  # (run, neighbours)
            change = np.nanmax(np.abs(d - d[0]), axis=0)
            if float(np.min(change)) > body_motion:
                out[k + 1:e + 1, m] = True
    return out


def _far(p: np.ndarray, valid: np.ndarray, *, far_min: float, far_mads: float) -> np.ndarray:
    """(F, M) True where a sample is much farther from the body's per-frame median than usual for it."""
    F, M = valid.shape
    enough = valid.sum(axis=1) >= 4
    if not enough.any():
        return np.zeros((F, M), dtype=bool)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: a marker never seen
        q = np.where(valid[..., None], p, np.nan)
        centre = nanmedian(q[enough], axis=1)  # (F', 3)
        d = np.full((F, M), np.nan)
        d[enough] = np.linalg.norm(q[enough] - centre[:, None, :], axis=-1)
        typical = nanmedian(d, axis=0)  # (M,)
        mad = nanmedian(np.abs(d - typical), axis=0)
        limit = np.maximum(far_min, far_mads * 1.4826 * mad)
        out = (d - typical) > limit
    return out & valid


def _spikes(p: np.ndarray, valid: np.ndarray, *, far_min: float, half: int) -> np.ndarray:
    """(F, M) True where a sample is ``far_min`` away from the median of its ±``half`` neighbours in time.

    The median lies in the neighbours' bounding box, per axis, so a sample whose farthest corner of
    that box (its own sample included: a bigger box, a looser bound) is within ``far_min`` cannot be
    one; the medians (a sort of every window, most of ``retarget info``'s own time) are taken only
    for the others.
    """
    F, M = valid.shape
    out = np.zeros((F, M), dtype=bool)
    if F < 3:
        return out
    q = np.where(valid[..., None], p, np.nan)
    pad = np.pad(q, ((half, half), (0, 0), (0, 0)), constant_values=np.nan)
    view = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0)  # (F, M, 3, 2h+1), no copy
    with np.errstate(all="ignore"):
        reach = np.maximum(np.abs(q - np.fmin.reduce(view, axis=-1)), np.abs(q - np.fmax.reduce(view, axis=-1)))
        maybe = valid & (np.sqrt(np.sum(reach ** 2, axis=-1)) > far_min)  # NaN (missing) compares False
    f, m = np.nonzero(maybe)
    if f.size == 0:
        return out
    win = view[f, m].copy()  # (K, 3, 2h+1)
    win[..., half] = np.nan  # the sample itself is not its own neighbour
    n_ok = np.isfinite(win[:, 0, :]).sum(axis=-1)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        jump = np.linalg.norm(q[f, m] - nanmedian(win, axis=-1), axis=-1)
    out[f, m] = (n_ok >= 2) & (jump > far_min)
    return out


def detect_invalid_samples(positions: np.ndarray, *, names: tuple[str, ...] | None = None, rate: float | None = None,
                           frozen_min_frames: int = 10, frozen_min_seconds: float = 0.1,
                           frozen_tol_m: float = 0.0, body_motion_m: float = 0.02,
                           far_min_m: float = 0.5, far_mads: float = 10.0) -> SampleValidity:
    """Find zero, frozen and far samples in marker positions.

    Parameters
    ----------
    positions : ndarray (F, M, 3), metres, NaN where missing
    names : marker names (M,) for the report; ``m0, m1, …`` if omitted
    rate : frames per second; with it a frozen run must also last ``frozen_min_seconds``
    frozen_min_frames, frozen_min_seconds, frozen_tol_m, body_motion_m : see the module docstring
    far_min_m, far_mads : see the module docstring (``far_mads`` in robust standard deviations)
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 3 or p.shape[-1] != 3:
        raise SpecificationError(f"positions must have shape (F, M, 3), got {p.shape}")
    M = p.shape[1]
    names = tuple(names) if names is not None else tuple(f"m{i}" for i in range(M))
    if len(names) != M:
        raise SpecificationError(f"{len(names)} names for {M} markers")
    if frozen_min_frames < 2 or far_min_m <= 0 or far_mads <= 0:
        raise SpecificationError("frozen_min_frames must be >= 2 and far_min_m, far_mads > 0")
    nan = np.isnan(p).any(axis=-1)
    zero = ~nan & (p == 0.0).all(axis=-1)
    valid = ~nan & ~zero
    min_run = max(int(frozen_min_frames), int(np.ceil(frozen_min_seconds * rate)) if rate else 0)
    frozen = _frozen(p, valid, tol=frozen_tol_m, min_run=min_run, body_motion=body_motion_m)
    half = max(1, round(0.03 * rate)) if rate else 2  # ±30 ms: a foot moves < 0.3 m in it, even sprinting
    far = (_far(p, valid & ~frozen, far_min=far_min_m, far_mads=far_mads)
           | _spikes(p, valid & ~frozen, far_min=far_min_m, half=half)) & ~frozen
    reasons = {"zero": zero, "frozen": frozen, "far": far}
    mask = zero | frozen | far
    report = {n: {"nan": int(nan[:, m].sum()), "zero": int(zero[:, m].sum()), "frozen": int(frozen[:, m].sum()),
                  "far": int(far[:, m].sum()), "invalid": int(mask[:, m].sum())} for m, n in enumerate(names)}
    for a in (mask, *reasons.values()):
        a.flags.writeable = False
    return SampleValidity(mask, reasons, report, names)


def mask_invalid_samples(trajectories: Trajectories, validity: SampleValidity | None = None,
                         **options) -> tuple[Trajectories, SampleValidity]:
    """``trajectories`` with the invalid samples set to NaN, and what was found.

    ``options`` go to :func:`detect_invalid_samples` when ``validity`` is not given. The report is
    kept in ``meta["sample_validity"]``; model outputs are left as they are.
    """
    t = trajectories
    v = validity or detect_invalid_samples(t.positions, names=t.names, rate=t.rate, **options)
    if v.mask.shape != (t.n_frames, t.n_markers):
        raise SpecificationError(f"mask shape {v.mask.shape} does not match ({t.n_frames}, {t.n_markers})")
    pos = np.where(v.mask[..., None], np.nan, t.positions)
    meta = dict(t.meta)
    meta["sample_validity"] = v.report
    return Trajectories(t.names, pos, t.rate, t.source_units, t.source_up, t.source_names, t.first_frame, meta,
                        t.model_outputs), v
