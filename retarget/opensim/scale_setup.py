"""OpenSim's Scale setup (``ScaleTool``): the generic model, the measurements (marker pairs and the
bodies and axes they scale), the manual scale set, the scaling order, the static trial and time
range, and the marker placer's tasks. File names are resolved against the setup's folder."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mocap.errors import FormatError
from mocap.io.textfile import read_source
from mocap.osim.xmltext import Where, child_text, flag, floats
from retarget.opensim.setup import CoordinateTask, read_tasks, setup_file

__all__ = ["Measurement", "ScaleSetup", "parse_scale_setup", "read_scale_setup"]

_AXES = {"X": 0, "Y": 1, "Z": 2}


@dataclass(frozen=True)
class Measurement:
    """A scale factor = mean over ``pairs`` of (distance in the trial / distance in the model), applied
    to ``bodies`` (body name -> axes indices, 0..2)."""

    name: str
    pairs: tuple[tuple[str, str], ...]
    bodies: dict[str, tuple[int, ...]]


@dataclass(frozen=True)
class ScaleSetup:
    """A Scale setup. ``manual`` maps a segment to its three scale factors; ``order`` is the scaling
    order (``"measurements"``, ``"manualScale"``); the placer's fields are None when it does not apply."""

    model_file: Path | None
    marker_set_file: Path | None
    order: tuple[str, ...]
    measurements: tuple[Measurement, ...]
    manual: dict[str, np.ndarray]
    marker_file: Path | None
    time_range: tuple[float, float] | None
    placer_apply: bool
    placer_weights: dict[str, float]
    placer_tasks: tuple[CoordinateTask, ...]
    placer_marker_file: Path | None
    placer_time_range: tuple[float, float] | None
    output_model_file: Path | None
    path: Path | None = None


def read_scale_setup(path: str | Path) -> ScaleSetup:
    return parse_scale_setup(read_source(path), source=Path(path))


def _range(el: ET.Element, where: Where) -> tuple[float, float] | None:
    r = floats(el, "time_range", where, None, [])
    if r.size not in (0, 2):
        raise where.error(f"<time_range> must hold two numbers, found {r.size}")
    return None if r.size == 0 else (float(r[0]), float(r[1]))


def _measurements(scaler: ET.Element, where: Where) -> list[Measurement]:
    out = []
    for m in scaler.findall("MeasurementSet/objects/Measurement"):
        mh = where.inside(m)
        if not flag(m, "apply", mh, True):
            continue
        pairs = []
        for p in m.findall("MarkerPairSet/objects/MarkerPair"):
            names = child_text(p, "markers", mh.inside(p)).split()
            if len(names) != 2:
                raise mh.inside(p).error(f"a marker pair names {len(names)} markers")
            pairs.append((names[0], names[1]))
        bodies = {}
        for b in m.findall("BodyScaleSet/objects/BodyScale"):
            axes = child_text(b, "axes", mh.inside(b), "X Y Z").upper().split()
            bad = [a for a in axes if a not in _AXES]
            if bad:
                raise mh.inside(b).error(f"unknown axis {bad[0]!r}; use X, Y, Z")
            bodies[b.get("name") or ""] = tuple(_AXES[a] for a in axes)
        if not pairs:
            raise mh.error("a measurement without marker pairs")
        out.append(Measurement(m.get("name") or "", tuple(pairs), bodies))
    return out


def parse_scale_setup(data: bytes, *, source: str | Path | None = None) -> ScaleSetup:
    where = Where(source)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise FormatError(source, f"line {exc.position[0]}", f"not well-formed XML: {exc}") from None
    tool = root if root.tag == "ScaleTool" else root.find("ScaleTool")
    if tool is None:
        raise where.error(f"no <ScaleTool> element (the root is <{root.tag}>)")
    here = where.inside(tool)
    folder = Path(source).resolve().parent if source is not None else Path.cwd()
    maker = tool.find("GenericModelMaker")
    scaler = tool.find("ModelScaler")
    placer = tool.find("MarkerPlacer")
    mh = here.inside("ModelScaler")
    measurements: list[Measurement] = []
    manual: dict[str, np.ndarray] = {}
    order: tuple[str, ...] = ()
    marker_file: Path | None = None
    rng: tuple[float, float] | None = None
    out_model: Path | None = None
    if scaler is not None and flag(scaler, "apply", mh, True):
        order = tuple(child_text(scaler, "scaling_order", mh, "measurements").split())
        measurements = _measurements(scaler, mh)
        for s in scaler.findall("ScaleSet/objects/Scale"):
            sh = mh.inside(s)
            if flag(s, "apply", sh, True):
                manual[child_text(s, "segment", sh)] = floats(s, "scales", sh, 3)
        marker_file = setup_file(scaler, "marker_file", mh, folder)
        rng = _range(scaler, mh)
    weights: dict[str, float] = {}
    tasks: list[CoordinateTask] = []
    p_file: Path | None = None
    p_range: tuple[float, float] | None = None
    p_apply = False
    if placer is not None:
        ph = here.inside("MarkerPlacer")
        p_apply = flag(placer, "apply", ph, True)
        weights, tasks = read_tasks(placer.find("IKTaskSet/objects"), ph)
        p_file = setup_file(placer, "marker_file", ph, folder)
        p_range = _range(placer, ph)
        out_model = setup_file(placer, "output_model_file", ph, folder)
    gh = here.inside("GenericModelMaker")
    return ScaleSetup(
        model_file=None if maker is None else setup_file(maker, "model_file", gh, folder),
        marker_set_file=None if maker is None else setup_file(maker, "marker_set_file", gh, folder),
        order=order, measurements=tuple(measurements), manual=manual, marker_file=marker_file, time_range=rng,
        placer_apply=p_apply, placer_weights=weights, placer_tasks=tuple(tasks), placer_marker_file=p_file,
        placer_time_range=p_range, output_model_file=out_model, path=None if source is None else Path(source))
