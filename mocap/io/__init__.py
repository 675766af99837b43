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

import importlib
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from mocap.errors import FormatError, SpecificationError
from mocap.io.mot import CoordinateTable
from mocap.lazy_exports import lazy_getattr
from mocap.markers import Trajectories
from mocap.motion import Motion

if TYPE_CHECKING:  # imported on first use (below); listed here for type checkers and tools/import_graph.py
    from mocap.io import bvh, c3d, gltf, gltf_read, trc
    from mocap.keyframes import Keyframes  # noqa: F401

# the format modules are imported when a file of theirs is first read or written: a command that
# reads one C3D file does not pay for the BVH, glTF and TRC code (start-up time, issue 19)
__getattr__ = lazy_getattr(__name__, {name: f"{__name__}.{name}" for name in ("bvh", "c3d", "gltf", "gltf_read", "trc")},
                           globals())

__all__ = [
    "READERS",
    "WRITERS",
    "CoordinateTable",
    "bvh",
    "c3d",
    "format_module",
    "gltf",
    "gltf_read",
    "load",
    "mot",
    "parse_bytes",
    "save",
    "trajectories_from_motion",
    "trc",
]

#: extension -> name of the module whose ``read(path, **options)`` loads it
READERS = {".gltf": "gltf_read", ".glb": "gltf_read", ".bvh": "bvh", ".c3d": "c3d", ".trc": "trc", ".mot": "mot",
           ".sto": "mot"}
#: extension -> (names of the accepted object types, name of the module whose ``write(obj, path,
#: **options)`` saves it)
WRITERS: dict[str, tuple[tuple[str, ...], str]] = {
    ".gltf": (("Keyframes", "Motion"), "gltf"), ".glb": (("Keyframes", "Motion"), "gltf"), ".bvh": (("Motion",), "bvh"),
    ".c3d": (("Trajectories",), "c3d"), ".trc": (("Trajectories",), "trc"),
    ".mot": (("CoordinateTable",), "mot"), ".sto": (("CoordinateTable",), "mot")}


def _type(name: str) -> type:
    if name == "Keyframes":  # on first use: mocap.keyframes brings the rigs and channels along
        return importlib.import_module("mocap.keyframes").Keyframes
    return {"Motion": Motion, "Trajectories": Trajectories, "CoordinateTable": CoordinateTable}[name]


def format_module(name: str) -> ModuleType:
    """The format module ``mocap.io.<name>`` (imported on first use)."""
    return importlib.import_module(f"{__name__}.{name}")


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
    return format_module(READERS[_suffix(path, READERS)]).read(path, **options)


def parse_bytes(data: bytes, suffix: str, *, source: str | Path | None = None, **options: Any):
    """Like :func:`load` for bytes in memory; ``suffix`` (``".c3d"``) chooses the format."""
    ext = suffix.lower() if suffix.startswith(".") else f".{suffix.lower()}"
    module = format_module(READERS[_suffix(Path(f"x{ext}"), READERS)])
    return module.parse(data, source=source or f"<bytes{ext}>", **options)


def save(obj: Trajectories | Motion | CoordinateTable, path: str | Path, **options: Any) -> None:
    """Write ``obj`` by the extension of ``path`` (atomically); ``options`` go to the writer.

    A :class:`Motion` saved as ``.trc`` or ``.c3d`` becomes its joint centres
    (:func:`trajectories_from_motion`).
    """
    path = Path(path)
    ext = _suffix(path, WRITERS)
    kinds, name = WRITERS[ext]
    if isinstance(obj, Motion) and kinds == ("Trajectories",):
        obj = trajectories_from_motion(obj)
    if not isinstance(obj, tuple(_type(k) for k in kinds)):
        raise SpecificationError(f"cannot save a {type(obj).__name__} as {ext}; {ext} holds {' or '.join(kinds)}")
    format_module(name).write(obj, path, **options)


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
