"""The IK fit report: a JSON-ready summary of an :class:`retarget.ik.IKResult`, and its plots.

The numbers come from the result's residuals, which :class:`retarget.ik.MarkerIK` recomputes with
numpy forward kinematics from the returned poses — the report does not repeat the solver's own claim.
Thresholds follow OpenSim's guidance for marker IK (RMS below 2 cm, largest marker error below 4 cm)
unless the options say otherwise.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_path, atomic_write_text
from retarget import metrics

__all__ = ["PLOT_NAMES", "build_report", "plot_report", "write_report"]

#: The files :func:`plot_report` writes.
PLOT_NAMES = ("marker_residuals.png", "marker_error_over_time.png")


def _mm(values: np.ndarray) -> list:
    """Metres → millimetres, rounded to µm, NaN → None (JSON has no NaN)."""
    a = np.asarray(values, dtype=float) * 1e3
    return [None if not math.isfinite(v) else round(float(v), 3) for v in a.ravel()]


def _scalar_mm(v: float) -> float | None:
    return None if not math.isfinite(v) else round(float(v) * 1e3, 3)


def build_report(result) -> dict:
    """Summary of a fit (all lengths in millimetres).

    Keys: ``frames``, ``rate``, ``solver`` (what ran), ``markers`` (names matched/missing/unknown),
    ``thresholds`` (``rms_mm``, ``max_mm``), ``marker_rms_mm`` and ``marker_max_mm`` (lists over frames,
    null where no marker was usable), ``per_marker_rms_mm`` and ``per_marker_max_mm`` (objects by
    marker name), ``iterations`` and ``status`` (lists over frames), ``status_counts``,
    ``failing_frames`` (frames over a threshold or not solved), ``frames_over_rms``, ``frames_over_max``,
    ``unsolved_frames``, ``reinitialised_frames``, ``limit_violations`` (count of ``q`` entries outside
    the limits, checked on the returned poses), ``frames_at_bound`` (DOF name → frames it sits on a
    limit, for the DOFs that ever do: the limit, not the markers, posed them), ``seconds``, ``frames_per_second`` and ``summary``.
    """
    o = result.options
    res = result.residuals
    rms = metrics.marker_rms(res)
    mx = metrics.marker_max(res)
    sk = result.motion.skeleton
    over_rms = metrics.frames_over(rms, o.rms_threshold)
    over_max = metrics.frames_over(mx, o.max_threshold)
    unsolved = np.flatnonzero(np.isin(result.status, ["too_few_markers", "failed"]))
    names, counts = np.unique(result.status, return_counts=True)
    per_rms = metrics.per_marker_rms(res)
    per_max = metrics.per_marker_max(res)
    present = ~np.isnan(res)
    finite_rms = rms[np.isfinite(rms)]
    violations = metrics.limit_violations(result.q, sk.lower, sk.upper)
    at_bound = metrics.frames_at_bound(result.q, sk.lower, sk.upper)
    return {
        "frames": int(result.n_frames),
        "rate": float(result.motion.rate),
        "solver": dict(result.solver, passes=o.passes, max_iterations=o.max_iterations),
        "markers": {
            "used": list(result.match.matched),
            "missing_from_capture": list(result.match.missing),
            "unknown_to_marker_set": list(result.match.unknown),
            "renamed": dict(result.match.renamed),
        },
        "thresholds": {"rms_mm": round(o.rms_threshold * 1e3, 3), "max_mm": round(o.max_threshold * 1e3, 3)},
        "marker_rms_mm": _mm(rms),
        "marker_max_mm": _mm(mx),
        "per_marker_rms_mm": dict(zip(result.marker_names, _mm(per_rms))),
        "per_marker_max_mm": dict(zip(result.marker_names, _mm(per_max))),
        "per_marker_present_fraction": {n: round(float(p), 4) for n, p in zip(result.marker_names, present.mean(0))},
        "iterations": [int(i) for i in result.iterations],
        "status": [str(s) for s in result.status],
        "status_counts": {str(n): int(c) for n, c in zip(names, counts)},
        "failing_frames": [int(f) for f in result.failing_frames()],
        "frames_over_rms": [int(f) for f in over_rms],
        "frames_over_max": [int(f) for f in over_max],
        "unsolved_frames": [int(f) for f in unsolved],
        "reinitialised_frames": [int(f) for f in np.flatnonzero(result.reinitialised)],
        "limit_violations": int(violations),
        "frames_at_bound": {sk.dof_names[i]: int(at_bound[i]) for i in np.flatnonzero(at_bound)},
        "seconds": round(float(result.seconds), 4),
        "frames_per_second": (round(float(result.frames_per_second), 1)
                              if math.isfinite(result.frames_per_second) else None),
        "summary": {
            "marker_rms_mm_mean": _scalar_mm(float(finite_rms.mean())) if finite_rms.size else None,
            "marker_rms_mm_max": _scalar_mm(float(np.nanmax(rms))) if finite_rms.size else None,
            "marker_max_mm_max": _scalar_mm(float(np.nanmax(mx))) if finite_rms.size else None,
            "iterations_mean": round(float(result.iterations.mean()), 2) if result.n_frames else None,
            "failing_frame_count": len(result.failing_frames()),
        },
    }


def write_report(report: dict, path: str | Path) -> None:
    """Write ``report`` as JSON (atomically, UTF-8, strict: no NaN)."""

    atomic_write_text(path, json.dumps(report, indent=1, allow_nan=False) + "\n")


def plot_report(result, directory: str | Path) -> list[Path]:
    """Write the report's PNGs into ``directory`` (created); returns their paths.

    ``marker_residuals.png``: RMS (bars) and largest (ticks) error of each marker over the fit, with the
    thresholds; ``marker_error_over_time.png``: marker RMS and max per frame with the thresholds drawn,
    unsolved frames shaded.
    """
    # matplotlib is imported only when plotting: it costs half a second of start-up
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    o = result.options
    res = result.residuals
    out: list[Path] = []

    per_rms = metrics.per_marker_rms(res) * 1e3
    per_max = metrics.per_marker_max(res) * 1e3
    M = len(result.marker_names)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.28 * M + 2), 4.2), dpi=110)
    xs = np.arange(M)
    ax.bar(xs, np.nan_to_num(per_rms), color="#4C72B0", label="RMS over frames")
    ax.scatter(xs, per_max, marker="_", s=120, color="#C44E52", label="largest", zorder=3)
    _threshold_lines(ax, o)
    ax.set_xticks(xs, result.marker_names, rotation=90, fontsize=7)
    ax.set_ylabel("marker error (mm)")
    ax.set_title("Residual per marker")
    out.append(_finish(fig, ax, directory / PLOT_NAMES[0], plt))

    t = result.motion.times
    rms = metrics.marker_rms(res) * 1e3
    mx = metrics.marker_max(res) * 1e3
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
    ax.plot(t, rms, lw=1, color="#4C72B0", label="RMS")
    ax.plot(t, mx, lw=1, color="#C44E52", label="max")
    _threshold_lines(ax, o)
    bad = np.isin(result.status, ["too_few_markers", "failed"])
    if bad.any():
        ax.fill_between(t, 0, 1, where=bad, transform=ax.get_xaxis_transform(), color="0.85", label="not solved")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("marker error (mm)")
    ax.set_title("Marker error over time")
    ax.set_ylim(bottom=0)
    out.append(_finish(fig, ax, directory / PLOT_NAMES[1], plt))
    return out


def _threshold_lines(ax, o) -> None:
    """The failing-frame thresholds of the options ``o`` as dashed lines, in mm."""
    ax.axhline(o.rms_threshold * 1e3, color="#4C72B0", ls="--", lw=1, label=f"RMS threshold {o.rms_threshold * 1e3:g} mm")
    ax.axhline(o.max_threshold * 1e3, color="#C44E52", ls="--", lw=1, label=f"max threshold {o.max_threshold * 1e3:g} mm")


def _finish(fig, ax, path: Path, plt) -> Path:
    """Legend, layout, an atomic PNG at ``path``; the figure closed."""
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
