"""The JSON-able report of a cleaning: what was found, what was filled with what, how good it is."""

from __future__ import annotations

import numpy as np

from mocap.clean.options import CleanOptions
from mocap.clean.result import METHODS, CleanEvent
from mocap.clean.runs import runs
from mocap.markers import Trajectories

__all__ = ["REPORT_VERSION", "build_report"]

REPORT_VERSION = 1


def _mm(values: np.ndarray) -> dict:
    v = values[np.isfinite(values)] * 1000.0
    if v.size == 0:
        return {"median_mm": None, "p95_mm": None, "max_mm": None}
    return {"median_mm": round(float(np.median(v)), 3), "p95_mm": round(float(np.percentile(v, 95)), 3),
            "max_mm": round(float(v.max()), 3)}


def build_report(traj: Trajectories, method: np.ndarray, unc: np.ndarray, removed: np.ndarray,
                 events: list[CleanEvent], segments, options: CleanOptions, kinematic: bool) -> dict:
    """The report dict (plain Python types only).

    Keys: ``version``, ``frames``, ``markers``, ``rate``, ``options``, ``kinematic_model`` (a pose
    was given), ``segments`` (marker names per segment), ``counts`` (samples per method, input
    missing, removed), ``uncertainty`` (per fill method: median, 95th percentile, max in mm),
    ``events`` (every :class:`CleanEvent`), ``per_marker`` (counts per method, spikes, swapped
    frames), ``gaps`` (every gap of the cleaned-before-filling capture: marker, start, stop,
    samples per method, unfilled).
    """
    names = traj.names
    F, M = method.shape
    missing_in = traj.missing
    counts = {m: int(np.count_nonzero(method == i)) for i, m in enumerate(METHODS)}
    counts["input_missing"] = int(missing_in.sum())
    counts["removed"] = int(removed.sum())
    per_marker = {}
    swapped = np.zeros((F, M), dtype=bool)
    spikes = np.zeros(M, dtype=int)
    for e in events:
        if e.kind == "swap":
            for n in e.markers:
                swapped[e.start:e.stop, names.index(n)] = True
        elif e.kind == "spike":
            spikes[names.index(e.markers[0])] += 1
    for j, n in enumerate(names):
        d = {m: int(np.count_nonzero(method[:, j] == i)) for i, m in enumerate(METHODS)}
        d["spikes"] = int(spikes[j])
        d["swapped_frames"] = int(swapped[:, j].sum())
        per_marker[n] = d
    gaps = []
    for j in range(M):
        for a, b in runs(method[:, j] != METHODS.index("measured")):
            seg = method[a:b, j]
            g = {"marker": names[j], "start": int(a), "stop": int(b), "frames": int(b - a)}
            for i, m in enumerate(METHODS[1:], start=1):
                k = int(np.count_nonzero(seg == i))
                if k:
                    g[m] = k
            gaps.append(g)
    return {
        "version": REPORT_VERSION,
        "frames": F,
        "markers": M,
        "rate": float(traj.rate),
        "options": options.to_dict(),
        "kinematic_model": bool(kinematic),
        "segments": [[names[i] for i in g] for g in segments],
        "counts": counts,
        "uncertainty": {m: _mm(unc[method == METHODS.index(m)]) for m in METHODS[2:]},
        "events": [e.to_dict() for e in events],
        "per_marker": per_marker,
        "gaps": gaps,
    }
