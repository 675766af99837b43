"""Built-in marker sets (data files in this folder) and one entry point for every kind of marker set.

:func:`load_marker_set` takes what a user types after ``--markerset``:

- a built-in name (:data:`BUILTIN_MARKER_SETS`: ``gait2354``, OpenSim's gait2354 pipeline markers on
  the ``human`` rig; the file's header says where every offset comes from);
- a ``.toml`` or ``.json`` marker-set file (marker → segment, optional offset and weight), read by
  :mod:`mocap.markersets.toml_file`;
- an OpenSim ``MarkerSet`` ``.xml`` or ``.osim`` model, converted onto our joints by
  :mod:`mocap.markersets.opensim_xml` (gait2354 body names).

The built-in files use the plain marker-set format, so they also load with
``mocap.markersets.toml_file.load_marker_set(builtin_path("gait2354"), skeleton)``.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet, MarkerSpec
from mocap.markersets.opensim_xml import (
    body_origins_from_model,
    read_marker_set,
    to_marker_specs,
)
from mocap.markersets.toml_file import read_marker_set_file
from mocap.skeleton import Skeleton

__all__ = ["BUILTIN_MARKER_SETS", "PLACEMENT_SIGMA", "builtin_path", "keep_calibrated_offsets", "load_marker_set",
           "placement_sigma"]

#: Names of the marker sets shipped in this folder (``<name>.toml``).
BUILTIN_MARKER_SETS = ("gait2354",)

#: How far (m, σ per coordinate) the nominal offsets of a built-in set may be from where the markers
#: really sit on the rig, for the calibration's offset prior. gait2354's placements are converted from
#: OpenSim's model, whose torso, arms and head are proportioned differently from our rig, so they are
#: less certain than a set designed on the rig (0.02 m, the calibration's default). Measured on
#: subject01 (static → walk, 31-marker RMS): 15.3 mm with 0.02, 12.4 mm with 0.04.
PLACEMENT_SIGMA = {"gait2354": 0.04}


def builtin_path(name: str) -> Path:
    """The data file of a built-in marker set; the error lists the built-in names."""
    if name not in BUILTIN_MARKER_SETS:
        raise SpecificationError(f"unknown marker set {name!r}; built in: {', '.join(BUILTIN_MARKER_SETS)} "
                                 "(or a .toml/.json marker-set file, an OpenSim .xml/.osim)")
    return Path(str(resources.files("mocap.markersets").joinpath(f"{name}.toml")))


def placement_sigma(spec: str | Path | None) -> float | None:
    """The offset-prior σ recommended for a built-in marker set (None for files and unknown names)."""
    return None if spec is None else PLACEMENT_SIGMA.get(str(spec))


def load_marker_set(spec: str | Path, skeleton: Skeleton, *, base: MarkerSet | None = None) -> MarkerSet:
    """A marker set on ``skeleton`` from a built-in name, a ``.toml``/``.json`` file or an OpenSim file.

    ``base`` (the rig's own marker set) fills in what a TOML/JSON marker leaves out (see
    :mod:`mocap.markersets.toml_file`).
    """
    text = str(spec)
    if text in BUILTIN_MARKER_SETS:
        return read_marker_set_file(builtin_path(text), skeleton, base=base)
    path = Path(spec)
    ext = path.suffix.lower()
    if ext in (".xml", ".osim"):

        origins = body_origins_from_model(path) if ext == ".osim" else None
        return MarkerSet(skeleton, tuple(to_marker_specs(read_marker_set(path), skeleton, body_origins=origins)))
    if not path.exists() and ext not in (".toml", ".json"):
        raise SpecificationError(f"marker set {text!r} is neither a file nor a built-in name; built in: "
                                 f"{', '.join(BUILTIN_MARKER_SETS)}")
    return read_marker_set_file(path, skeleton, base=base)


def keep_calibrated_offsets(markers: MarkerSet, calibrated: MarkerSet) -> tuple[MarkerSet, int]:
    """``markers`` with each marker that ``calibrated`` (a calibrated subject's set on the same
    skeleton) also has put back on its calibrated joint and offset, its weight kept from ``markers``;
    and how many were put back. A named or file marker set states the template's offsets: laid over a
    calibrated subject as they are, they would undo the calibration (subject01's walk: 26.7 mm mean
    marker RMS instead of 9.9 mm)."""
    by_name = dict(zip(calibrated.names, calibrated.markers))
    out, kept = [], 0
    for m in markers.markers:
        c = by_name.get(m.name)
        if c is None:
            out.append(m)
        else:
            out.append(MarkerSpec(m.name, c.joint, c.offset, m.weight))
            kept += 1
    return MarkerSet(markers.skeleton, tuple(out)), kept
