"""``retarget batch``: the whole chain over many clips, resumable, on a process pool or a Dask cluster."""

from __future__ import annotations

import argparse
import os
import sys

from retarget.cli.options import TOLERANCE_MM, bounded_int, size_argument

#: Most local worker processes: a sanity bound (each worker holds its own solver and GL context; more
#: workers than cores only compete for them).
MAX_JOBS = 256

NAME = "batch"
HELP = "run fit → transfer → keys → render over many captures (resumable; local pool or Dask)"
DESCRIPTION = """\
Process many C3D/TRC captures through the pipeline. Each clip gets its own folder in OUT_DIR with the
outputs of every step and a status.json; the batch writes summary.json, summary.csv and index.html
(thumbnails, per-clip status, marker RMS, foot skating, keys ratio, time, errors).

A clip that fails (bad file, marker names that do not match, solver failure) is recorded with its
reason and the others go on; so does a clip whose outputs cannot be written (a full disk, a
directory in the way: the reason names the file; no unfinished file is left in place; a status.json
that could not be written is written once the other clips are done, if the disk allows by then).
A clip whose figures are over their thresholds (the fit's marker error, foot skating or penetration
over 5 mm, a limit violation, keys over their tolerance: see `retarget.quality`) is complete but
"suspect", with its reasons in the summary. The exit code is 1 if any clip failed or summary.json
could not be written, else 3 if any clip is suspect, else 0. Every output is written to a
temporary name and renamed when complete, so re-running the same command after an interruption
(even a kill) skips the clips that are complete with unchanged inputs and options (by content hash)
and redoes the rest. --force redoes everything.

INPUTS are files, folders (searched recursively for .c3d/.trc), globs, or a TOML manifest:

  [[clip]]
  capture = "walk01.c3d"
  subject = "subject.json"      # optional, per clip
  target  = "humanoid_robot"    # optional, per clip

examples:
  retarget batch captures/ --target game --subject subject.json -o out/
  retarget batch 'session1/*.c3d' --target robot.bvh --calibrate-from 'session1/*static*' -o out/ --jobs 2
  retarget batch manifest.toml -o out/ --scheduler tcp://10.0.0.5:8786
  retarget batch captures/ -o out/ --steps fit,transfer      # no keys, no video
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("inputs", nargs="+", metavar="INPUTS", help="capture files, folders, globs or a .toml manifest")
    p.add_argument("--target", default="game",
                   help="built-in rig (game, humanoid_robot, robot_arm) or a target .bvh (default: game)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--subject", help="calibrated subject (.json from 'retarget calibrate') used for every clip")
    g.add_argument("--calibrate-from", metavar="PATTERN",
                   help="calibrate the subject from the first capture matching PATTERN (excluded from the clips)")
    p.add_argument("--rig", default="human", help="capture rig when no subject is given (default: human)")
    p.add_argument("--markerset", help="marker set file (TOML/JSON) or built-in name, e.g. gait2354, for --rig "
                   "(a --subject carries its own calibrated set)")
    p.add_argument("-o", "--out", required=True, metavar="OUT_DIR", help="output folder")
    p.add_argument("--jobs", type=bounded_int(1, MAX_JOBS), default=None,
                   help=f"clips run at once, 1 to {MAX_JOBS}: this process and N-1 spawned worker processes "
                        f"(default: cores = {os.cpu_count()})")
    p.add_argument("--scheduler", metavar="ADDRESS", help="submit clips to this Dask distributed scheduler instead")
    p.add_argument("--steps", default="fit,transfer,keys,render",
                   help="comma-separated steps to run (default: fit,transfer,keys,render)")
    p.add_argument("--tolerance-mm", type=TOLERANCE_MM, default=10.0,
                   help="keyframe error bound, above 0 and at most 1000 mm (default: 10 mm)")
    p.add_argument("--size", type=size_argument, default=(640, 360),
                   help="preview video size WxH, even, 16 to 8192 pixels (default: 640x360)")
    p.add_argument("--clean", action="store_true",
                   help="repair spikes and label swaps of each capture before fitting (a few seconds per clip)")
    p.add_argument("--force", action="store_true", help="redo every clip, even complete ones")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mocap.errors import SpecificationError
    from retarget.pipeline.batch import discover_clips, run_batch

    steps = [s.strip() for s in args.steps.split(",") if s.strip()]
    options = {"tolerance_mm": args.tolerance_mm, "size": f"{args.size[0]}x{args.size[1]}", "rig": args.rig,
               "markerset": args.markerset, "clean": bool(args.clean)}
    subject = args.subject
    inputs = list(args.inputs)
    out = Path(args.out)
    if args.calibrate_from:
        import glob

        matches = sorted(glob.glob(args.calibrate_from, recursive=True))
        if not matches:
            raise SpecificationError(f"--calibrate-from {args.calibrate_from!r} matches no file")
        from retarget.pipeline import calibrate_subject

        subject = str(out / "subject.json")
        print(f"calibrating the subject from {matches[0]} -> {subject}", file=sys.stderr)
        calibrate_subject(matches[0], subject, rig=args.rig, markerset=args.markerset)
        excluded = {str(Path(m).resolve()) for m in matches}
    else:
        excluded = set()
    jobs = [j for j in discover_clips(inputs, out, target=args.target, subject=subject, steps=steps,
                                      options=options) if j.capture not in excluded]
    tty = sys.stderr.isatty() and not args.quiet
    bar = None
    if tty:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="clip", desc="batch")

    def on_result(status, done, total):
        line = f"[{done}/{total}] {status.name}: {status.state}"
        if status.error:
            line += f" — {status.error}"
        elif (status.metrics or {}).get("suspect"):
            line += (" (suspect)" if status.state == "skipped" else "") + " — " + "; ".join(status.metrics["suspect"])
        if bar is not None:
            bar.update(1)
            bar.write(line)
        elif not args.quiet:
            print(line, file=sys.stderr, flush=True)

    summary = run_batch(jobs, out, n_workers=args.jobs, scheduler=args.scheduler, force=args.force,
                        on_result=on_result)
    if bar is not None:
        bar.close()
    n_fail = len(summary.failed)
    for problem in summary.write_errors:
        print(f"retarget batch: error: {problem}", file=sys.stderr)
    print(f"{len(summary.clips) - n_fail}/{len(summary.clips)} clips complete ({len(summary.suspect)} suspect), "
          f"{n_fail} failed, "
          f"{summary.seconds:.1f} s; summary: {out / 'summary.json'}, {out / 'index.html'}")
    return summary.exit_code
