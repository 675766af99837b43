"""The demo behind ``retarget demo``: synthetic capture → calibrate → fit → game character → keys → video.

Every stage reports what it measured and, because the capture is synthetic, how far each result is
from the ground truth. The report lands in ``report.json`` and ``report.html`` (plots and stills).
"""

from __future__ import annotations

import html
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mocap.errors import SpecificationError

__all__ = ["DemoOptions", "run_demo"]

STAGES = ("synthesise", "calibrate", "fit", "transfer", "keys", "render", "report")


@dataclass(frozen=True)
class DemoOptions:
    motion: str = "walk"
    seconds: float = 8.0
    rate: float = 120.0
    target: str = "game"
    size: str = "1280x720"
    fps: float = 30.0
    seed: int = 0
    calibration_seconds: float = 20.0
    tolerance_mm: float = 10.0
    progress: bool = True


class _Stages:
    """One progress bar per stage on a terminal; plain lines otherwise."""

    def __init__(self, enabled: bool):
        import sys

        self.tty = enabled and sys.stderr.isatty()
        self.enabled = enabled
        self.times: dict[str, float] = {}

    def run(self, name: str, fn: Callable, *, total: int | None = None):
        import sys

        t0 = time.perf_counter()
        bar = None
        if self.tty:
            from tqdm import tqdm

            bar = tqdm(total=total, desc=f"{name:<10}", unit="frame" if total else "it", leave=True,
                       bar_format=None if total else "{desc}: {elapsed}")
        elif self.enabled:
            print(f"[demo] {name} ...", file=sys.stderr, flush=True)

        def tick(n: int = 1) -> None:
            if bar is not None and total:
                bar.update(n)

        try:
            out = fn(tick)
        finally:
            if bar is not None:
                bar.close()
        self.times[name] = time.perf_counter() - t0
        return out


def _plot(path: Path, draw: Callable) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 3.2), dpi=110)
    draw(ax)
    fig.tight_layout()
    from mocap.atomic import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path.name


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs((a + np.pi) % (2 * np.pi) - np.pi))


