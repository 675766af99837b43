"""The demo's quality report: plots, the HTML page people read, and the summary printed at the end.

The page is one file: plots and stills are embedded as ``data:`` URIs; only the preview video stays a
file beside it, referenced relatively and played in the page. It opens with a verdict per stage
against the thresholds of :data:`CHECKS` (stated on the page), then the preview, then one section per
stage in plain words with units, and an explanation of the fit's failing frames (which, why, a plot).
"""

from __future__ import annotations

import base64
import html
from collections.abc import Callable
from pathlib import Path

from mocap.atomic import atomic_path
from render.video_format import video_format
from retarget.quality import Check

__all__ = ["CHECKS", "Check", "demo_html", "plot_png", "stage_verdicts", "summary_text"]


def plot_png(path: Path, draw: Callable, *, size: tuple[float, float] = (11.0, 3.8)) -> str:
    """Draw with ``draw(ax)`` into a PNG at ``path`` (``size`` inches at 110 dpi: 1210 px wide by
    default, readable at the page's width); returns its file name. A legend, if any artist has a
    label, goes outside the axes on the right, never over the curves."""
    # matplotlib is imported here, not at the top: only the report stage pays its start-up
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size, dpi=110)
    draw(ax)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", bbox_inches="tight")
    plt.close(fig)
    return path.name


# --- verdicts (the checks' class: retarget.quality.Check) ----------------------------------------
def _failing_percent(r: dict) -> float:
    return 100.0 * r["fit"]["failing_frames"] / r["fit"]["frames"]


#: The demo's thresholds: the calibration and fit against the synthetic truth, the retargeted
#: character's feet and limits, the keys' bound, the video's frame count.
CHECKS: tuple[Check, ...] = (
    Check("calibration", "segment lengths, median error against the truth", "mm",
          lambda r: r["calibration"]["segment_length_error_mm"]["median"], lambda r: 5.0),
    Check("calibration", "marker offsets, median error against the truth", "mm",
          lambda r: r["calibration"]["marker_offset_error_mm"]["median"], lambda r: 10.0),
    Check("fit", "joint angles, mean error against the truth", "°",
          lambda r: r["fit"]["joint_angle_error_deg_mean"], lambda r: 2.0),
    Check("fit", "joint centres, mean error against the truth", "mm",
          lambda r: r["fit"]["joint_centre_error_mm_mean"], lambda r: 10.0),
    Check("fit", "frames over the fit's marker-error thresholds", "%", _failing_percent, lambda r: 5.0,
          on_fail="warn"),
    Check("fit", "joint-limit violations in the written BVH", "",
          lambda r: r["fit"]["limit_violations_in_written_bvh"], lambda r: 0, equal=True),
    Check("transfer", "foot skating, mean per contact phase", "mm",
          lambda r: r["transfer"]["foot_skating_mm"], lambda r: 5.0),
    Check("transfer", "floor penetration", "mm", lambda r: r["transfer"]["floor_penetration_mm"], lambda r: 5.0),
    Check("transfer", "joint-limit violations", "", lambda r: r["transfer"]["limit_violations"], lambda r: 0,
          equal=True),
    Check("keys", "largest joint error of the keyed motion", "mm", lambda r: r["keys"]["max_error_mm"],
          lambda r: r["keys"]["tolerance_mm"]),
    Check("video", "frames in the preview video", "", lambda r: r["video"]["frames"],
          lambda r: r["video"]["expected_frames"], equal=True),
)

STAGE_TITLES = {"calibration": "Calibration", "fit": "Marker IK (fit)", "transfer": "Retargeting",
                "keys": "Keyframes", "video": "Preview video"}
_RANK = {"pass": 0, "not measured": 1, "warn": 2, "fail": 3}


def stage_verdicts(report: dict) -> dict[str, tuple[str, list[tuple[Check, str, float | None, float]]]]:
    """Per stage: the worst verdict of its checks, and every check with its verdict, value and limit."""
    out: dict[str, tuple[str, list]] = {}
    for check in CHECKS:
        verdict, value, limit = check.verdict(report)
        worst, rows = out.get(check.stage, ("pass", []))
        out[check.stage] = (max(worst, verdict, key=_RANK.__getitem__), [*rows, (check, verdict, value, limit)])
    return out


# --- formatting -----------------------------------------------------------------------------------
def _num(v: object, digits: int | None = None) -> str:
    """A number as people read it: 6,930 not 6.93e+03; 0.86 not 0.8612; — for none."""
    if v is None:
        return "—"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, int):
        return f"{v:,}"
    if v != v:  # NaN
        return "—"
    if digits is None:
        a = abs(v)
        digits = 0 if a >= 100 else 1 if a >= 10 else 2
    return f"{v:,.{digits}f}"


