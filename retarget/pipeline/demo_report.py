"""The demo's quality report: plots, the HTML page and the summary printed at the end."""

from __future__ import annotations

import html
from collections.abc import Callable
from pathlib import Path

from mocap.atomic import atomic_path

__all__ = ["demo_html", "plot_png", "summary_text"]


def plot_png(path: Path, draw: Callable) -> str:
    """Draw with ``draw(ax)`` into a 7.5 × 3.2 in PNG at ``path``; returns its file name."""
    # matplotlib is imported here, not at the top: only the report stage pays its start-up
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 3.2), dpi=110)
    draw(ax)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path.name


def _table(d: dict) -> str:
    rows = []
    for k, v in d.items():
        if isinstance(v, dict):
            v = ", ".join(f"{a}: {_fmt(b)}" for a, b in v.items())
        elif isinstance(v, list):
            v = "; ".join(map(str, v)) or "—"
        rows.append(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_fmt(v))}</td></tr>")
    return "<table>" + "".join(rows) + "</table>"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.0f}"
    return str(v)


def demo_html(report: dict, plots: dict, files: dict) -> str:
    """The report as one HTML page (tables per stage, stills and plots beside it)."""
    stills = "".join(f'<img src="{html.escape(v)}" width="32%">' for k, v in files.items() if k.endswith(".png"))
    sections = []
    for key, title in (("capture", "Capture"), ("calibration", "Calibration (against the truth)"),
                       ("fit", "Marker IK (against the truth)"), ("transfer", "Retargeting"),
                       ("keys", "Keyframes"), ("video", "Preview"), ("stage_seconds", "Time per stage (s)")):
        if key in report:
            sections.append(f"<h2>{title}</h2>{_table(report[key])}")
    imgs = "".join(f'<p><img src="{html.escape(v)}"></p>' for v in plots.values())
    return ("<!doctype html><meta charset=utf-8><title>retarget demo report</title>"
            "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}th{text-align:left;padding-right:1em}"
            "td,th{vertical-align:top;font-size:14px}</style><h1>retarget demo: quality report</h1>"
            f'<p><a href="{html.escape(files["video"])}">preview video</a> · '
            '<a href="report.json">report.json</a></p>' + stills + "".join(sections) + imgs)


def summary_text(out: Path, r: dict) -> str:
    """The lines ``retarget demo`` prints: one per stage, each against the truth."""
    f, c, t, k = r["fit"], r["calibration"], r["transfer"], r["keys"]
    return "\n".join([
        f"demo written to {out}/",
        f"  calibration: segment lengths off by {c['segment_length_error_mm']['median']:.1f} mm median "
        f"({c['segment_length_error_mm']['max']:.1f} max), "
        f"marker offsets {c['marker_offset_error_mm']['median']:.1f} mm median",
        f"  fit: marker RMS {f['marker_rms_mm']['mean']:.1f} mm mean, "
        f"joint angles {f['joint_angle_error_deg_mean']:.2f}° "
        f"and joint centres {f['joint_centre_error_mm_mean']:.1f} mm from the truth, "
        f"{f['frames_per_second']:.0f} frames/s",
        f"  transfer: foot skating {_fmt(t['foot_skating_mm'])} mm (plain copy {_fmt(t['foot_skating_naive_mm'])} mm), "
        f"penetration {_fmt(t['floor_penetration_mm'])} mm, {t['limit_violations']} limit violations",
        f"  keys: {k['keys']} of {k['frames']} frames ({100 * k['ratio']:.1f} %), max error {k['max_error_mm']:.1f} mm",
        f"  video: {r['video']['file']} ({r['video']['frames']} frames); report: report.html",
    ])
