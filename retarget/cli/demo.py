"""``retarget demo``: the whole chain on a synthetic capture, in one command."""

from __future__ import annotations

import argparse

from retarget.cli.options import bounded_float, size_argument

NAME = "demo"
HELP = "synthesise a capture, calibrate, fit, retarget to 'game', extract keys, render a preview and a report"
DESCRIPTION = """\
Runs the main job end to end on built-in defaults, with nothing to prepare:

  1. synthesise a calibration trial (range of motion) and a walking capture of a randomly drawn
     subject (segments scaled, markers misplaced) with realistic artifacts: noise, gaps, label
     swaps, spikes, soft-tissue wobble — and keep the ground truth;
  2. calibrate the subject's segment lengths and marker offsets on the calibration trial;
  3. fit the walking capture by marker IK (CasADi), joint limits as hard bounds;
  4. retarget the motion to the 'game' character (Y up, cm, A-pose, other names and proportions),
     feet planted;
  5. extract keyframes within 10 mm and export glTF;
  6. render a side-by-side preview video (capture + fit | retargeted character);
  7. write a quality report (report.json and report.html with plots, stills, and every figure
     compared with the ground truth).

Everything lands in DIR (default demo_out/). It takes about a minute or two on 2 cores.

examples:
  retarget demo                          # writes demo_out/
  retarget demo -o /tmp/demo --seconds 4 --size 640x360
  retarget demo --seed 7 --motion run
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-o", "--out", default="demo_out", metavar="DIR", help="output folder (default: demo_out)")
    p.add_argument("--motion", default="walk", choices=("walk", "run", "jump", "squat", "reach"),
                   help="the captured motion (default: walk)")
    p.add_argument("--seconds", type=bounded_float(0.0, 600.0, " s"), default=8.0,
                   help="length of the capture, at most 600 s (default: 8 s)")
    p.add_argument("--rate", type=bounded_float(0.0, 1000.0, " Hz"), default=120.0,
                   help="capture rate, at most 1000 Hz (default: 120 Hz)")
    p.add_argument("--target", default="game", help="target rig or .bvh (default: game)")
    p.add_argument("--size", type=size_argument, default=(1280, 720),
                   help="video size WxH, even, 16 to 8192 pixels (default: 1280x720)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the subject and the artifacts")
    p.add_argument("--clean", action="store_true",
                   help="repair the capture's spikes and label swaps before the fit (mocap.clean)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from retarget.pipeline.demo import DemoOptions, run_demo

    opts = DemoOptions(motion=args.motion, seconds=args.seconds, rate=args.rate, target=args.target,
                       size=f"{args.size[0]}x{args.size[1]}", seed=args.seed, progress=not args.quiet,
                       clean=args.clean)
    summary = run_demo(args.out, opts)
    print(summary["text"])
    return 0