def run_demo(out_dir: str | Path, options: DemoOptions = DemoOptions()) -> dict:
    """Run the demo into ``out_dir``; returns the report dict (with a ``text`` summary)."""
    from mocap.io import load, save
    from mocap.io.gltf import save_gltf
    from mocap.kinematics import joint_positions
    from mocap.rigs import load_rig
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, SubjectSpec, draw_subject_rig, synthesize
    from retarget import pipeline

    o = options
    if o.seconds <= 0 or o.calibration_seconds <= 0:
        raise SpecificationError("seconds must be positive")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = _Stages(o.progress)
    rng = np.random.default_rng(o.seed)
    report: dict = {"options": {k: getattr(o, k) for k in o.__dataclass_fields__}}

    # 1. synthesise -------------------------------------------------------------------------------
    def synthesise(tick):
        subject = draw_subject_rig(SubjectSpec(height_scale=float(rng.uniform(0.93, 1.07)), segment_scale=0.10,
                                               misplace_m=0.015), rng=rng)
        calib, calib_truth = synthesize(CaptureSpec(
            motion=MotionSpec("rom", seconds=o.calibration_seconds, rate=o.rate), subject=subject,
            artifacts=ArtifactSpec(noise_mm=0.7, gap_fraction=0.01, soft_tissue_mm=1.0)), rng=rng)
        walk, truth = synthesize(CaptureSpec(
            motion=MotionSpec(o.motion, seconds=o.seconds, rate=o.rate), subject=subject,
            artifacts=ArtifactSpec.realistic()), rng=rng)
        save(calib, out / "calibration.c3d")
        save(walk, out / f"{o.motion}.c3d")
        truth.save(out / f"{o.motion}_truth.npz")
        from mocap.rigs import rig_to_dict

        pipeline.write_json(out / "subject_true.json", rig_to_dict(subject.skeleton, subject.markers, subject.sites,
                                                                     description="the true synthetic subject"))
        return subject, calib, walk, truth

    subject, calib, capture, truth = st.run("synthesise", synthesise)
    report["capture"] = {"file": f"{o.motion}.c3d", "frames": capture.n_frames, "rate": capture.rate,
                         "markers": capture.n_markers,
                         "missing_fraction": float(np.isnan(capture.positions[..., 0]).mean()),
                         "artifacts": truth.artifact_summary() if hasattr(truth, "artifact_summary") else {}}

    # 2. calibrate --------------------------------------------------------------------------------
    def calibrate_stage(tick):
        rep = pipeline.calibrate_subject(calib, out / "subject.json", report_json=out / "calibration_report.json")
        return rep, load_rig(str(out / "subject.json"))

    calib_report, fitted = st.run("calibrate", calibrate_stage)
    true_len = subject.skeleton.bone_lengths()
    fit_len = fitted.skeleton.bone_lengths()
    names = subject.skeleton.joint_names
    seg_err_mm = np.abs(fit_len - true_len)[subject.skeleton.parents >= 0] * 1e3
    off_err_mm = np.linalg.norm(fitted.markers.offsets - subject.markers.offsets, axis=1) * 1e3
    report["calibration"] = {
        "segment_length_error_mm": {"median": float(np.median(seg_err_mm)), "max": float(seg_err_mm.max())},
        "marker_offset_error_mm": {"median": float(np.median(off_err_mm)), "max": float(off_err_mm.max())},
        "residual_rms_mm": calib_report.get("residuals", {}).get("rms_mm"),
        "warnings": calib_report.get("warnings", []),
    }

    # 3. fit --------------------------------------------------------------------------------------
    def fit_stage(tick):
        res = pipeline.fit_capture(capture, fitted, source=f"{o.motion}.c3d")
        save(res.motion, out / f"{o.motion}_fit.bvh")
        pipeline.write_json(out / "fit_report.json", res.report())
        return res

    fit = st.run("fit", fit_stage)
    from mocap.reparametrize import q_for_skeleton

    written = load(out / f"{o.motion}_fit.bvh", units="cm")
    q_written = q_for_skeleton(written, fitted.skeleton)
    # BVH stores degrees with 6 decimals: allow that rounding when checking the limits
    violations = fitted.skeleton.limit_violations(q_written, tol=1e-6)
    angle_err = _wrap_deg(fit.q[:, 6:] - truth.q[:, 6:])
    jc_true = truth.joint_positions
    jc_fit = joint_positions(fitted.skeleton, fit.q)
    jc_err_mm = np.linalg.norm(jc_fit - jc_true, axis=-1) * 1e3
    rms_mm = fit.marker_rms * 1e3
    report["fit"] = {
        "marker_rms_mm": {"mean": float(np.nanmean(rms_mm)), "max": float(np.nanmax(rms_mm))},
        "marker_max_mm": float(np.nanmax(fit.marker_max * 1e3)),
        "joint_angle_error_deg_mean": float(angle_err.mean()),
        "joint_centre_error_mm_mean": float(jc_err_mm.mean()),
        "frames_per_second": fit.frames_per_second,
        "failing_frames": int(len(fit.failing_frames())),
        "limit_violations_in_written_bvh": violations,
    }

    # 4. transfer ---------------------------------------------------------------------------------
    def transfer_stage(tick):
        from retarget.smoothing import lowpass_motion

        source = lowpass_motion(fit.motion, pipeline.LOWPASS_HZ)  # IK jitter off before contacts/keys
        tr = pipeline.transfer_motion(source, o.target, source_rig=fitted)
        save(tr.motion, out / f"{o.motion}_{Path(o.target).stem}.bvh")
        pipeline.write_json(out / "transfer_report.json", tr.report)
        return tr

    tr = st.run("transfer", transfer_stage)
    report["transfer"] = {k: tr.report.get(k) for k in ("foot_skating_mm", "foot_skating_naive_mm",
                                                         "floor_penetration_mm", "limit_violations", "jitter")}

    # 5. keys -------------------------------------------------------------------------------------
    def keys_stage(tick):
        kr = pipeline.keys_for_motion(tr.motion, o.tolerance_mm)
        stem = f"{o.motion}_{Path(o.target).stem}"
        save_gltf(kr.keys, out / f"{stem}.gltf")
        save_gltf(kr.keys, out / f"{stem}.glb")
        from retarget.keyframes import save_keyframes_json

        save_keyframes_json(kr.keys, out / f"{stem}_keys.json", report=kr.report())
        pipeline.write_json(out / "keys_report.json", kr.report())
        return kr

    kr = st.run("keys", keys_stage)
    report["keys"] = {k: kr.report()[k] for k in ("frames", "keys", "ratio", "max_error_mm", "mean_error_mm")}

    # 6. render -----------------------------------------------------------------------------------
    n_video = int(np.floor((capture.n_frames - 1) / capture.rate * o.fps)) + 1

    def render_stage(tick):
        model = pipeline.model_markers_in_capture_order(fit, fitted, capture)
        return pipeline.render_preview(out / "preview.mp4", source=fit.motion, markers=capture, model_markers=model,
                                       target=tr.motion, size=o.size, fps=o.fps, clip_name=f"demo {o.motion}",
                                       stills={"still_start.png": 0, "still_middle.png": n_video // 2,
                                               "still_end.png": n_video - 1}, progress=tick)

    files = st.run("render", render_stage, total=n_video)
    report["video"] = {"file": "preview.mp4", "frames": files["video_frames"], "size": o.size, "fps": o.fps}

    # 7. report -----------------------------------------------------------------------------------
    def report_stage(tick):
        plots = {}
        t = np.arange(capture.n_frames) / capture.rate
        thr = (fit.options.rms_threshold * 1e3, fit.options.max_threshold * 1e3)

        def rms_plot(ax):
            ax.plot(t, rms_mm, label="marker RMS")
            ax.plot(t, fit.marker_max * 1e3, label="largest marker error", alpha=0.7)
            ax.axhline(thr[0], color="orange", ls="--", label=f"RMS threshold {thr[0]:.0f} mm")
            ax.axhline(thr[1], color="red", ls="--", label=f"max threshold {thr[1]:.0f} mm")
            ax.set_xlabel("time (s)"); ax.set_ylabel("mm"); ax.set_title("IK residuals per frame")
            ax.legend(fontsize=7)

        plots["fit_residuals"] = _plot(out / "plot_fit_residuals.png", rms_plot)
        per_marker = np.sqrt(np.nanmean(fit.residuals ** 2, axis=0)) * 1e3

        def marker_plot(ax):
            ax.bar(range(len(per_marker)), per_marker)
            ax.set_xticks(range(len(per_marker)), fit.marker_names, rotation=90, fontsize=6)
            ax.set_ylabel("RMS (mm)"); ax.set_title("IK residual per marker")

        plots["per_marker"] = _plot(out / "plot_per_marker.png", marker_plot)

        def joint_plot(ax):
            per_dof = angle_err.mean(axis=0)
            ax.bar(range(per_dof.size), per_dof)
            ax.set_xticks(range(per_dof.size), fitted.skeleton.dof_names[6:], rotation=90, fontsize=5)
            ax.set_ylabel("deg"); ax.set_title("mean joint-angle error against the ground truth")

        plots["joint_error"] = _plot(out / "plot_joint_error.png", joint_plot)

        def calib_plot(ax):
            idx = np.flatnonzero(subject.skeleton.parents >= 0)
            ax.bar(np.arange(idx.size) - 0.2, true_len[idx] * 100, 0.4, label="truth")
            ax.bar(np.arange(idx.size) + 0.2, fit_len[idx] * 100, 0.4, label="calibrated")
            ax.set_xticks(range(idx.size), [names[i] for i in idx], rotation=90, fontsize=6)
            ax.set_ylabel("cm"); ax.set_title("segment lengths"); ax.legend(fontsize=7)

        plots["segments"] = _plot(out / "plot_segments.png", calib_plot)

        def keys_plot(ax):
            tt = np.arange(kr.frame_errors.size) / tr.motion.rate
            ax.plot(tt, kr.frame_errors * 1e3, label="reconstruction error (worst joint)")
            ax.axhline(o.tolerance_mm, color="red", ls="--", label="tolerance")
            ax.plot(kr.keys.frames / tr.motion.rate, np.zeros(kr.n_keys), "k|", ms=10, label="keys")
            ax.set_xlabel("time (s)"); ax.set_ylabel("mm"); ax.set_title(f"{kr.n_keys} keys of {kr.keys.n_frames} frames")
            ax.legend(fontsize=7)

        plots["keys"] = _plot(out / "plot_keys.png", keys_plot)
        report["plots"] = plots
        report["stage_seconds"] = {k: round(v, 2) for k, v in st.times.items()}
        pipeline.write_json(out / "report.json", report)
        from mocap.atomic import atomic_write_text

        atomic_write_text(out / "report.html", _html(report, plots, files))

    st.run("report", report_stage)
    report["text"] = _summary_text(out, report)
    return report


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


