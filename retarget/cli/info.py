"""``retarget info FILE``: what a capture or motion file holds."""

from __future__ import annotations

import argparse

from retarget.cli.options import add_input_options, input_options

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

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="a .c3d, .trc, .bvh or .mot file")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    add_input_options(parser, what="the file")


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
