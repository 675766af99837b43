"""The cleaning stage: ``clean_trajectories(traj, marker_set=…, q=…) -> CleanResult``.

Order, and why:

1. **zero and frozen samples** become missing (they are not measurements);
2. **spikes**, two-sided tests only — a sample between a gap and a swap's first frame looks like
   an edge spike until the swap is undone;
3. **label swaps** found and undone (:mod:`mocap.clean.swaps`), with segments from the marker set
   (markers on one joint) or, without one, from co-rigidity;
4. **spikes** again, all tests, on the repaired labels;
5. **fills** in the order of ``options.fill``, each within its maximum gap: ``spline`` (short
   gaps), ``rigid`` (≥ 3 measured markers of the segment in the frame), ``kinematic`` (given a
   marker set and poses ``q``). A sample is filled once, by the first method that can; each filled
   sample carries its method and an error estimate; what no method may fill stays NaN.
"""

from __future__ import annotations

import math

import numpy as np

from mocap.clean.fill_kinematic import kinematic_fill
from mocap.clean.fill_rigid import rigid_fill
from mocap.clean.fill_spline import spline_fill
from mocap.clean.options import CleanOptions
from mocap.clean.report import build_report
from mocap.clean.result import METHODS, CleanEvent, CleanResult
from mocap.clean.runs import run_lengths, runs
from mocap.clean.segments import (
    distance_statistics,
    segment_of,
    segments_from_marker_set,
    segments_from_rigidity,
)
from mocap.clean.spikes import detect_spikes, noise_sigma
from mocap.clean.swaps import detect_swaps
from mocap.errors import SpecificationError
from mocap.markers import MarkerSet, Trajectories
from mocap.sample_validity import detect_invalid_samples
from mocap.units import metres_per_unit

__all__ = ["clean_trajectories"]


def _frames(seconds: float | None, rate: float, F: int) -> int:
    return F if seconds is None else math.floor(seconds * rate + 1e-9)


def _detect(traj: Trajectories, marker_set: MarkerSet | None, o: CleanOptions):
    """Steps 1–4: the repaired positions, the source index of each sample, removals and events."""
    names = traj.names
    F, M = traj.n_frames, traj.n_markers
    pos = np.array(traj.positions, dtype=float, copy=True)
    source = np.where(np.isfinite(pos[..., 0]), np.arange(M)[None, :], -1)
    events: list[CleanEvent] = []
    # the project's one detector of samples that are present but not data (mocap.sample_validity)
    validity = detect_invalid_samples(pos, names=tuple(names), rate=traj.rate,
                                      frozen_min_frames=max(2, int(o.frozen_frames or 2)))
    zero = validity.reasons["zero"] & bool(o.zeros)
    frozen = validity.reasons["frozen"] & bool(o.frozen_frames)
    for kind, mask in (("zero", zero), ("frozen", frozen)):
        for m in range(M):
            for a, b in runs(mask[:, m]):
                events.append(CleanEvent(kind, int(a), int(b), (names[m],), float(b - a)))
    removed = zero | frozen
    pos[removed] = np.nan
    spikes = np.zeros((F, M), dtype=bool)
    spike_error = np.full((F, M), np.nan)
    if o.spikes:
        spikes, spike_error = detect_spikes(pos, np.isfinite(pos[..., 0]), threshold=o.spike_threshold,
                                            floor=o.spike_floor_m, phases=("two",))
        pos[spikes] = np.nan
    length, spread, worst = distance_statistics(pos)
    if marker_set is not None:
        segments = segments_from_marker_set(names, marker_set)
    else:
        segments = segments_from_rigidity(worst, o.rigidity_tolerance_m)
    mates = segment_of(segments, M)
    if o.swaps:
        pos, swaps = detect_swaps(pos, length, spread, mates, max_distance=o.swap_distance_m,
                                  penalty=o.swap_penalty)
        for ev in swaps:  # the same exchange applied to the source index
            source[ev.start:ev.stop, [ev.a, ev.b]] = source[ev.start:ev.stop, [ev.b, ev.a]]
            events.append(CleanEvent("swap", ev.start, ev.stop, (names[ev.a], names[ev.b]), ev.evidence))
    if o.spikes:
        more, err = detect_spikes(pos, np.isfinite(pos[..., 0]), threshold=o.spike_threshold, floor=o.spike_floor_m)
        spikes |= more
        spike_error = np.where(more, err, spike_error)
        pos[more] = np.nan
    for f, m in np.argwhere(spikes):
        events.append(CleanEvent("spike", int(f), int(f) + 1, (names[m],), float(spike_error[f, m])))
    removed = removed | spikes
    source = np.where(np.isfinite(pos[..., 0]), source, -1)
    return pos, source, removed, events, segments, mates