def _html(report: dict, plots: dict, files: dict) -> str:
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


def _summary_text(out: Path, r: dict) -> str:
    f, c, t, k = r["fit"], r["calibration"], r["transfer"], r["keys"]
    return "\n".join([
        f"demo written to {out}/",
        f"  calibration: segment lengths off by {c['segment_length_error_mm']['median']:.1f} mm median "
        f"({c['segment_length_error_mm']['max']:.1f} max), marker offsets {c['marker_offset_error_mm']['median']:.1f} mm median",
        f"  fit: marker RMS {f['marker_rms_mm']['mean']:.1f} mm mean, joint angles {f['joint_angle_error_deg_mean']:.2f}° "
        f"and joint centres {f['joint_centre_error_mm_mean']:.1f} mm from the truth, {f['frames_per_second']:.0f} frames/s",
        f"  transfer: foot skating {_fmt(t['foot_skating_mm'])} mm (plain copy {_fmt(t['foot_skating_naive_mm'])} mm), "
        f"penetration {_fmt(t['floor_penetration_mm'])} mm, {t['limit_violations']} limit violations",
        f"  keys: {k['keys']} of {k['frames']} frames ({100 * k['ratio']:.1f} %), max error {k['max_error_mm']:.1f} mm",
        f"  video: {r['video']['file']} ({r['video']['frames']} frames); report: report.html",
    ])
