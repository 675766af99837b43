"""The demo behind ``retarget demo``: synthetic capture → calibrate → fit → game character → keys → video.

Every stage reports what it measured and, because the capture is synthetic, how far each result is
from the ground truth. The report lands in ``report.json`` and ``report.html`` (plots and stills).
The stages are those of :mod:`retarget.pipeline.stages`, the same functions the batch runner calls.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mocap.atomic import atomic_write_text
from mocap.errors import SpecificationError
from mocap.io import load, save
from mocap.io.gltf import save_gltf
from mocap.kinematics import joint_positions
from mocap.motion import Motion
from mocap.reparametrize import q_for_skeleton
from mocap.rigs import Rig, load_rig, rig_to_dict
from mocap.rotations import wrap_angle
from mocap.synth import (
    ArtifactSpec,
    CaptureSpec,
    MotionSpec,
    SubjectSpec,
    draw_subject_rig,
    synthesize,
)
from retarget.keyframes import save_keyframes_json
from retarget.pipeline import stages
from retarget.pipeline.demo_report import demo_html, plot_png, summary_text

__all__ = ["STAGES", "DemoOptions", "run_demo"]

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
    clean: bool = False


class _Stages:
    """One progress bar per stage on a terminal; plain lines otherwise."""

    def __init__(self, enabled: bool):
        self.tty = enabled and sys.stderr.isatty()
        self.enabled = enabled
        self.times: dict[str, float] = {}

    def run(self, name: str, fn: Callable, *, total: int | None = None):
        t0 = time.perf_counter()
        bar = None
        if self.tty:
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


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(wrap_angle(a)))


def _synthesise(o: DemoOptions, out: Path, rng: np.random.Generator):
    """The true subject, its calibration trial and the motion capture with its truth."""
    subject = draw_subject_rig(SubjectSpec(height_scale=float(rng.uniform(0.93, 1.07)), segment_scale=0.10,
                                           misplace_m=0.015), rng=rng)
    calib, _ = synthesize(CaptureSpec(
        motion=MotionSpec("rom", seconds=o.calibration_seconds, rate=o.rate), subject=subject,
        artifacts=ArtifactSpec(noise_mm=0.7, gap_fraction=0.01, soft_tissue_mm=1.0)), rng=rng)
    capture, truth = synthesize(CaptureSpec(
        motion=MotionSpec(o.motion, seconds=o.seconds, rate=o.rate), subject=subject,
        artifacts=ArtifactSpec.realistic()), rng=rng)
    save(calib, out / "calibration.c3d")
    save(capture, out / f"{o.motion}.c3d")
    truth.save(out / f"{o.motion}_truth.npz")
    stages.write_json(out / "subject_true.json", rig_to_dict(subject.skeleton, subject.markers, subject.sites,
                                                               description="the true synthetic subject"))
    return subject, calib, capture, truth


def _calibration_figures(subject: Rig, fitted: Rig, calib_report: dict) -> dict:
    true_len = subject.skeleton.bone_lengths()
    fit_len = fitted.skeleton.bone_lengths()
    seg_err_mm = np.abs(fit_len - true_len)[subject.skeleton.parents >= 0] * 1e3
    off_err_mm = np.linalg.norm(fitted.markers.offsets - subject.markers.offsets, axis=1) * 1e3
    return {
        "segment_length_error_mm": {"median": float(np.median(seg_err_mm)), "max": float(seg_err_mm.max())},
        "marker_offset_error_mm": {"median": float(np.median(off_err_mm)), "max": float(off_err_mm.max())},
        "residual_rms_mm": calib_report.get("residuals", {}).get("rms_mm"),
        "warnings": calib_report.get("warnings", []),
    }


#: At most this many runs of failing frames are explained one by one in the report (the largest first).
MAX_EXPLAINED_RUNS = 8


def _runs(frames: np.ndarray) -> list[np.ndarray]:
    """Sorted frame numbers ``(N,)`` split into runs of consecutive frames."""
    return np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1) if frames.size else []


def _cause(name: str, run: np.ndarray, truth) -> str:
    """What the synthetic capture's truth says happened to marker ``name`` in the frames ``run``."""
    names = list(truth.marker_names)
    if name not in names:
        return "the marker is not in the truth"
    c = names.index(name)
    if truth.swap_mask[run, c].any():
        for start, stop, a, b in np.asarray(truth.swap_events, dtype=int).reshape(-1, 4):
            if c in (a, b) and start <= run[-1] and stop > run[0]:
                other = names[b if c == a else a]
                return (f"the capture swapped the labels of {name} and {other} in frames {start}-{stop - 1} "
                        "(a label swap put in on purpose: the fit is right not to follow it)")
        return f"the capture carries another marker's trajectory under {name} (a label swap)"
    if truth.spike_mask[run, c].any():
        return f"a single-frame spike on {name} (an outlier put in on purpose)"
    if truth.gap_mask[run, c].all():
        return f"{name} is missing in these frames"
    return f"no artifact on {name} here: the model cannot follow the marker (a fit error)"