def clean_trajectories(traj: Trajectories, *, marker_set: MarkerSet | None = None, q: np.ndarray | None = None,
                       options: CleanOptions | None = None) -> CleanResult:
    """Detect and repair zeros, frozen samples, spikes and label swaps, then fill gaps within bounds.

    Parameters
    ----------
    traj : Trajectories, metres, Z up, NaN gaps
    marker_set : MarkerSet, optional; gives segment membership (markers on one joint, names matched
        exactly) and, with ``q``, the kinematic fill. Without it segments come from co-rigidity.
    q : ndarray (F, D), optional, poses of ``marker_set.skeleton`` (radians, metres), e.g. an IK fit of
        this capture; NaN rows are frames without a pose
    options : CleanOptions

    Returns
    -------
    CleanResult
        ``report`` holds the options, counts per method and marker, every event, every gap with how it
        was filled, and the error estimates in millimetres.
    """
    o = CleanOptions() if options is None else options
    if not isinstance(traj, Trajectories):
        raise SpecificationError(f"clean_trajectories needs Trajectories, got {type(traj).__name__}")
    if q is not None and marker_set is None:
        raise SpecificationError("a kinematic fill needs the marker set whose skeleton q poses")
    F, M = traj.n_frames, traj.n_markers
    pos, source, removed, events, segments, mates = _detect(traj, marker_set, o)
    present = np.isfinite(pos[..., 0])
    gap_len = np.zeros((F, M), dtype=np.int64)
    for m in range(M):
        gap_len[:, m] = run_lengths(~present[:, m])
    out = pos.copy()
    method = np.where(present, METHODS.index("measured"), METHODS.index("missing")).astype(np.uint8)
    unc = np.full((F, M), np.nan)
    noise = noise_sigma(pos, present)
    for name in o.fill:
        todo = ~present & (method == METHODS.index("missing"))
        if name == "spline":
            limit = _frames(o.spline_max_gap_s, traj.rate, F)
            v, u, got = spline_fill(pos, present, todo & (gap_len <= limit), max_frames=limit,
                                    context=o.spline_context, noise=noise)
        elif name == "rigid":
            limit = _frames(o.rigid_max_gap_s, traj.rate, F)
            v, u, got = rigid_fill(pos, present, todo & (gap_len <= limit), mates, min_donors=o.rigid_min_markers,
                                   reference=o.rigid_reference_frames)
        else:
            if q is None or marker_set is None:
                continue
            limit = _frames(o.kinematic_max_gap_s, traj.rate, F)
            v, u, got = kinematic_fill(pos, present, todo & (gap_len <= limit), marker_set.skeleton, marker_set, q,
                                       traj.names)
        got &= todo
        out[got] = v[got]
        unc[got] = u[got]
        method[got] = METHODS.index(name)
    meta = _meta(traj, source, method, unc)
    cleaned = Trajectories(traj.names, out, traj.rate, traj.source_units, traj.source_up, traj.source_names,
                           traj.first_frame, meta)
    report = build_report(traj, method, unc, removed, events, segments, o, q is not None)
    return CleanResult(cleaned, method, unc, removed, source, tuple(events), report)


def _meta(traj: Trajectories, source: np.ndarray, method: np.ndarray, unc: np.ndarray) -> dict:
    """The source's meta with C3D residuals and camera masks following the samples they belong to."""
    meta = dict(traj.meta)
    F, M = method.shape
    rows = np.arange(F)[:, None]
    src = np.clip(source, 0, M - 1)
    measured = source >= 0
    res = np.asarray(meta.get("residuals", np.zeros(0)))
    if res.shape == (F, M):
        try:
            scale = metres_per_unit(traj.source_units)
        except SpecificationError:
            scale = 1.0
        new = np.where(measured, res[rows, src], np.nan)
        filled = method >= METHODS.index("spline")
        meta["residuals"] = np.where(filled, unc / scale, new).astype(np.float32)
    cams = np.asarray(meta.get("cameras", np.zeros(0)))
    if cams.shape == (F, M):
        meta["cameras"] = np.where(measured, cams[rows, src], 0).astype(np.uint8)
    meta["cleaned"] = True
    return meta
