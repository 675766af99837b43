"""``retarget info FILE``: what a capture or motion file holds."""

from __future__ import annotations

import argparse

NAME = "info"
HELP = "print what a C3D, TRC, BVH or MOT file holds"
DESCRIPTION = """\
Print what a file holds: frames, rate and duration, the units and up axis it was converted from,
the markers (with gap statistics) or the joints, analog channels of C3D files.

--json prints one JSON object with at least: kind ("markers", "motion" or "coordinates"), frames,
rate (Hz), names (marker or joint names; duplicate labels made distinct as NAME#2), units and up
of the source file, and missing_samples (marker samples that are missing, not coordinates).

examples:
  retarget info walk.c3d
  retarget info walk.trc --up Z          # a TRC exported from a Z-up lab
  retarget info dance.bvh --json
  retarget info cmu_walk.bvh --units 0.05644   # CMU BVH: 1 unit = 1/0.45 inch
"""

#: which reader options each extension accepts
INPUT_OPTIONS = {".c3d": ("up", "units"), ".trc": ("up", "units"), ".bvh": ("up", "units"),
                 ".mot": (), ".sto": ()}


def units_argument(text: str):
    """``--units``: a unit name (mm, cm, m, in, …) or metres per unit (0.05644)."""
    try:
        return float(text)
    except ValueError:
        return text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="a .c3d, .trc, .bvh or .mot file")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.add_argument("--up", choices=("Y", "Z", "auto"),
                        help="the file's up axis (default: C3D Z, TRC Y, BVH Y; auto guesses from the figure)")
    parser.add_argument("--units", type=units_argument,
                        help="override the file's units (name or metres per unit); BVH default: guessed")


def input_options(path, up, units) -> dict:
    """Reader options for ``path`` from the --up/--units values (an error if they do not apply)."""
    from pathlib import Path

    from mocap.errors import SpecificationError

    ext = Path(path).suffix.lower()
    allowed = INPUT_OPTIONS.get(ext, ())
    opts = {}
    for key, value in (("up", up), ("units", units)):
        if value is None:
            continue
        if key not in allowed:
            raise SpecificationError(f"--{key} does not apply to {ext or 'this'} files")
        opts[key] = value
    if ext == ".bvh" and opts.get("up") == "auto":
        raise SpecificationError("--up auto is for marker files; a BVH is Y up unless told --up Z")
    return opts


def run(args: argparse.Namespace) -> int:
    import json

    from mocap.io import load
    from mocap.io.summary import format_summary, summarize

    obj = load(args.file, **input_options(args.file, args.up, args.units))
    summary = summarize(obj, args.file)
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(format_summary(summary))
    return 0