def failing_runs(fit, truth) -> list[dict]:
    """The fit's failing frames as runs of consecutive frames, the largest first, each with why it
    fails (which threshold), the marker furthest from the model and what the truth says caused it.

    Frames are 0-based; errors in millimetres; times in seconds.
    """
    o = fit.options
    rms, worst_err = fit.marker_rms, fit.marker_max
    runs = sorted(_runs(np.asarray(fit.failing_frames())), key=len, reverse=True)
    out = []
    for run in runs[:MAX_EXPLAINED_RUNS]:
        why = []
        if np.nanmax(np.nan_to_num(rms[run])) > o.rms_threshold:
            why.append(f"marker RMS above {o.rms_threshold * 1e3:g} mm")
        if np.nanmax(np.nan_to_num(worst_err[run])) > o.max_threshold:
            why.append(f"a marker more than {o.max_threshold * 1e3:g} mm from the model")
        if not why:
            why.append("not solved (too few markers)")
        res = np.nan_to_num(fit.residuals[run])  # (n, M) metres
        j = int(np.argmax(res.max(axis=0)))
        name = fit.marker_names[j]
        out.append({"first": int(run[0]), "last": int(run[-1]), "frames": len(run),
                    "start_s": float(run[0] / fit.motion.rate), "end_s": float(run[-1] / fit.motion.rate),
                    "reason": " and ".join(why), "marker": name, "marker_error_mm": float(res[:, j].max() * 1e3),
                    "cause": _cause(name, run, truth)})
    return out


def _fit_figures(fit, fitted: Rig, truth, written_bvh: Path) -> tuple[dict, np.ndarray]:
    """The fit against the truth, and the joint-angle errors ``(F, D − 6)`` degrees (for the plot)."""
    written = load(written_bvh, units="cm")
    assert isinstance(written, Motion)  # a .bvh loads as a Motion
    q_written = q_for_skeleton(written, fitted.skeleton)
    # BVH stores degrees with 6 decimals: allow that rounding when checking the limits
    violations = fitted.skeleton.limit_violations(q_written, tol=1e-6)
    angle_err = _wrap_deg(fit.q[:, 6:] - truth.q[:, 6:])
    jc_err_mm = np.linalg.norm(joint_positions(fitted.skeleton, fit.q) - truth.joint_positions, axis=-1) * 1e3
    rms_mm = fit.marker_rms * 1e3
    return {
        "marker_rms_mm": {"mean": float(np.nanmean(rms_mm)), "max": float(np.nanmax(rms_mm))},
        "marker_max_mm": float(np.nanmax(fit.marker_max * 1e3)),
        "joint_angle_error_deg_mean": float(angle_err.mean()),
        "joint_centre_error_mm_mean": float(jc_err_mm.mean()),
        "frames_per_second": fit.frames_per_second,
        "frames": int(fit.n_frames),
        "failing_frames": int(len(fit.failing_frames())),
        "failing_runs": len(_runs(np.asarray(fit.failing_frames()))),
        "failing": failing_runs(fit, truth),
        "thresholds_mm": {"rms": fit.options.rms_threshold * 1e3, "max": fit.options.max_threshold * 1e3},
        "limit_violations_in_written_bvh": violations,
    }, angle_err


