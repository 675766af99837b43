"""The main job as functions: capture → calibrate → fit → transfer → keys → preview.

Each stage is a plain function over library objects, used by ``retarget demo`` and by the batch
runner (:func:`process_clip`), so both run exactly the same code. Paths in the returned ``outputs``
dicts are relative to the clip folder.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.clean import CleanOptions, clean_trajectories
from mocap.errors import SpecificationError
from mocap.filtering import lowpass_motion
from mocap.io import load, save
from mocap.io.gltf import save_gltf
from mocap.markers import Trajectories
from mocap.markersets import placement_sigma
from mocap.motion import Motion
from mocap.rigs import Rig
from mocap.sample_validity import mask_invalid_samples
from render.clip import ClipRenderer, ClipSpec, Panel, render_video
from render.video import save_png
from retarget.calibration import CalibrationOptions, calibrate, save_subject
from retarget.calibration.posture import rig_reference_posture
from retarget.contacts import contacts_per_foot
from retarget.ik import IKResult, MarkerIK
from retarget.keyframes import KeyframeResult, extract_keyframes
from retarget.motion_transfer import TransferResult, transfer
from retarget.pipeline.resolve import capture_rig, parse_size, resolve_target
from retarget.quality import FIT, KEYS, TRANSFER, quality

__all__ = [
    "LOWPASS_HZ",
    "calibrate_subject",
    "clean_samples",
    "fit_capture",
    "keys_for_motion",
    "keys_for_transfer",
    "model_markers_in_capture_order",
    "process_clip",
    "render_preview",
    "repair_capture",
    "require_samples",
    "smooth_fit",
    "transfer_motion",
    "write_json",
]

Log = Callable[[str], None]

#: Zero-phase low-pass applied to the fitted motion before transfer and keys (0 turns it off).
LOWPASS_HZ = 10.0


def write_json(path: str | Path, data: dict) -> None:
    """JSON with NaN written as null (strict JSON readers reject NaN)."""
    def clean(v):
        if isinstance(v, float) and not np.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        if isinstance(v, np.generic):
            return clean(v.item())
        if isinstance(v, np.ndarray):
            return clean(v.tolist())
        return v

    atomic_write_text(path, json.dumps(clean(data), indent=1, allow_nan=False) + "\n")


def require_samples(traj: Trajectories, source: str | Path) -> Trajectories:
    """``traj`` itself, or a :class:`SpecificationError` naming ``source`` if not one marker has one
    sample: calibration and IK would otherwise "fit" nothing (NaN everywhere, exit 0)."""
    if traj.n_frames == 0 or traj.n_markers == 0 or not np.isfinite(traj.positions).all(axis=-1).any():
        raise SpecificationError(f"{Path(source).name}: no marker has a sample in any of its {traj.n_frames} "
                                 f"frames ({traj.n_markers} markers, all missing): nothing to fit")
    return traj


def calibrate_subject(trial: str | Path | Trajectories, out_json: str | Path, *, rig: str = "human",
                      markerset: str | None = None, report_json: str | Path | None = None,
                      log: Log | None = None) -> dict:
    """Calibrate a subject on ``trial`` and write it to ``out_json``; returns the calibration report."""
    if isinstance(trial, Trajectories):
        traj = trial
    else:
        loaded = load(trial)
        if not isinstance(loaded, Trajectories):
            raise SpecificationError(f"{Path(trial).name}: expected a marker capture (.c3d/.trc)")
        traj = require_samples(loaded, trial)
    traj = clean_samples(traj, log=log)
    template = capture_rig(None, rig, markerset)
    prior = placement_sigma(markerset) if markerset else None
    posture = rig_reference_posture(template.meta, source=rig)
    result = calibrate(traj, template.markers,
                       options=CalibrationOptions(
                           progress=log, reference_posture=posture,
                           offset_prior=CalibrationOptions.offset_prior if prior is None else prior))
    save_subject(result, out_json, sites=template.sites, template_meta=template.meta)
    if report_json:
        write_json(report_json, result.report)
    return result.report


def clean_samples(traj: Trajectories, *, log: Log | None = None) -> Trajectories:
    """``traj`` with samples that are present but not data (exact zeros, frozen values, far from the
    body: :mod:`mocap.sample_validity`) set to missing; ``log`` is told which markers lost how many."""
    masked, validity = mask_invalid_samples(traj)
    if validity.mask.any() and log is not None:
        log(validity.describe())
    return masked


def repair_capture(traj: Trajectories, rig: Rig, *, log: Log | None = None) -> Trajectories:
    """``traj`` with spikes removed and label swaps undone (:func:`mocap.clean.clean_trajectories`,
    segments from the rig's marker set), no gap filled: the IK weights missing markers out, and fills
    measured slightly worse than repairs alone (docs/clean.md)."""
    result = clean_trajectories(traj, marker_set=rig.markers, options=CleanOptions(fill=()))
    if log is not None:
        kinds: dict[str, int] = {}
        for e in result.events:
            kinds[e.kind] = kinds.get(e.kind, 0) + 1
        log("cleaning: " + (", ".join(f"{n} {k}" for k, n in sorted(kinds.items())) or "nothing to repair"))
    return result.trajectories


def fit_capture(traj: Trajectories, rig: Rig, *, source: str | None = None, progress: bool = False,
                log: Log | None = None, repair: bool = False) -> IKResult:
    """Marker IK of a capture on ``rig`` (its skeleton and marker set), after :func:`clean_samples`
    and, with ``repair``, :func:`repair_capture`; returns the IK result."""
    traj = clean_samples(traj, log=log)
    if repair:
        traj = repair_capture(traj, rig, log=log)
    return MarkerIK(rig.markers).solve(traj, progress=progress, source=source)


def smooth_fit(motion: Motion, cutoff_hz: float = LOWPASS_HZ) -> Motion:
    """The fitted motion low-passed (zero phase) before transfer and keys: IK jitter would read as foot
    motion to the contact detector and cost keys. ``cutoff_hz`` ≤ 0 returns it unfiltered; a cut-off
    above 0.45 of the frame rate is lowered to that (the filter needs it below Nyquist)."""
    if not cutoff_hz or cutoff_hz <= 0:
        return motion
    return lowpass_motion(motion, min(float(cutoff_hz), 0.45 * motion.rate))


def transfer_motion(motion: Motion, target: str, *, source_rig: Rig | None = None) -> TransferResult:
    """Retarget ``motion`` onto ``target`` (a built-in rig name, a rig ``.json`` or a target ``.bvh``)."""
    sites = None if source_rig is None else source_rig.sites
    return transfer(motion, resolve_target(target), source_sites=sites)


#: Interpolation of the demo's and the batch's keys: the spline Blender and three.js both play.
KEYS_INTERPOLATION = "spline"


def keys_for_motion(motion: Motion, tolerance_mm: float = 10.0, *, contacts=None,
                    interpolation: str = KEYS_INTERPOLATION) -> KeyframeResult:
    """Pose keyframes within ``tolerance_mm`` on every frame; keys forced where the ``(F, 2)`` foot
    ``contacts`` begin and end (detected when None). The default ``"spline"`` keys play within the bound
    in Blender and three.js alike; ``"cubic"``/``"slerp"`` use the optimal search."""
    return extract_keyframes(motion, tolerance_mm * 1e-3, method="optimal", interpolation=interpolation,
                             contacts="auto" if contacts is None else contacts)


def keys_for_transfer(result: TransferResult, tolerance_mm: float = 10.0) -> KeyframeResult:
    """Keys of a retargeted motion, forced at the contacts the transfer planted (not detected again)."""
    if result.contact_points:
        feet = contacts_per_foot(result.contacts, result.contact_points)
    else:  # an arm: no feet
        feet = np.zeros((result.motion.n_frames, 2), dtype=bool)
    return keys_for_motion(result.motion, tolerance_mm, contacts=feet)


def render_preview(out_mp4: str | Path, *, source: Motion | None = None, markers: Trajectories | None = None,
                   model_markers: np.ndarray | None = None, target: Motion | None = None,
                   size: str = "1280x720", fps: float = 30.0, clip_name: str = "",
                   stills: dict[str, int] | None = None, progress: Callable[[int], None] | None = None) -> dict:
    """Side-by-side preview video (source skeleton + markers | retargeted character); returns written files.

    ``stills`` maps a PNG file name (next to the video) to the output frame to save.
    """
    w, h = parse_size(size)
    panels = []
    if source is not None or markers is not None:
        panels.append(Panel(
            title="capture + fit",
            world_T_joint=None if source is None else source.world_transforms(),
            parents=None if source is None else source.skeleton.parents,
            markers=None if markers is None else markers.positions,
            model_markers=model_markers))
    if target is not None:
        panels.append(Panel(title=f"retargeted: {target.skeleton.name}", world_T_joint=target.world_transforms(),
                            parents=target.skeleton.parents))
    if not panels:
        raise SpecificationError("nothing to render")
    if source is not None:
        rate = source.rate
    elif target is not None:
        rate = target.rate
    else:
        assert markers is not None  # else there is no panel, refused above
        rate = markers.rate
    clip = ClipRenderer(panels, ClipSpec(width=w, height=h, fps=fps, clip_name=clip_name), rate=rate)
    n = render_video(clip, out_mp4, progress=progress)
    written = {"video": Path(out_mp4).name, "video_frames": n}
    for name, frame in (stills or {}).items():
        path = Path(out_mp4).with_name(name)
        save_png(path, clip.render(min(frame, clip.n_frames - 1)))
        written[name] = path.name
    return written


def model_markers_in_capture_order(fit, rig: Rig, traj: Trajectories) -> np.ndarray:
    """Where the fitted model puts each captured marker, ``(F, M_capture, 3)`` metres (NaN if not in the set)."""
    model = rig.markers.positions(fit.q)  # (F, M_set, 3), marker-set order
    out = np.full(traj.positions.shape, np.nan)
    have = fit.match.indices >= 0
    out[:, fit.match.indices[have]] = model[:, have]
    return out


def _mean(values) -> float | None:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else None


def process_clip(job) -> tuple[dict, dict]:
    """Run a batch clip's steps (:class:`retarget.pipeline.batch.ClipJob`); returns ``(outputs, metrics)``.

    Raises :class:`mocap.errors.MocapError` for bad input (the batch records it and goes on).
    """
    out = Path(job.out_dir)
    steps = set(job.steps)
    outputs: dict[str, str] = {}
    metrics: dict[str, float | int | list[str] | None] = {}
    traj = load(job.capture)
    if not isinstance(traj, Trajectories):
        raise SpecificationError(f"{Path(job.capture).name}: expected a marker capture (.c3d/.trc)")
    require_samples(traj, job.capture)
    rig = capture_rig(job.subject, job.option("rig", "human"), job.option("markerset"))
    fit = fit_capture(traj, rig, source=Path(job.capture).name, repair=bool(job.option("clean", False)))
    motion = fit.motion
    fit_report = fit.report()
    fit_report["quality"] = quality(fit_report, FIT)
    if "fit" in steps:
        save(motion, out / "fit.bvh")
        write_json(out / "fit_report.json", fit_report)
        outputs.update(fit_bvh="fit.bvh", fit_report="fit_report.json")
    metrics["marker_rms_mm"] = _mean(fit.marker_rms * 1e3)
    metrics["failing_frames"] = int(len(fit.failing_frames()))
    over = list(fit_report["quality"]["over_threshold"])
    target_motion = None
    tr = None
    motion = smooth_fit(motion, float(job.option("lowpass_hz", LOWPASS_HZ) or 0.0))
    if "transfer" in steps:
        tr = transfer_motion(motion, job.target, source_rig=rig)
        tr.report["quality"] = quality(tr.report, TRANSFER)
        target_motion = tr.motion
        save(target_motion, out / "retargeted.bvh")
        write_json(out / "transfer_report.json", tr.report)
        outputs.update(retargeted_bvh="retargeted.bvh", transfer_report="transfer_report.json")
        metrics["foot_skating_mm"] = tr.report.get("foot_skating_mm")
        over += tr.report["quality"]["over_threshold"]
    if "keys" in steps:
        tolerance_mm = float(job.option("tolerance_mm", 10.0))
        kr = keys_for_transfer(tr, tolerance_mm) if tr is not None else keys_for_motion(motion, tolerance_mm)
        save_gltf(kr.keys, out / "keys.glb")
        keys_report = kr.report()
        keys_report["quality"] = quality(keys_report, KEYS)
        write_json(out / "keys_report.json", keys_report)
        outputs.update(keys_glb="keys.glb", keys_report="keys_report.json")
        metrics["keys_ratio"] = kr.ratio
        over += keys_report["quality"]["over_threshold"]
    if "render" in steps:
        model = model_markers_in_capture_order(fit, rig, traj)
        files = render_preview(out / "preview.mp4", source=fit.motion, markers=traj, model_markers=model,
                               target=target_motion, size=str(job.option("size", "640x360")),
                               clip_name=job.name, stills={"thumbnail.png": 0})
        outputs.update(preview="preview.mp4", thumbnail="thumbnail.png")
        metrics["video_frames"] = files["video_frames"]
    # figures over their thresholds make the clip "suspect" in the batch (retarget.quality)
    metrics["suspect"] = [f"{o['stage']}: {o['text']}" for o in over]
    return outputs, metrics
