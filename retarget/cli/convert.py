"""``retarget convert IN OUT``: between C3D, TRC, BVH and MOT, printing the units and axes."""

from __future__ import annotations

import argparse

from retarget.cli.options import UP_CHOICES, input_options, units_argument

NAME = "convert"
HELP = "convert between C3D, TRC, BVH (and MOT) files"
DESCRIPTION = """\
Convert a file, printing the units and up axis it read and wrote.

  markers (.c3d, .trc) -> .trc or .c3d
  motion  (.bvh)       -> .bvh, or .trc/.c3d with the joint centres as markers named after the joints
  coordinates (.mot)   -> .mot

Outputs default to each format's convention: TRC mm and Y up (OpenSim), C3D mm and Z up, BVH cm and
Y up; --units and --up choose others. --input-units/--input-up say how to read the input (the
same as `retarget info --units/--up`). The output is written to a temporary file and renamed.

examples:
  retarget convert walk.c3d walk.trc                  # mm, Z up -> mm, Y up (OpenSim)
  retarget convert walk.trc walk.c3d --input-up Z     # a TRC from a Z-up lab
  retarget convert dance.bvh dance_m.bvh --units m
  retarget convert dance.bvh joints.trc               # joint centres as markers
"""

#: which writer options each output extension accepts
OUTPUT_OPTIONS = {".c3d": ("up", "units"), ".trc": ("up", "units"), ".bvh": ("up", "units"),
                  ".mot": (), ".sto": ()}
DEFAULTS = {".c3d": ("mm", "Z"), ".trc": ("mm", "Y"), ".bvh": ("cm", "Y")}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help="the file to read (.c3d, .trc, .bvh, .mot)")
    parser.add_argument("output", help="the file to write; its extension chooses the format")
    parser.add_argument("--units", type=units_argument, help="output units (default: the format's, see above)")
    parser.add_argument("--up", choices=("Y", "Z"), help="output up axis (default: the format's)")
    parser.add_argument("--input-units", type=units_argument, help="override the input's units")
    parser.add_argument("--input-up", choices=UP_CHOICES, help="the input's up axis")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mocap.errors import SpecificationError
    from mocap.io import CoordinateTable, load, save
    from mocap.markers import Trajectories
    from mocap.motion import Motion

    src, dst = Path(args.input), Path(args.output)
    obj = load(src, **input_options(src, args.input_up, args.input_units))
    ext = dst.suffix.lower()
    if isinstance(obj, Trajectories):
        if ext not in (".trc", ".c3d"):
            raise SpecificationError(f"{src.name} holds markers; they convert to .trc or .c3d, not {ext or 'nothing'} "
                                     "(a BVH needs a skeleton: fit one with `retarget fit`)")
        what = f"{obj.n_markers} markers × {obj.n_frames} frames @ {obj.rate:.6g} Hz"
        read_frame = (obj.source_units, obj.source_up)
    elif isinstance(obj, Motion):
        if ext not in (".bvh", ".trc", ".c3d"):
            raise SpecificationError(f"{src.name} holds a motion; it converts to .bvh, .trc or .c3d, "
                                     f"not {ext or 'nothing'}")
        what = f"{obj.skeleton.n_joints} joints × {obj.n_frames} frames @ {obj.rate:.6g} Hz"
        read_frame = (obj.meta.get("source_units", "m"), obj.meta.get("source_up", "Z"))
    elif isinstance(obj, CoordinateTable):
        if ext not in (".mot", ".sto"):
            raise SpecificationError(f"{src.name} holds coordinates; they convert to .mot, not {ext or 'nothing'}")
        what = f"{len(obj.names)} coordinates × {obj.n_frames} frames"
        read_frame = None
    else:  # pragma: no cover - load returns one of the three
        raise SpecificationError(f"cannot convert {type(obj).__name__}")
    opts = {}
    for key, value in (("units", args.units), ("up", args.up)):
        if value is not None:
            if key not in OUTPUT_OPTIONS.get(ext, ()):
                raise SpecificationError(f"--{key} does not apply to {ext} output")
            opts[key] = value
    save(obj, dst, **opts)
    if read_frame is None:
        print(f"read  {src.name}: {what} (radians and metres inside)")
        print(f"wrote {dst.name}: angles in degrees")
        return 0
    units, up = DEFAULTS[ext]
    units, up = opts.get("units", units), opts.get("up", up)
    print(f"read  {src.name}: {what}, from {read_frame[0]}, {read_frame[1]} up")
    extra = " (joint centres as markers)" if isinstance(obj, Motion) and ext != ".bvh" else ""
    print(f"wrote {dst.name}: {units}, {up} up{extra}")
    return 0