def _plots(out: Path, fit, angle_err: np.ndarray, subject: Rig, fitted: Rig, kr, target_rate: float,
           tolerance_mm: float, truth) -> dict:
    plots = {}
    t = np.arange(fit.n_frames) / fit.motion.rate
    thr = (fit.options.rms_threshold * 1e3, fit.options.max_threshold * 1e3)

    failing = _runs(np.asarray(fit.failing_frames()))

    def shade(ax):
        for k, run in enumerate(failing):
            ax.axvspan(t[run[0]], t[run[-1]] + 1 / fit.motion.rate, color="red", alpha=0.12, lw=0,
                       label="failing frames" if k == 0 else None)

    def rms_plot(ax):
        shade(ax)
        ax.plot(t, fit.marker_rms * 1e3, label="marker RMS")
        ax.plot(t, fit.marker_max * 1e3, label="largest marker error", alpha=0.7)
        ax.axhline(thr[0], color="orange", ls="--", label=f"RMS threshold {thr[0]:.0f} mm")
        ax.axhline(thr[1], color="red", ls="--", label=f"largest-error threshold {thr[1]:.0f} mm")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("marker error (mm)")
        ax.set_title("Marker IK: distance of the measured markers from the fitted model, per frame")

    plots["fit_residuals"] = plot_png(out / "plot_fit_residuals.png", rms_plot)
    culprits = list(dict.fromkeys(r["marker"] for r in failing_runs(fit, truth)))[:4]

    def failing_plot(ax):
        shade(ax)
        for name in culprits:
            ax.plot(t, fit.residuals[:, fit.marker_names.index(name)] * 1e3, label=name)
        ax.axhline(thr[1], color="red", ls="--", label=f"largest-error threshold {thr[1]:.0f} mm")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("marker error (mm)")
        ax.set_title("Why frames fail: the markers furthest from the model in the failing frames")

    if culprits:
        plots["failing_frames"] = plot_png(out / "plot_failing_frames.png", failing_plot)
    per_marker = np.sqrt(np.nanmean(fit.residuals ** 2, axis=0)) * 1e3

    def marker_plot(ax):
        ax.bar(range(len(per_marker)), per_marker)
        ax.set_xticks(range(len(per_marker)), fit.marker_names, rotation=90, fontsize=8)
        ax.set_ylabel("RMS error (mm)")
        ax.set_title("Marker IK: RMS distance from the model, per marker")

    plots["per_marker"] = plot_png(out / "plot_per_marker.png", marker_plot)

    def joint_plot(ax):
        per_dof = angle_err.mean(axis=0)
        ax.bar(range(per_dof.size), per_dof)
        ax.set_xticks(range(per_dof.size), fitted.skeleton.dof_names[6:], rotation=90, fontsize=7)
        ax.set_ylabel("mean error (degrees)")
        ax.set_title("Marker IK: joint-angle error against the ground truth, per degree of freedom")

    plots["joint_error"] = plot_png(out / "plot_joint_error.png", joint_plot)
    true_len, fit_len = subject.skeleton.bone_lengths(), fitted.skeleton.bone_lengths()
    names = subject.skeleton.joint_names

    def calib_plot(ax):
        idx = np.flatnonzero(subject.skeleton.parents >= 0)
        ax.bar(np.arange(idx.size) - 0.2, true_len[idx] * 100, 0.4, label="truth")
        ax.bar(np.arange(idx.size) + 0.2, fit_len[idx] * 100, 0.4, label="calibrated")
        ax.set_xticks(range(idx.size), [names[i] for i in idx], rotation=90, fontsize=8)
        ax.set_ylabel("length (cm)")
        ax.set_title("Calibration: segment lengths, true and calibrated")

    plots["segments"] = plot_png(out / "plot_segments.png", calib_plot)

    def keys_plot(ax):
        tt = np.arange(kr.frame_errors.size) / target_rate
        ax.plot(tt, kr.frame_errors * 1e3, label="error of the keyed motion (worst joint)")
        ax.axhline(tolerance_mm, color="red", ls="--", label=f"tolerance {tolerance_mm:g} mm")
        ax.plot(kr.keys.frames / target_rate, np.zeros(kr.n_keys), "k|", ms=10, label="a key")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("joint position error (mm)")
        ax.set_title(f"Keyframes: {kr.n_keys} keys for {kr.keys.n_frames} frames")

    plots["keys"] = plot_png(out / "plot_keys.png", keys_plot)
    return plots


