"""OpenSim's inverse-kinematics setup files (``InverseKinematicsTool``, and the 2.x ``IKTool``).

What is read: the model file, the marker file, the time range, the task set (marker tasks with
their weights, coordinate tasks with weight, ``value_type`` and ``value``; tasks with
``apply=false`` are dropped), ``constraint_weight``, ``accuracy``, the coordinate file, the output
motion file and the results directory. File names are resolved against the setup's folder, as
OpenSim does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from mocap.errors import FormatError
from mocap.io.textfile import read_source
from mocap.osim.xmltext import Where, child_text, flag, floats

__all__ = ["VALUE_TYPES", "CoordinateTask", "IKSetup", "parse_ik_setup", "read_ik_setup", "read_tasks", "setup_file"]

#: ``value_type`` of a coordinate task: the model's default value, the task's own ``value``, or the
#: coordinate file's value at each time.
VALUE_TYPES = ("default_value", "manual_value", "from_file")


@dataclass(frozen=True)
class CoordinateTask:
    """Keep coordinate ``name`` near a value: cost ``weight · (q − value)²`` (radians or metres)."""

    name: str
    weight: float
    value_type: str = "default_value"
    value: float = 0.0


@dataclass(frozen=True)
class IKSetup:
    """An IK setup. Paths are absolute (or None when the setup leaves them unassigned).

    marker_weights : marker name -> weight, for the marker tasks that apply
    time_range : (start, end) seconds, or None for the whole marker file
    constraint_weight : inf means the model's constraints hold exactly
    """

    model_file: Path | None
    marker_file: Path | None
    marker_weights: dict[str, float]
    coordinate_tasks: tuple[CoordinateTask, ...] = ()
    time_range: tuple[float, float] | None = None
    constraint_weight: float = math.inf
    accuracy: float = 1e-5
    coordinate_file: Path | None = None
    output_motion_file: Path | None = None
    results_directory: Path | None = None
    name: str = ""
    path: Path | None = None
    meta: dict = field(default_factory=dict)


def read_ik_setup(path: str | Path) -> IKSetup:
    return parse_ik_setup(read_source(path), source=Path(path))


def setup_file(element: ET.Element, tag: str, where: Where, folder: Path) -> Path | None:
    text = child_text(element, tag, where, "")
    if not text or text == "Unassigned":
        return None
    return (folder / text).resolve() if not Path(text).is_absolute() else Path(text)


def read_tasks(objects: ET.Element | None, where: Where) -> tuple[dict[str, float], list[CoordinateTask]]:
    """The marker weights and coordinate tasks of an ``IKTaskSet``'s ``<objects>`` (those that apply)."""
    weights: dict[str, float] = {}
    coords: list[CoordinateTask] = []
    for task in [] if objects is None else list(objects):
        th = where.inside(task)
        name = task.get("name") or ""
        if not flag(task, "apply", th, True):
            continue
        weight = float(floats(task, "weight", th, 1, [1.0])[0])
        if task.tag == "IKMarkerTask":
            weights[name] = weight
        elif task.tag == "IKCoordinateTask":
            value_type = child_text(task, "value_type", th, "default_value")
            if value_type not in VALUE_TYPES:
                raise th.error(f"value_type {value_type!r}; expected one of {', '.join(VALUE_TYPES)}")
            coords.append(CoordinateTask(name, weight, value_type, float(floats(task, "value", th, 1, [0.0])[0])))
        else:
            raise th.error(f"unsupported task <{task.tag}>; expected IKMarkerTask or IKCoordinateTask")
    return weights, coords


def parse_ik_setup(data: bytes, *, source: str | Path | None = None) -> IKSetup:
    """Parse an IK setup; relative file names are resolved against ``source``'s folder."""
    where = Where(source)
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise FormatError(source, f"line {exc.position[0]}", f"not well-formed XML: {exc}") from None
    tool = root if root.tag in ("InverseKinematicsTool", "IKTool") else root.find("InverseKinematicsTool")
    if tool is None:
        tool = root.find("IKTool")
    if tool is None:
        raise where.error(f"no <InverseKinematicsTool> element (the root is <{root.tag}>)")
    here = where.inside(tool)
    folder = Path(source).resolve().parent if source is not None else Path.cwd()
    weights, coords = read_tasks(tool.find("IKTaskSet/objects"), here)
    rng = floats(tool, "time_range", here, None, [])
    if rng.size not in (0, 2):
        raise here.error(f"<time_range> must hold two numbers, found {rng.size}")
    cw = floats(tool, "constraint_weight", here, 1, [math.inf])[0]
    results = setup_file(tool, "results_directory", here, folder)
    return IKSetup(model_file=setup_file(tool, "model_file", here, folder),
                   marker_file=setup_file(tool, "marker_file", here, folder), marker_weights=weights,
                   coordinate_tasks=tuple(coords),
                   time_range=None if rng.size == 0 else (float(rng[0]), float(rng[1])),
                   constraint_weight=float(cw), accuracy=float(floats(tool, "accuracy", here, 1, [1e-5])[0]),
                   coordinate_file=setup_file(tool, "coordinate_file", here, folder),
                   output_motion_file=setup_file(tool, "output_motion_file", here, folder),
                   results_directory=results, name=tool.get("name") or "",
                   path=None if source is None else Path(source))
