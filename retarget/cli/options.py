"""Argument types and options shared by the commands: input units and up axis, sizes, numbers.

Every command that reads a capture or a motion takes the same ``--up`` and ``--units``
(:func:`add_input_options`); values are checked when parsed, so a bad one exits with status 2 and a
message naming the option.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from mocap.errors import SpecificationError

__all__ = ["INPUT_OPTIONS", "MAX_FPS", "TOLERANCE_MM", "add_input_options", "bounded_float", "bounded_int",
           "fps_argument", "input_options", "nonneg_float", "nonneg_int", "positive_float", "positive_int",
           "size_argument", "units_argument"]

#: Highest video frame rate (frames per second) a preview is written at.
MAX_FPS = 240.0

#: Which reader options apply to which file type.
INPUT_OPTIONS = {".c3d": ("up", "units"), ".trc": ("up", "units"), ".bvh": ("up", "units"),
                 ".mot": (), ".sto": (), ".gltf": (), ".glb": (), ".json": ()}


def units_argument(text: str) -> str | float:
    """``--units``: a unit name (mm, cm, m, in, …) or metres per unit (0.05644)."""
    try:
        value = float(text)
    except ValueError:
        return text
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"metres per unit must be a positive number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return v


def nonneg_float(text: str) -> float:
    """A finite number ≥ 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return v


def nonneg_int(text: str) -> int:
    """A whole number ≥ 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def positive_int(text: str) -> int:
    """A whole number ≥ 1."""
    v = nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return v


def bounded_float(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An argument type: a finite number in ``(low, high]`` (``unit`` names it in the message)."""
    def parse(text: str) -> float:
        v = positive_float(text) if low == 0 else _number(text)
        if not low < v <= high:
            raise argparse.ArgumentTypeError(f"must be above {low:g} and at most {high:g}{unit}, got {text}")
        return v

    parse.__name__ = f"number in ({low:g}, {high:g}]"
    return parse


def bounded_int(low: int, high: int) -> Callable[[str], int]:
    """An argument type: a whole number in ``[low, high]``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"must be from {low} to {high}, got {text}")
        return v

    parse.__name__ = f"whole number in [{low}, {high}]"
    return parse


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return v


#: ``--fps``: a video frame rate in (0, MAX_FPS].
fps_argument = bounded_float(0.0, MAX_FPS, " frames per second")
#: ``--tolerance-mm`` of keyframes: above 0 (no key budget reaches an error of exactly 0) and at most 1 m.
TOLERANCE_MM = bounded_float(0.0, 1000.0, " mm")


def size_argument(text: str) -> tuple[int, int]:
    """``--size WIDTHxHEIGHT``, both even, at least 16 and at most 8192 (``resolve.MAX_VIDEO_SIDE``)."""
    # imported on use: the pipeline pulls in CasADi and OpenGL, which ``--help`` must not wait for
    from retarget.pipeline.resolve import parse_size

    try:
        return parse_size(text)
    except SpecificationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


#: ``--up`` values: :data:`mocap.units.UP_AXES` (written out: that module imports NumPy, which ``--help``
#: must not wait for; a test keeps the two equal) and ``auto``. A negative axis is given as ``--up=-Y``.
UP_CHOICES = ("Z", "Y", "X", "-X", "-Y", "-Z", "auto")


def add_input_options(parser: argparse.ArgumentParser, *, prefix: str = "", what: str = "the input file") -> None:
    """``--{prefix}up`` and ``--{prefix}units`` for a file the command reads."""
    parser.add_argument(f"--{prefix}up", choices=UP_CHOICES,
                        help=f"{what}'s up axis (default: C3D Z, TRC Y, BVH Y; auto guesses from the figure)")
    parser.add_argument(f"--{prefix}units", type=units_argument, metavar="UNITS",
                        help=f"{what}'s units: a name (mm, cm, m, in) or metres per unit (0.05644); "
                             "default: the file's own, BVH guessed")


def input_options(path: str | Path, up: str | None, units: str | float | None) -> dict:
    """Reader options for ``path`` from the ``--up``/``--units`` values (an error if they do not apply)."""
    ext = Path(path).suffix.lower()
    allowed = INPUT_OPTIONS.get(ext, ())
    opts: dict = {}
    for key, value in (("up", up), ("units", units)):
        if value is None:
            continue
        if key not in allowed:
            raise SpecificationError(f"--{key} does not apply to {ext or 'this'} files")
        opts[key] = value
    if ext == ".bvh" and opts.get("up") == "auto":
        raise SpecificationError("--up auto is for marker files; a BVH is Y up unless told --up Z")
    return opts
