"""What the viewer shows: the files it was given, read into actors, and their JSON for the page.

Each motion (BVH, glTF) is an actor: joints, bones (parents), joint positions over frames, the foot
joints and their contacts, and the DOFs the posing solver moves. A marker capture (C3D, TRC) is
overlaid on the first motion (the capture + fit pair) — or is an actor of its own when no motion was
given. Markers are coloured by residual as :mod:`render.colors` does: the distance from each captured
marker to the model marker of the fitted skeleton when the marker set is known (a rig or calibrated
subject JSON among the files, or the built-in rig with the motion's joint names), else each marker's
RMS from a fit report JSON. A report's per-frame marker RMS goes to the HUD.

A motion read from BVH carries no joint limits; when a rig with the same joints is known the motion
is expressed in the rig's DOFs (:func:`mocap.reparametrize.q_for_skeleton`) with the file's bone
offsets, so posing honours the rig's limits — provided the forward kinematics agree (1 µm), else
the file's own skeleton is kept and the actor says so.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.errors import FormatError, MocapError
from mocap.io import load
from mocap.kinematics import joint_positions
from mocap.markers import MarkerSet, Trajectories
from mocap.motion import Motion
from mocap.reparametrize import q_for_skeleton
from mocap.rigs import RIG_NAMES, Rig, load_rig, rig_from_dict
from render.colors import ResidualColors
from retarget.contacts import detect_contacts

__all__ = ["Actor", "Scene", "foot_joints", "load_scene"]

MOTION_EXTS = (".bvh", ".gltf", ".glb")
CAPTURE_EXTS = (".c3d", ".trc")


@dataclass(frozen=True, eq=False)
class Actor:
    """One thing on the stage: a motion (with optional markers) or markers alone.

    motion : the (editable) motion, or None for markers alone
    markers : (F, M, 3) metres at the actor's rate, NaN where missing; marker_names (M,)
    residuals : (F, M) metres (NaN unknown) or None
    rms : (F,) metres from a report, or None
    note : what was assumed (limits from a rig, or why not)
    """

    name: str
    rate: float
    n_frames: int
    motion: Motion | None = None
    markers: np.ndarray | None = None
    marker_names: tuple[str, ...] = ()
    residuals: np.ndarray | None = None
    rms: np.ndarray | None = None
    feet: tuple[int, ...] = ()
    contacts: np.ndarray | None = None
    note: str = ""
    sources: tuple[Path, ...] = field(default=())


@dataclass(frozen=True, eq=False)
class Scene:
    """The actors and the files they came from (the only files the server will send)."""

    actors: tuple[Actor, ...]
    files: tuple[Path, ...]
    colors: ResidualColors = field(default_factory=ResidualColors)


def foot_joints(motion: Motion) -> tuple[int, ...]:
    """Joints near the floor in the zero pose: end effectors in the lowest 10 % of the figure and their parents.

    These are the default pins of a drag and the points whose contacts are shown (toes and ankles for
    a human, the wheels' lowest joints for the car).
    """
    sk = motion.skeleton
    z = _zero_pose_positions(motion)[:, 2]
    height = float(z.max() - z.min())
    low = [j for j in sk.end_effectors if z[j] - z.min() <= 0.1 * height]
    feet = set(low)
    for j in low:
        p = int(sk.parents[j])
        if p >= 0 and p not in sk.roots and z[p] - z.min() <= 0.2 * height:
            feet.add(p)
    return tuple(sorted(feet))


def _zero_pose_positions(motion: Motion) -> np.ndarray:
    sk = motion.skeleton
    return joint_positions(sk, sk.clip_to_limits(sk.zero_pose()[0]))


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise FormatError(path, None, f"cannot read JSON: {exc}") from None
    if not isinstance(data, dict):
        raise FormatError(path, None, "expected a JSON object (a fit report or a rig/subject)")
    return data


def _with_rig(motion: Motion, rig: Rig) -> tuple[Motion, str]:
    """The motion in the rig's DOFs (limits) with the file's offsets, if the FK agrees; else as read."""
    sk = rig.skeleton
    try:
        offsets = np.array([motion.skeleton.offsets[motion.skeleton.joint_index(n)] for n in sk.joint_names])
        # the roots keep the rig's offset: their position channels carry the translation (BVH REPLACE
        # convention), so the root DOFs mean what they mean in the rig
        offsets[sk.roots] = sk.offsets[sk.roots]
        edit = sk.with_offsets(offsets)
        q = q_for_skeleton(motion, edit)
    except MocapError as exc:
        return motion, f"joint limits not known ({exc}); the file's channels are unbounded"
    mine = Motion(edit, q, motion.rate, dict(motion.meta))
    theirs = motion.joint_positions()[:, [motion.skeleton.joint_index(n) for n in sk.joint_names]]
    if not np.allclose(mine.joint_positions(), theirs, atol=1e-6, rtol=0):
        return motion, f"the rig {sk.name!r} does not reproduce the file's poses; its limits are not used"
    violations = sk.limit_violations(q)
    note = f"joint limits of rig {sk.name!r}"
    if violations:
        note += f" ({violations} values of the file are outside them and are clipped when posed)"
    return mine, note


def _rig_for(motion: Motion, rigs: list[Rig]) -> Rig | None:
    names = set(motion.skeleton.joint_names)
    for rig in rigs:
        if set(rig.skeleton.joint_names) <= names:
            return rig
    for name in RIG_NAMES:
        rig = load_rig(name)
        # a BVH the project wrote holds the rig's joints and an End Site tip per rotating leaf
        if set(rig.skeleton.joint_names) <= names and len(names) <= 2 * rig.skeleton.n_joints:
            return rig
    return None


#: a fit report's per-frame RMS (F,) metres or None, and per-marker RMS by name (metres)
_Report = tuple[np.ndarray | None, dict[str, float]]


def _report_arrays(report: dict, path: Path) -> _Report:
    """Per-frame RMS ``(F,)`` metres and per-marker RMS (metres by name) of a fit/calibration report."""
    per_frame = report.get("marker_rms_mm", report.get("per_frame_rms_mm"))
    if per_frame is None and isinstance(report.get("residuals"), dict):
        per_frame = report["residuals"].get("per_frame_rms_mm")
    rms = None
    if isinstance(per_frame, list):
        rms = np.array([np.nan if v is None else float(v) for v in per_frame]) / 1000.0
    per_marker = report.get("per_marker_rms_mm", {})
    if not isinstance(per_marker, dict):
        raise FormatError(path, "per_marker_rms_mm", "expected an object of marker names")
    return rms, {str(k): float(v) / 1000.0 for k, v in per_marker.items() if isinstance(v, (int, float))}


def _nearest(values: np.ndarray, from_rate: float, to_rate: float, n: int) -> np.ndarray:
    """``(n, ...)`` samples of ``values (F, ...)`` nearest in time at ``to_rate``; NaN past the end."""
    idx = np.round(np.arange(n) / to_rate * from_rate).astype(int)
    out = np.full((n,) + values.shape[1:], np.nan)
    ok = idx < len(values)
    out[ok] = values[idx[ok]]
    return out


def _motion_actor(path: Path, motion: Motion, rigs: list[Rig], capture: Trajectories | None,
                  report: _Report | None, sources: list[Path]) -> Actor:
    rig = _rig_for(motion, rigs)
    note = "no rig with these joints: the file's channels are unbounded"
    marker_set: MarkerSet | None = None
    if rig is not None:
        motion, note = _with_rig(motion, rig)
        if motion.skeleton.joint_names == rig.skeleton.joint_names:
            marker_set = rig.markers.on_skeleton(motion.skeleton)
    F = motion.n_frames
    markers = residuals = None
    names: tuple[str, ...] = ()
    if capture is not None:
        markers = _nearest(capture.positions, capture.rate, motion.rate, F)
        names = capture.names
        residuals = np.full(markers.shape[:2], np.nan)
        if marker_set is not None:
            model = marker_set.positions(motion.q)
            for m, name in enumerate(names):
                if name in marker_set.names:
                    residuals[:, m] = np.linalg.norm(markers[:, m] - model[:, marker_set.names.index(name)], axis=-1)
        if report is not None and np.isnan(residuals).all():
            per_marker = report[1]
            residuals[:] = [per_marker.get(n, np.nan) for n in names]
    feet = foot_joints(motion)
    contacts = None
    if feet and F > 1:
        pos = motion.joint_positions()[:, list(feet)]
        height = float(np.ptp(_zero_pose_positions(motion)[:, 2]))
        # the detector's thresholds are for a 0.85 m leg (half of a 1.7 m figure)
        contacts = detect_contacts(pos, motion.rate, size=max(height / 1.7, 1e-3))
    rms = report[0] if report is not None else None
    return Actor(path.stem, motion.rate, F, motion, markers, names, residuals, rms, feet, contacts, note,
                 tuple(sources))


def load_scene(items: Sequence[str | Path | Motion | Trajectories | Rig], *, rig: str | None = None) -> Scene:
    """Read files (or take objects in memory) into actors, as the module docstring says.

    ``items``: paths of motions, captures, fit reports and rigs, or :class:`Motion`,
    :class:`Trajectories` and :class:`~mocap.rigs.Rig` objects (a fit just made in a notebook, its
    capture and the calibrated subject; named ``motion1``, ``capture2``, … by their place).
    Raises :class:`FormatError` for a bad file.
    """
    if not items:
        raise FormatError(None, None, "no files to show")
    motions: list[tuple[Path, Motion]] = []
    captures: list[tuple[Path, Trajectories]] = []
    reports: list[tuple[Path, _Report]] = []
    rigs: list[Rig] = [load_rig(rig)] if rig else []
    files: list[Path] = []
    for i, item in enumerate(items, 1):
        if isinstance(item, Motion):
            motions.append((Path(f"motion{i}"), item))
            continue
        if isinstance(item, Trajectories):
            captures.append((Path(f"capture{i}"), item))
            continue
        if isinstance(item, Rig):
            rigs.append(item)
            continue
        path = Path(item).resolve()
        files.append(path)
        ext = path.suffix.lower()
        if ext == ".json":
            data = _read_json(path)
            if "joints" in data:
                try:
                    rigs.append(rig_from_dict(data, source=path.name))
                except MocapError as exc:
                    raise FormatError(path, None, f"not a usable rig/subject: {exc}") from None
            else:
                reports.append((path, _report_arrays(data, path)))
            continue
        if ext not in MOTION_EXTS + CAPTURE_EXTS:
            raise FormatError(path, "file name", f"the viewer shows {', '.join(MOTION_EXTS + CAPTURE_EXTS)} "
                                                 "files and .json fit reports or rigs")
        obj = load(path)
        if isinstance(obj, Motion):
            motions.append((path, obj))
        elif isinstance(obj, Trajectories):
            captures.append((path, obj))
    actors: list[Actor] = []
    for i, (path, motion) in enumerate(motions):
        cap = captures[0] if i == 0 and captures else None
        rep = reports[0] if i == 0 and reports else None
        sources = [p for p in [path] + ([cap[0]] if cap else []) + ([rep[0]] if rep else []) if p in files]
        actors.append(_motion_actor(path, motion, rigs, cap[1] if cap else None, rep[1] if rep else None,
                                    sources))
    for path, capture in captures[1 if motions else 0:]:
        report = reports[0][1] if reports and not motions else None
        residuals = None
        if report is not None:
            residuals = np.broadcast_to(np.array([report[1].get(n, np.nan) for n in capture.names]),
                                        capture.positions.shape[:2]).copy()
        actors.append(Actor(path.stem, capture.rate, capture.n_frames, markers=capture.positions,
                            marker_names=capture.names, residuals=residuals,
                            rms=report[0] if report else None,
                            note="markers only", sources=(path,) if path in files else ()))
    if not actors:
        raise FormatError(files[0] if files else None, None, "nothing to show: give a motion (.bvh, .gltf, .glb) or a capture "
                                          "(.c3d, .trc)")
    return Scene(tuple(actors), tuple(files))


def _flat(a: np.ndarray, digits: int) -> list:
    """A float array as a flat JSON list, rounded, NaN → null."""
    out = np.round(np.asarray(a, dtype=float).ravel(), digits).tolist()
    return [None if isinstance(v, float) and math.isnan(v) else v for v in out]


def actor_json(actor: Actor, positions: np.ndarray | None = None) -> dict:
    """The page's description of one actor (lengths in metres, rounded to 1 µm)."""
    out: dict = {"name": actor.name, "rate": actor.rate, "frames": actor.n_frames, "note": actor.note,
                 "editable": False, "joints": [], "parents": [], "positions": [], "feet": list(actor.feet)}
    if actor.motion is not None:
        sk = actor.motion.skeleton
        pos = actor.motion.joint_positions() if positions is None else positions
        out.update(editable=sk.n_dofs > 0, joints=list(sk.joint_names), parents=[int(p) for p in sk.parents],
                   positions=_flat(pos, 6))
    if actor.markers is not None:
        res = actor.residuals if actor.residuals is not None else np.full(actor.markers.shape[:2], np.nan)
        out["markers"] = {"names": list(actor.marker_names), "positions": _flat(actor.markers, 6),
                          "residuals": _flat(res, 6)}
    if actor.contacts is not None:
        out["contacts"] = [int(v) for v in np.asarray(actor.contacts, dtype=int).ravel()]
    out["rms"] = None if actor.rms is None else _flat(actor.rms, 6)
    return out


def scene_json(scene: Scene) -> dict:
    c = scene.colors
    return {"actors": [actor_json(a) for a in scene.actors],
            "residual_colors": {"good": c.good, "bad": c.bad, "ok": list(c.ok_color), "warn": list(c.warn_color),
                                "bad_color": list(c.bad_color), "unknown": list(c.unknown_color)}}