def _limit(v: float) -> str:
    """A threshold as stated: 5 mm, 0.5 mm, 121 (no trailing zeros)."""
    return f"{v:,.0f}" if float(v).is_integer() else f"{v:g}"


def _with_unit(value: str, unit: str) -> str:
    return value if not unit else f"{value}°" if unit == "°" else f"{value} {unit}"


def _esc(text: object) -> str:
    return html.escape(str(text))


def _rows(rows: list[tuple[str, str]]) -> str:
    return "<table class=facts>" + "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in rows) \
        + "</table>"


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figure(out: Path, name: str, caption: str) -> str:
    return (f'<figure><img src="{_data_uri(out / name)}" alt="{_esc(caption)}">'
            f"<figcaption>{_esc(caption)} <span class=file>({_esc(name)})</span></figcaption></figure>")


# --- the page -----------------------------------------------------------------------------------
def _summary(report: dict) -> str:
    verdicts = stage_verdicts(report)
    rows = []
    for stage, (verdict, checks) in verdicts.items():
        items = "".join(
            f"<li class={v.replace(' ', '-')}>{_esc(c.label)}: <b>{_esc(_with_unit(_num(val), c.unit))}</b> "
            f"(threshold {'=' if c.equal else '≤'} {_esc(_with_unit(_limit(lim), c.unit))})"
            f"{' — <a href=#failing>explained below</a>' if v == 'warn' else ''}</li>"
            for c, v, val, lim in checks)
        rows.append(f"<tr><th>{_esc(STAGE_TITLES[stage])}</th><td><span class='badge {verdict.replace(' ', '-')}'>"
                    f"{_esc(verdict)}</span></td><td><ul>{items}</ul></td></tr>")
    worst = max((v for v, _ in verdicts.values()), key=_RANK.__getitem__)
    headline = {"pass": "Every stage passes its thresholds.",
                "warn": "Every stage passes; some figures need a look (marked warn, explained below).",
                "fail": "Some stage fails its thresholds (marked fail).",
                "not measured": "Some figures were not measured."}[worst]
    return (f"<section id=summary><h2>Summary</h2><p class=headline>{headline}</p>"
            "<table class=verdicts><tr><th>stage</th><th>verdict</th><th>checked against</th></tr>"
            + "".join(rows) + "</table></section>")


def _video(report: dict, files: dict) -> str:
    v = report["video"]
    name = files["video"]
    mime = video_format(Path(name)).mime
    w, h = (int(x) for x in str(v["size"]).split("x"))
    return (f"<section id=preview><h2>Preview</h2><video id=preview-video controls muted playsinline loop "
            f'preload=auto width={w} height={h}><source src="{_esc(name)}" type="{_esc(mime)}">'
            f'Your browser cannot play {_esc(name)}: <a href="{_esc(name)}">download it</a>.</video>'
            f"<p class=caption>Left: the capture's markers (coloured by their distance from the fitted model: "
            f"green ≤ 20 mm, yellow ≤ 40 mm, red beyond) and the fitted skeleton. Right: the retargeted "
            f"character. {_num(v['frames'])} frames at {_num(float(v['fps']), 0)} frames per second, "
            f"{_esc(v['size'])} pixels (<a href=\"{_esc(name)}\">{_esc(name)}</a>).</p></section>")


def _capture(r: dict) -> list[tuple[str, str]]:
    c = r["capture"]
    a = c.get("artifacts") or {}
    rows = [("file", c["file"]),
            ("length", f"{_num(c['frames'])} frames at {_num(float(c['rate']), 0)} Hz "
                       f"({_num(c['frames'] / c['rate'], 1)} s)"),
            ("markers", _num(c["markers"])),
            ("missing samples", f"{_num(100 * c['missing_fraction'], 1)} %")]
    plain = {"noise_sigma_mm": ("noise, σ per coordinate", "mm"), "gap_fraction": ("gaps", "% of samples"),
             "swaps": ("label swaps put in", ""), "spikes": ("spikes put in", ""),
             "soft_tissue_rms_mm": ("soft-tissue wobble, RMS", "mm")}
    for key, (label, unit) in plain.items():
        if key in a:
            value = 100 * a[key] if unit.startswith("%") else a[key]
            rows.append((label, _with_unit(_num(value), unit)))
    return rows


