"""What a name on the command line or in a batch file stands for: rigs, marker sets, targets, joint
maps and video sizes, resolved once for the CLI, the demo and the batch runner."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from mocap.errors import SpecificationError
from mocap.io import load
from mocap.kinematics import attached_point_positions, rest_transforms
from mocap.markers import MarkerSet
from mocap.markersets import load_marker_set
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, Rig, load_rig
from retarget.motion_transfer.mapping import MappingSpec, load_mapping_file

__all__ = ["MAX_VIDEO_SIDE", "MIN_VIDEO_SIDE", "capture_rig", "load_template", "mapping_spec", "parse_size",
           "resolve_target", "standing_height"]

#: Smallest video side (pixels); yuv420p video needs even sides.
MIN_VIDEO_SIDE = 16
#: Largest video side (pixels): what OpenGL implementations commonly allow for a framebuffer (llvmpipe
#: and most GPUs: 8192 or more); an 8192x8192 RGB frame is already 200 MB, and the encoder keeps several.
MAX_VIDEO_SIDE = 8192


def load_template(rig_name: str, markerset: str | None) -> tuple[Rig, MarkerSet]:
    """The template rig and its marker set (the rig's own, or ``markerset`` on the rig's skeleton)."""
    rig = load_rig(rig_name)
    if not markerset:
        return rig, rig.markers
    return rig, load_marker_set(markerset, rig.skeleton, base=rig.markers)


def capture_rig(subject: str | None = None, rig: str = "human", markerset: str | None = None) -> Rig:
    """The capture subject: a calibrated ``SUBJECT.json``, else a built-in rig with an optional marker set."""
    if subject:
        return load_rig(str(subject))
    base, markers = load_template(rig, markerset)
    if markers is base.markers:
        return base
    return Rig(base.skeleton, markers, base.sites, base.source_units, base.source_up, base.description, base.meta)


def standing_height(rig: Rig) -> float | None:
    """Head-top to sole height (m) of a rig in its rest pose, from its sites (None without them)."""
    top = [s for s in rig.sites if s.name.startswith("head_top")]
    soles = [s for s in rig.sites if "sole" in s.name]
    if not top or not soles:
        return None
    sites = top + soles
    T = rest_transforms(rig.skeleton)[None]
    j = np.array([rig.skeleton.joint_index(s.joint) for s in sites])
    z = attached_point_positions(T, j, np.array([s.offset for s in sites], dtype=float))[0, :, 2]
    return float(z[0] - z[1:].min())


def resolve_target(spec: str, *, units: str | float | None = None, up: str | None = None) -> Rig | Motion:
    """A retargeting target: a built-in rig name, a rig ``.json``, or a ``.bvh`` whose frames stand in
    for a rest pose (``units``/``up`` apply to the ``.bvh`` only)."""
    if spec in RIG_NAMES or str(spec).lower().endswith(".json"):
        if units is not None or up is not None:
            raise SpecificationError("--target-units/--target-up apply to a target .bvh only")
        return load_rig(spec)
    path = Path(spec)
    if path.suffix.lower() != ".bvh":
        raise SpecificationError(f"unknown target {spec!r}; use one of {', '.join(RIG_NAMES)}, a rig .json "
                                 "or a .bvh file")
    opts = {k: v for k, v in (("units", units), ("up", up)) if v is not None}
    obj = load(path, **opts)
    if not isinstance(obj, Motion):
        raise SpecificationError(f"{path.name} holds no skeleton")
    return obj


def mapping_spec(value: str | None) -> MappingSpec | None:
    """A joint map: a TOML file, or the name of one shipped in :mod:`retarget.motion_transfer.maps`."""
    if value is None:
        return None
    path = Path(value)
    if path.exists():
        return load_mapping_file(path)
    shipped = resources.files("retarget.motion_transfer.maps")
    name = value if value.endswith(".toml") else f"{value}.toml"
    candidate = shipped.joinpath(name)
    if candidate.is_file():
        with resources.as_file(candidate) as p:
            return load_mapping_file(p)
    known = sorted(p.name for p in shipped.iterdir() if p.name.endswith(".toml"))
    raise SpecificationError(f"mapping file {value!r} not found; shipped maps: {', '.join(known) or 'none'}")


def parse_size(text: str) -> tuple[int, int]:
    """``"WIDTHxHEIGHT"`` → ``(width, height)`` pixels, both even, at least 16 and at most 8192."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise SpecificationError(f"size must look like 1280x720, got {text!r}") from None
    if w < MIN_VIDEO_SIDE or h < MIN_VIDEO_SIDE or w % 2 or h % 2:
        raise SpecificationError(f"size must be even and at least {MIN_VIDEO_SIDE}x{MIN_VIDEO_SIDE}, got {text!r}")
    if max(w, h) > MAX_VIDEO_SIDE:
        raise SpecificationError(f"size must be at most {MAX_VIDEO_SIDE}x{MAX_VIDEO_SIDE} (a framebuffer's limit), "
                                 f"got {text!r}")
    return w, h
