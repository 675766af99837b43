"""File formats: one :func:`load` / :func:`save` pair dispatching on the file extension.

=========  ==========================================  ======================  =========================
ext        load() returns                              default units / up      module
=========  ==========================================  ======================  =========================
``.c3d``   :class:`~mocap.markers.Trajectories`        ``POINT:UNITS``, Z up   :mod:`mocap.io.c3d`
``.trc``   :class:`~mocap.markers.Trajectories`        ``Units`` header, Y up  :mod:`mocap.io.trc`
``.bvh``   :class:`~mocap.motion.Motion`               guessed, Y up           :mod:`mocap.io.bvh`
``.mot``   :class:`~mocap.io.mot.CoordinateTable`      degrees → radians       :mod:`mocap.io.mot`
``.gltf``  :class:`~mocap.motion.Motion`               metres, Y up            :mod:`mocap.io.gltf_read`
``.glb``   :class:`~mocap.motion.Motion`               metres, Y up            :mod:`mocap.io.gltf_read`
=========  ==========================================  ======================  =========================

:func:`save` writes ``.gltf`` / ``.glb`` with :mod:`mocap.io.gltf`, from a
:class:`~mocap.keyframes.Keyframes` or a :class:`~mocap.motion.Motion`.

Everything is converted into the internal frame (metres, Z up, radians) and remembers what the file
used (``Trajectories.source_units/source_up``, ``Motion.meta["source_units"/"source_up"]``). Every
problem with a file is one :class:`~mocap.errors.FormatError` naming the file and the place (line,
block, parameter). Writers default to the format's usual frame (BVH: cm, Y up; TRC: mm, Y up; C3D:
mm, Z up) and write through a temporary file that is renamed (:mod:`mocap.atomic`).
"""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mocap.errors import FormatError, SpecificationError
from mocap.io import bvh, c3d, gltf, gltf_read, mot, trc
from mocap.io.mot import CoordinateTable
from mocap.keyframes import Keyframes
from mocap.markers import Trajectories
from mocap.motion import Motion

__all__ = [
    "READERS",
    "WRITERS",
    "CoordinateTable",
    "bvh",
    "c3d",
    "gltf",
    "gltf_read",
    "load",
    "mot",
    "parse_bytes",
    "save",
    "trajectories_from_motion",
    "trc",
]

#: extension -> module whose ``read(path, **options)`` loads it
READERS = {".gltf": gltf_read, ".glb": gltf_read, ".bvh": bvh, ".c3d": c3d, ".trc": trc, ".mot": mot, ".sto": mot}
#: extension -> (accepted object type, module whose ``write(obj, path, **options)`` saves it)
WRITERS: dict[str, tuple[type | tuple[type, ...], ModuleType]] = {
    ".gltf": ((Keyframes, Motion), gltf), ".glb": ((Keyframes, Motion), gltf), ".bvh": (Motion, bvh),
    ".c3d": (Trajectories, c3d), ".trc": (Trajectories, trc),
    ".mot": (CoordinateTable, mot), ".sto": (CoordinateTable, mot)}


def _suffix(path: Path, table: dict) -> str:
    ext = path.suffix.lower()
    if ext not in table:
        raise FormatError(path, "file name", f"unknown extension {path.suffix or '(none)'!r}; "
                                             f"known: {', '.join(sorted(table))}")
    return ext


def load(path: str | Path, **options: Any) -> Trajectories | Motion | CoordinateTable:
    """Read a motion-capture file by its extension; ``options`` go to that format's reader.

    Raises :class:`FormatError` for a missing, unknown or malformed file and
    :class:`SpecificationError` for an invalid option.
    """
    path = Path(path)
    module = READERS[_suffix(path, READERS)]
    return module.read(path, **options)


def parse_bytes(data: bytes, suffix: str, *, source: str | Path | None = None, **options: Any):
    """Like :func:`load` for bytes in memory; ``suffix`` (``".c3d"``) chooses the format."""
    ext = suffix.lower() if suffix.startswith(".") else f".{suffix.lower()}"
    module = READERS[_suffix(Path(f"x{ext}"), READERS)]
    return module.parse(data, source=source or f"<bytes{ext}>", **options)


def save(obj: Trajectories | Motion | CoordinateTable, path: str | Path, **options: Any) -> None:
    """Write ``obj`` by the extension of ``path`` (atomically); ``options`` go to the writer.

    A :class:`Motion` saved as ``.trc`` or ``.c3d`` becomes its joint centres
    (:func:`trajectories_from_motion`).
    """
    path = Path(path)
    ext = _suffix(path, WRITERS)
    kind, module = WRITERS[ext]
    if isinstance(obj, Motion) and kind is Trajectories:
        obj = trajectories_from_motion(obj)
    if not isinstance(obj, kind):
        held = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise SpecificationError(f"cannot save a {type(obj).__name__} as {ext}; {ext} holds {held}")
    module.write(obj, path, **options)


def trajectories_from_motion(motion: Motion, *, end_sites: bool = True) -> Trajectories:
    """Joint centres of ``motion`` as marker trajectories named after the joints (metres, Z up).

    ``end_sites=False`` leaves out the joints that were BVH End Sites.
    """
    names = list(motion.skeleton.joint_names)
    keep = np.arange(len(names))
    if not end_sites:
        skip = set(motion.meta.get("bvh_end_sites", ()))
        keep = np.array([j for j, n in enumerate(names) if n not in skip], dtype=int)
    P = motion.joint_positions()[:, keep]
    meta = {"source_format": motion.meta.get("source_format", "motion"), "from_motion": True}
    return Trajectories(tuple(names[j] for j in keep), P, motion.rate, source_units="m", source_up="Z",
                        meta=meta)