def _sections(r: dict) -> list[tuple[str, str, list[tuple[str, str]]]]:
    cal, fit, tr, k = r["calibration"], r["fit"], r["transfer"], r["keys"]
    seg, off = cal["segment_length_error_mm"], cal["marker_offset_error_mm"]
    thr = fit.get("thresholds_mm", {"rms": 20.0, "max": 40.0})
    share = 100 * fit["failing_frames"] / max(fit["frames"], 1)
    return [
        ("capture", "Capture (synthetic, with the ground truth kept)", _capture(r)),
        ("calibration", "Calibration against the truth", [
            ("segment lengths: error, median / largest", f"{_num(seg['median'])} / {_num(seg['max'])} mm"),
            ("marker offsets: error, median / largest", f"{_num(off['median'])} / {_num(off['max'])} mm"),
            ("marker error left by the calibration, RMS", _with_unit(_num(cal.get("residual_rms_mm")), "mm")),
            ("warnings", "; ".join(cal.get("warnings") or []) or "none")]),
        ("fit", "Marker IK against the truth", [
            ("marker error, RMS: mean / worst frame",
             f"{_num(fit['marker_rms_mm']['mean'])} / {_num(fit['marker_rms_mm']['max'])} mm"),
            ("largest single-marker error", _with_unit(_num(fit["marker_max_mm"]), "mm")),
            ("joint angles: mean error", _with_unit(_num(fit["joint_angle_error_deg_mean"]), "°")),
            ("joint centres: mean error", _with_unit(_num(fit["joint_centre_error_mm_mean"]), "mm")),
            ("speed", f"{_num(fit['frames_per_second'])} frames per second"),
            (f"frames over the thresholds (RMS {_limit(thr['rms'])} mm, largest error {_limit(thr['max'])} mm)",
             f"{_num(fit['failing_frames'])} of {_num(fit['frames'])} ({_num(share, 1)} %), "
             f"in {_num(fit.get('failing_runs', 0))} run(s)"),
            ("joint-limit violations in the written BVH", _num(fit["limit_violations_in_written_bvh"]))]),
        ("transfer", "Retargeting to the character", [
            ("foot skating per contact phase: mean / largest",
             f"{_num(tr.get('foot_skating_mm'))} / {_num(tr.get('foot_skating_max_mm'))} mm"),
            ("foot skating of a plain rotation copy (for comparison)",
             _with_unit(_num(tr.get("foot_skating_naive_mm")), "mm")),
            ("contact phases", _num(tr.get("contact_phases"))),
            ("floor penetration", _with_unit(_num(tr.get("floor_penetration_mm")), "mm")),
            ("joint-limit violations", _num(tr.get("limit_violations"))),
            ("jitter: mean angular acceleration, retargeted / plain copy",
             f"{_num(tr.get('jitter'))} / {_num(tr.get('jitter_naive'))} rad/s²")]),
        ("keys", "Keyframes (glTF)", [
            ("keys", f"{_num(k['keys'])} for {_num(k['frames'])} frames ({_num(100 * k['ratio'], 1)} %)"),
            ("joint error of the keyed motion: largest / mean",
             f"{_num(k['max_error_mm'])} / {_num(k['mean_error_mm'])} mm"),
            ("tolerance", _with_unit(_num(k.get("tolerance_mm")), "mm"))]),
    ]


def _failing(r: dict, out: Path, plots: dict) -> str:
    fit = r["fit"]
    runs = fit.get("failing") or []
    if not fit["failing_frames"]:
        return "<p>No frame is over the thresholds.</p>"
    thr = fit.get("thresholds_mm", {"rms": 20.0, "max": 40.0})
    def span(a: object, b: object) -> str:
        return f"{a}" if a == b else f"{a}–{b}"

    rows = "".join(
        f"<tr><td>{span(x['first'], x['last'])} ({x['frames']})</td>"
        f"<td>{span(_num(x['start_s'], 2), _num(x['end_s'], 2))}</td>"
        f"<td>{_esc(x['reason'])}</td><td>{_esc(x['marker'])}</td><td>{_num(x['marker_error_mm'])}</td>"
        f"<td>{_esc(x['cause'])}</td></tr>" for x in runs)
    more = fit.get("failing_runs", len(runs)) - len(runs)
    figure = _figure(out, plots["failing_frames"], "the markers furthest from the model; failing frames shaded") \
        if "failing_frames" in plots else ""
    return (f"<h3 id=failing>Failing frames: which, and why</h3><p>A frame fails when its marker RMS is above "
            f"{_limit(thr['rms'])} mm or one marker is more than {_limit(thr['max'])} mm from the fitted model "
            f"(OpenSim's guidance). {_num(fit['failing_frames'])} frames fail, in {_num(fit.get('failing_runs', 0))} "
            f"run(s); the largest runs (frames 0-based):</p><table class=runs><tr><th>frames (count)</th>"
            f"<th>time (s)</th><th>why</th><th>marker</th><th>its error (mm)</th><th>cause, from the truth</th></tr>"
            f"{rows}</table>" + (f"<p>… and {more} smaller run(s).</p>" if more > 0 else "") + figure)


