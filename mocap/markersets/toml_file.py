"""Marker sets from TOML or JSON files: which segment each marker rides on, where, and how much it counts.

A file maps marker names to tables (TOML shown; JSON has the same structure)::

    units = "mm"                 # of the offsets; optional, default "m"

    [markers.LASI]
    segment = "pelvis"           # or: joint = "pelvis" — the skeleton joint whose frame it moves with
    offset = [70, 120, 80]       # optional; in that joint's frame
    weight = 2.0                 # optional, ≥ 0 (0 ignores the marker)

    [markers.LHJC]               # a virtual joint-centre marker: no offset = at the joint's origin
    segment = "hip_l"

The ``[markers]`` level may be left out (every top-level table is then a marker). When a base marker
set is given (the rig's), a marker it already has may omit ``segment`` (kept), ``offset`` (kept if
the segment is unchanged) and ``weight`` (kept); otherwise an omitted offset is the joint's origin and
an omitted weight is 1. The file *replaces* the marker set: markers it does not list are not used.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np

from mocap.arrays import vector3
from mocap.errors import FormatError, SpecificationError
from mocap.markers import MarkerSet, MarkerSpec
from mocap.skeleton import Skeleton
from mocap.units import metres_per_unit

__all__ = ["KNOWN_KEYS", "marker_set_from_dict", "read_marker_set_file"]

#: Keys a marker's table may have.
KNOWN_KEYS = ("segment", "joint", "offset", "weight")


def _entries(data: dict, path: Path) -> dict:
    if not isinstance(data, dict):
        raise FormatError(path, None, "expected a table of markers at the top level")
    if "markers" in data:
        entries = data["markers"]
        if not isinstance(entries, dict):
            raise FormatError(path, "markers", "'markers' must be a table of marker name -> settings")
        extra = sorted(set(data) - {"markers", "units"})
        if extra:
            raise FormatError(path, None, f"unknown top-level key(s) {', '.join(extra)}; known: markers, units")
        return entries
    return {k: v for k, v in data.items() if k != "units"}


def marker_set_from_dict(data: dict, skeleton: Skeleton, *, base: MarkerSet | None = None,
                         source: str | Path = "<markerset>") -> MarkerSet:
    """Build a :class:`MarkerSet` on ``skeleton`` from the file structure (see the module docstring)."""
    path = Path(str(source))
    units = data.get("units", "m") if isinstance(data, dict) else "m"
    try:
        scale = metres_per_unit(units)
    except SpecificationError as exc:  # name the file
        raise FormatError(path, "units", str(exc)) from None
    base_by_name = {} if base is None else {m.name: m for m in base.markers}
    specs: list[MarkerSpec] = []
    entries = _entries(data, path)
    if not entries:
        raise FormatError(path, None, "no markers defined")
    for name, entry in entries.items():
        where = f"marker {name!r}"
        if not isinstance(entry, dict):
            raise FormatError(path, where, "expected a table with segment, offset, weight")
        unknown = sorted(set(entry) - set(KNOWN_KEYS))
        if unknown:
            raise FormatError(path, where, f"unknown key(s) {', '.join(unknown)}; known: {', '.join(KNOWN_KEYS)}")
        if "segment" in entry and "joint" in entry and entry["segment"] != entry["joint"]:
            raise FormatError(path, where, "give either 'segment' or 'joint', not both")
        prior = base_by_name.get(name)
        joint = entry.get("segment", entry.get("joint", None if prior is None else prior.joint))
        if joint is None:
            raise FormatError(path, where, "needs a 'segment' (the joint it rides on)")
        if joint not in skeleton.joint_names:
            raise FormatError(path, where, f"unknown segment {joint!r}; skeleton {skeleton.name!r} has: "
                                           f"{', '.join(skeleton.joint_names)}")
        if "offset" in entry:
            off = entry["offset"]
            try:
                offset = np.asarray(off, dtype=float) * scale
            except (TypeError, ValueError):
                raise FormatError(path, where, f"offset must be 3 numbers, got {off!r}") from None
            if offset.shape != (3,) or not np.all(np.isfinite(offset)):
                raise FormatError(path, where, f"offset must be 3 finite numbers, got {off!r}")
        elif prior is not None and prior.joint == joint:
            offset = np.asarray(prior.offset, dtype=float)
        else:
            offset = np.zeros(3)
        weight = entry.get("weight", 1.0 if prior is None else prior.weight)
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not np.isfinite(weight) or weight < 0:
            raise FormatError(path, where, f"weight must be a number >= 0, got {weight!r}")
        specs.append(MarkerSpec(str(name), str(joint), vector3(offset), float(weight)))
    return MarkerSet(skeleton, tuple(specs))


def read_marker_set_file(path: str | Path, skeleton: Skeleton, *, base: MarkerSet | None = None) -> MarkerSet:
    """Read a ``.toml`` or ``.json`` marker-set file for ``skeleton`` (see the module docstring).

    ``base`` (usually the rig's marker set) supplies segments, offsets and weights a marker leaves out.
    Raises :class:`mocap.errors.FormatError` naming the file and the marker for anything wrong.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FormatError(path, None, f"cannot read marker set: {exc.strerror or exc}") from None
    suffix = path.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        elif suffix == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            raise FormatError(path, "file name", f"unknown marker-set extension {path.suffix or '(none)'!r}; "
                                                 "use .toml or .json")
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(path, None, f"invalid TOML: {exc}") from None
    except json.JSONDecodeError as exc:
        raise FormatError(path, f"line {exc.lineno}", f"invalid JSON: {exc.msg}") from None
    except UnicodeDecodeError:
        raise FormatError(path, None, "not UTF-8 text") from None
    return marker_set_from_dict(data, skeleton, base=base, source=path)
