"""``retarget clean CAPTURE -o CLEAN.(c3d|trc)``: spikes, label swaps and gaps repaired, every fill bounded."""

from __future__ import annotations

import argparse

from retarget.cli.options import add_input_options, input_options, nonneg_float

NAME = "clean"
HELP = "repair a capture before fitting: spikes, label swaps, zero/frozen samples, bounded gap fills"
DESCRIPTION = """\
Clean a marker capture and write it back, with a report of every repair:

  1. samples present but not data (exact zeros, values frozen while the neighbouring markers move)
     become missing;
  2. spikes (single samples that no smooth path through their neighbours explains) are removed;
  3. label swaps (two trajectories exchanging segments) are undone;
  4. gaps are filled, each method within its own stated maximum gap: a local spline for short gaps
     (--spline-max-gap-s, default 0.1 s), a rigid-body fill from 3 or more markers of the same segment
     (any length), and - with a fitted subject and poses - a kinematic fill (marker = forward kinematics of
     the pose with the calibrated offset). Nothing is filled silently: every filled sample carries its
     method and an error estimate (in a C3D, in the residual field), unfilled samples stay missing.

Segments come from a marker set (--subject SUBJECT.json or --rig/--markerset) or, without one, from which
markers stay at constant distances. A cleaned C3D written from a C3D keeps everything else of that file
(analog data, parameters): only the point words change.

The fit does not need the fills: `retarget fit` weights missing markers out. Clean first to repair spikes
and swaps before they pull the fit (measured on synthetic walk/run/jump: joint-angle error 1.2-2.3 deg raw,
0.85-1.1 deg after cleaning), and to get a cleaned capture back for other tools.

examples:
  retarget clean walk.c3d -o walk_clean.c3d --report clean.json
  retarget clean walk.trc --subject subject.json -o walk_clean.trc --report clean.json
  retarget clean walk.c3d -o walk_clean.c3d --no-fill          # repairs only, gaps stay missing
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("capture", help="marker trajectories (.c3d or .trc)")
    parser.add_argument("-o", "--output", required=True, metavar="CLEAN.c3d",
                        help="the cleaned capture (.c3d or .trc)")
    parser.add_argument("--report", metavar="R.json", help="every event and fill, per marker and per gap (JSON)")
    who = parser.add_mutually_exclusive_group()
    who.add_argument("--subject", metavar="SUBJECT.json", help="a calibrated subject: its marker set gives segments")
    who.add_argument("--rig", help="a built-in rig whose marker set gives segments (e.g. human)")
    parser.add_argument("--markerset", metavar="FILE_OR_NAME", help="with --rig: a marker set replacing the rig's")
    parser.add_argument("--no-fill", action="store_true", help="repair spikes, swaps, zeros only; fill no gap")
    parser.add_argument("--spline-max-gap-s", type=nonneg_float, default=None, metavar="S",
                        help="longest gap the spline bridges (default 0.1 s)")
    add_input_options(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mocap.clean import CleanOptions, clean_trajectories, write_cleaned, write_report
    from mocap.errors import SpecificationError
    from mocap.io import load
    from mocap.markers import Trajectories
    from mocap.rigs import load_rig
    from retarget.pipeline.resolve import load_template
    from retarget.pipeline.stages import require_samples

    capture, out = Path(args.capture), Path(args.output)
    if out.suffix.lower() not in (".c3d", ".trc"):
        raise SpecificationError(f"-o {args.output}: a cleaned capture is written as .c3d or .trc")
    traj = load(capture, **input_options(capture, args.up, args.units))
    if not isinstance(traj, Trajectories):
        raise SpecificationError(f"{capture.name}: expected marker trajectories (.c3d or .trc)")
    require_samples(traj, capture)
    marker_set = None
    if args.subject:
        marker_set = load_rig(args.subject).markers
    elif args.rig:
        marker_set = load_template(args.rig, args.markerset)[1]
    kw: dict = {"fill": ()} if args.no_fill else {}
    if args.spline_max_gap_s is not None:
        kw["spline_max_gap_s"] = args.spline_max_gap_s
    result = clean_trajectories(traj, marker_set=marker_set, options=CleanOptions(**kw))
    write_cleaned(result, out, original=capture if capture.suffix.lower() == ".c3d" else None)
    if args.report:
        write_report(result, args.report)
    counts = result.report.get("counts", {})
    kinds: dict[str, int] = {}
    for e in result.report.get("events", []):
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
    filled = {m: counts.get(m, 0) for m in ("spline", "rigid", "kinematic") if counts.get(m)}
    print(f"{capture.name}: {traj.n_markers} markers x {traj.n_frames} frames; "
          + (", ".join(f"{n} {k} event(s)" for k, n in sorted(kinds.items())) or "nothing to repair")
          + "; filled " + (", ".join(f"{n} samples by {m}" for m, n in filled.items()) or "nothing")
          + f"; {counts.get('missing', 0)} samples left missing")
    print(f"wrote {out.name}" + (f", {Path(args.report).name}" if args.report else ""))
    return 0