CSS = """
body{font:16px/1.45 system-ui,sans-serif;max-width:1240px;margin:1.5em auto;padding:0 1em;color:#222}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0} th,td{text-align:left;vertical-align:top;padding:.3em .8em}
table.facts th{font-weight:normal;color:#555;width:30em} table.facts td{font-weight:600}
table.verdicts td,table.verdicts th,table.runs td,table.runs th{border-bottom:1px solid #e4e4e4}
table.verdicts ul{margin:0;padding-left:1.1em} li.warn{color:#8a5a00} li.fail{color:#a00}
.badge{display:inline-block;padding:.1em .7em;border-radius:1em;font-weight:700;color:#fff;background:#888}
.badge.pass{background:#2a7d3a} .badge.warn{background:#c98a00} .badge.fail{background:#b02020}
.headline{font-size:1.15em;font-weight:600}
video,figure img{width:100%;height:auto;display:block;background:#000}
figure{margin:1em 0} figcaption,.caption{color:#555;font-size:.92em} .file{color:#999}
"""


def demo_html(report: dict, plots: dict, files: dict, out: Path) -> str:
    """The report as one self-contained HTML page (the video beside it in ``out``)."""
    stills = [(name, label) for name, label in (("still_start.png", "start"), ("still_middle.png", "middle"),
                                                ("still_end.png", "end")) if name in files]
    parts = [f"<!doctype html><html lang=en><meta charset=utf-8><title>retarget demo: quality report</title>"
             f"<style>{CSS}</style><h1>retarget demo: quality report</h1>"
             f"<p>{_esc(report['options']['motion'])} on a synthetic subject, from markers to a retargeted "
             f"character; every figure is compared with the ground truth the synthesis kept. Raw figures: "
             f'<a href="report.json">report.json</a>.</p>', _summary(report), _video(report, files)]
    plot_captions = {"segments": "segment lengths, true and calibrated", "fit_residuals": "marker error per frame",
                     "per_marker": "marker error per marker", "joint_error": "joint-angle error per degree of freedom",
                     "keys": "the keyed motion's error and the keys"}
    in_section = {"calibration": ["segments"], "fit": ["fit_residuals", "per_marker", "joint_error"],
                  "keys": ["keys"]}
    for key, title, rows in _sections(report):
        body = _rows(rows)
        if key == "fit":
            body += _figure(out, plots["fit_residuals"], plot_captions["fit_residuals"]) if "fit_residuals" in plots \
                else ""
            body += _failing(report, out, plots)
            names = in_section["fit"][1:]
        else:
            names = in_section.get(key, [])
        body += "".join(_figure(out, plots[n], plot_captions[n]) for n in names if n in plots)
        parts.append(f"<section id={key}><h2>{_esc(title)}</h2>{body}</section>")
    parts.append("<section id=stills><h2>Stills from the preview</h2>"
                 + "".join(_figure(out, files[n], f"{label} of the clip") for n, label in stills) + "</section>")
    secs = report.get("stage_seconds", {})
    parts.append("<section id=time><h2>Time per stage</h2>"
                 + _rows([(k, f"{_num(float(v), 1)} s") for k, v in secs.items()]) + "</section></html>")
    return "".join(parts)


def summary_text(out: Path, r: dict) -> str:
    """The lines ``retarget demo`` prints: one per stage, each against the truth, and the verdicts."""
    f, c, t, k = r["fit"], r["calibration"], r["transfer"], r["keys"]
    verdicts = ", ".join(f"{stage} {v}" for stage, (v, _) in stage_verdicts(r).items())
    seg, off = c["segment_length_error_mm"], c["marker_offset_error_mm"]
    return "\n".join([
        f"demo written to {out}/",
        f"  calibration: segment lengths off by {seg['median']:.1f} mm median ({seg['max']:.1f} max), "
        f"marker offsets {off['median']:.1f} mm median",
        f"  fit: marker RMS {f['marker_rms_mm']['mean']:.1f} mm mean, joint angles "
        f"{f['joint_angle_error_deg_mean']:.2f}° and joint centres {f['joint_centre_error_mm_mean']:.1f} mm "
        f"from the truth, {f['frames_per_second']:.0f} frames/s; {f['failing_frames']} frames over the thresholds",
        f"  transfer: foot skating {_num(t['foot_skating_mm'])} mm (plain copy {_num(t['foot_skating_naive_mm'])} "
        f"mm), penetration {_num(t['floor_penetration_mm'])} mm, {t['limit_violations']} limit violations",
        f"  keys: {k['keys']} of {k['frames']} frames ({100 * k['ratio']:.1f} %), max error {k['max_error_mm']:.1f} mm",
        f"  video: {r['video']['file']} ({r['video']['frames']} frames); report: report.html",
        f"  verdicts: {verdicts}",
    ])