def run_demo(out_dir: str | Path, options: DemoOptions = DemoOptions()) -> dict:
    """Run the demo into ``out_dir``; returns the report dict (with a ``text`` summary)."""
    o = options
    if o.seconds <= 0 or o.calibration_seconds <= 0:
        raise SpecificationError("seconds must be positive")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    st = _Stages(o.progress)
    rng = np.random.default_rng(o.seed)
    report: dict = {"options": {k: getattr(o, k) for k in o.__dataclass_fields__}}

    subject, calib, capture, truth = st.run("synthesise", lambda tick: _synthesise(o, out, rng))
    report["capture"] = {"file": f"{o.motion}.c3d", "frames": capture.n_frames, "rate": capture.rate,
                         "markers": capture.n_markers,
                         "missing_fraction": float(np.isnan(capture.positions[..., 0]).mean()),
                         "artifacts": truth.artifact_summary() if hasattr(truth, "artifact_summary") else {}}

    def calibrate_stage(tick):
        rep = stages.calibrate_subject(calib, out / "subject.json", report_json=out / "calibration_report.json")
        return rep, load_rig(str(out / "subject.json"))

    calib_report, fitted = st.run("calibrate", calibrate_stage)
    report["calibration"] = _calibration_figures(subject, fitted, calib_report)

    def fit_stage(tick):
        res = stages.fit_capture(capture, fitted, source=f"{o.motion}.c3d", repair=o.clean)
        save(res.motion, out / f"{o.motion}_fit.bvh")
        stages.write_json(out / "fit_report.json", res.report())
        return res

    fit = st.run("fit", fit_stage)
    report["fit"], angle_err = _fit_figures(fit, fitted, truth, out / f"{o.motion}_fit.bvh")
    stem = f"{o.motion}_{Path(o.target).stem}"

    def transfer_stage(tick):
        tr = stages.transfer_motion(stages.smooth_fit(fit.motion), o.target, source_rig=fitted)
        save(tr.motion, out / f"{stem}.bvh")
        stages.write_json(out / "transfer_report.json", tr.report)
        return tr

    tr = st.run("transfer", transfer_stage)
    report["transfer"] = {k: tr.report.get(k) for k in ("foot_skating_mm", "foot_skating_max_mm",
                                                         "foot_skating_naive_mm", "contact_phases",
                                                         "floor_penetration_mm", "limit_violations", "jitter",
                                                         "jitter_naive")}

    def keys_stage(tick):
        kr = stages.keys_for_transfer(tr, o.tolerance_mm)
        save_gltf(kr.keys, out / f"{stem}.gltf")
        save_gltf(kr.keys, out / f"{stem}.glb")
        save_keyframes_json(kr.keys, out / f"{stem}_keys.json", report=kr.report())
        stages.write_json(out / "keys_report.json", kr.report())
        return kr

    kr = st.run("keys", keys_stage)
    report["keys"] = {k: kr.report()[k] for k in ("frames", "keys", "ratio", "max_error_mm", "mean_error_mm",
                                                  "tolerance_mm")}
    n_video = int(np.floor((capture.n_frames - 1) / capture.rate * o.fps)) + 1

    def render_stage(tick):
        model = stages.model_markers_in_capture_order(fit, fitted, capture)
        return stages.render_preview(out / "preview.mp4", source=fit.motion, markers=capture, model_markers=model,
                                     target=tr.motion, size=o.size, fps=o.fps, clip_name=f"demo {o.motion}",
                                     stills={"still_start.png": 0, "still_middle.png": n_video // 2,
                                             "still_end.png": n_video - 1}, progress=tick)

    files = st.run("render", render_stage, total=n_video)
    report["video"] = {"file": "preview.mp4", "frames": files["video_frames"], "expected_frames": n_video,
                       "size": o.size, "fps": o.fps}

    def report_stage(tick):
        plots = _plots(out, fit, angle_err, subject, fitted, kr, tr.motion.rate, o.tolerance_mm, truth)
        report["plots"] = plots
        report["stage_seconds"] = {k: round(v, 2) for k, v in st.times.items()}
        stages.write_json(out / "report.json", report)
        atomic_write_text(out / "report.html", demo_html(report, plots, files, out))

    st.run("report", report_stage)
    report["text"] = summary_text(out, report)
    return report
