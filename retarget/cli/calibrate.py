"""``retarget calibrate TRIAL -o SUBJECT.json``: the subject's segment lengths and marker offsets."""

from __future__ import annotations

import argparse
import sys

from retarget.cli.options import add_input_options, bounded_int, input_options, positive_float

NAME = "calibrate"
HELP = "fit the subject's segment lengths and marker offsets to a static or range-of-motion trial"
DESCRIPTION = """\
Skeleton fitting before IK (what Vicon's subject calibration and OpenSim's Scale tool do): one joint
least-squares problem over frames chosen from the trial (spread over the motion, fewest gaps) whose
unknowns are a scale per segment, every marker's offset on its segment and the poses of those
frames, within the joint limits. Priors keep offsets near the marker set's placement (scaled with
their segment) and lengths near a uniform scale from the subject's height; left/right segments are
kept similar (--symmetry). A static pose fixes most offsets but cannot separate a segment's length
from the markers along it; a range-of-motion trial (every joint moved) determines both.

SUBJECT.json is a rig file (load it with --subject in `retarget fit`, or as --rig anywhere): the
calibrated skeleton, the marker set with calibrated offsets, the rig's sites scaled, and the
calibration's residuals in its "meta". The report (--report R.json) adds per-segment scales and
lengths with their data-only uncertainty, per-marker residuals and offset changes, the frames used,
and what the trial could not determine (segments without markers, joints that never move).

The trial is expected to start with the subject standing still in one of the rig's calibration
postures (--posture; the human rig's: relaxed = arms at the sides, the default; T; A; all with the
trunk upright, head level and feet flat). Markers cannot fix the zero of some joints (a hand's two
markers 2 cm off are ~14° of wrist rotation; the spine's three joints share a bend any way they
like); the posture fixes them, as OpenSim's Scale setup fixes subtalar, mtp and lumbar angles in its
static pose and Plug-in Gait assumes a flat foot. The report says how far the fitted frames sit from
the posture and warns if the subject clearly was not in it. --reference-frames says where it is held
(default: the still stretch the trial starts with, at most its first second); --posture none
assumes nothing.

--markerset takes a marker-set file (TOML/JSON: marker -> joint, optional offset and weight), an
OpenSim MarkerSet .xml/.osim, or a built-in name: gait2354 (OpenSim's gait2354 pipeline markers).

examples:
  retarget calibrate rom.c3d -o subject.json --report calibration.json
  retarget calibrate static.trc --markerset gait2354 -o subject01.json
  retarget calibrate static.c3d --static --posture T --height 1.82 -o subject.json
  retarget calibrate rom.c3d --markerset mylab.toml --no-symmetry -o subject.json
  retarget calibrate subject01_static.trc --model gait2354.osim --setup Setup_Scale.xml -o subject01.osim
  retarget fit walk.c3d --subject subject.json -o walk.bvh
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("trial", help="a static or range-of-motion capture (.c3d or .trc)")
    p.add_argument("--rig", default="human", help="template rig: a built-in name or a rig .json (default: human)")
    p.add_argument("--markerset", metavar="FILE_OR_NAME",
                   help="marker set (.toml/.json, OpenSim .xml/.osim) or built-in name (gait2354); "
                        "default: the rig's own markers")
    p.add_argument("-o", "--output", required=True, metavar="SUBJECT.json",
                   help="the calibrated subject (rig JSON; with --model, the scaled SCALED.osim)")
    p.add_argument("--model", metavar="MODEL.osim",
                   help="your own OpenSim model: scale it as OpenSim's ScaleTool does (marker-pair factors, marker "
                        "placement on the static pose) and write a scaled .osim that OpenSim opens")
    p.add_argument("--setup", metavar="SETUP_Scale.xml",
                   help="with --model: an OpenSim Scale setup (measurements, marker pairs, weights, time ranges)")
    p.add_argument("--report", metavar="R.json", help="write the calibration report (JSON)")
    p.add_argument("--frames", type=bounded_int(1, 100_000), default=200, metavar="N",
                   help="frames of a moving trial used in the joint problem (default: 200)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--static", dest="static", action="store_true", default=None,
                      help="treat the trial as a static pose (default: decided from the motion)")
    mode.add_argument("--moving", dest="static", action="store_false", help="treat the trial as moving")
    p.add_argument("--height", type=positive_float, metavar="M",
                   help="subject height in metres (default: from the markers)")
    p.add_argument("--offset-prior", type=positive_float, metavar="M",
                   help="σ (m) of the markers' offsets around their nominal placement (default: 0.02; "
                        "0.04 for gait2354, whose placements come from another model)")
    sym = p.add_mutually_exclusive_group()
    sym.add_argument("--symmetry", type=positive_float, default=0.03, metavar="SIGMA",
                     help="σ of the relative left/right length difference (default: 0.03)")
    sym.add_argument("--no-symmetry", dest="symmetry", action="store_const", const=None,
                     help="no left/right symmetry prior")
    add_input_options(p, what="the trial file")
    p.add_argument("--posture", metavar="NAME",
                   help="the calibration posture the subject holds (the rig's names; human: relaxed, T, A; "
                        "default: the rig's default, human: relaxed) or 'none' to assume none")
    p.add_argument("--reference-frames", metavar="A:B|F,F,…",
                   help="trial frames (0-based) where the posture is held, e.g. 0:60 "
                        "(default: the still stretch the trial starts with, at most 1 s; a static trial: all of it)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    if args.model or args.setup:
        return _scale_opensim_model(args)

    from mocap.errors import SpecificationError
    from mocap.io import load
    from mocap.markers import Trajectories
    from mocap.markersets import placement_sigma
    from retarget.calibration import CalibrationOptions, calibrate, save_subject
    from retarget.calibration.posture import parse_frames, rig_reference_posture
    from retarget.pipeline.resolve import load_template, standing_height
    from retarget.pipeline.stages import clean_samples, require_samples, write_json
    from retarget.quality import CALIBRATION, quality, quality_line

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"calibrate: {msg}", file=sys.stderr, flush=True)

    traj = load(args.trial, **input_options(args.trial, args.up, args.units))
    if not isinstance(traj, Trajectories):
        raise SpecificationError(f"{Path(args.trial).name}: expected marker trajectories (.c3d or .trc), "
                                 f"got a {type(traj).__name__}")
    require_samples(traj, args.trial)
    # exact zeros, frozen and far samples are an exporter's "absent", not data: masked, and said on stderr
    traj = clean_samples(traj, log=lambda msg: print(f"calibrate: warning: {Path(args.trial).name}: {msg}; "
                                                     "they are treated as missing", file=sys.stderr))
    say(f"{Path(args.trial).name}: {traj.n_frames} frames at {traj.rate:g} Hz, {traj.n_markers} markers "
        f"(converted from {traj.source_units}, {traj.source_up} up)")
    rig, markers = load_template(args.rig, args.markerset)

    sigma = args.offset_prior or placement_sigma(args.markerset) or CalibrationOptions.offset_prior
    posture = None
    if args.posture != "none":
        frames = parse_frames(args.reference_frames) if args.reference_frames else None
        posture = rig_reference_posture(rig.meta, args.posture, frames=frames, source=f"rig {args.rig!r}")
        if posture is None and frames is not None:
            raise SpecificationError(f"--reference-frames: the rig {args.rig!r} states no calibration posture")
        if posture is not None:
            say(f"calibration posture {args.posture or rig.meta.get('calibration_posture')!r}: {posture.description}")
    options = CalibrationOptions(n_frames=args.frames, static=args.static, height=args.height,
                                 template_height=standing_height(rig) if args.height else None,
                                 symmetry=args.symmetry, offset_prior=sigma, reference_posture=posture,
                                 progress=say)
    result = calibrate(traj, markers, options=options)
    meta = {"trial": str(args.trial), "template_rig": args.rig, "markerset": args.markerset or args.rig}
    save_subject(result, args.output, sites=rig.sites, meta=meta, template_meta=rig.meta,
                 description=f"{rig.skeleton.name} calibrated on {Path(args.trial).name}")
    checked = quality(result.report, CALIBRATION)
    if args.report:
        report = dict(result.report, trial_file=str(args.trial), subject_file=str(args.output), quality=checked)
        write_json(args.report, report)  # NaN (a marker never seen) as null: strict JSON
    for w in result.warnings:
        print(f"calibrate: warning: {w}", file=sys.stderr)
    rep = result.report
    print(f"{args.output}: residual RMS {rep['residuals']['rms_mm']:.1f} mm over "
          f"{len(rep['trial']['markers_used'])} markers, uniform scale {rep['uniform_scale']:.3f}, "
          f"{len(rep['undetermined']['lengths'])} length(s) and {len(rep['undetermined']['offsets'])} "
          f"offset(s) not determined by the trial" + (f"; report {args.report}" if args.report else ""))
    print(quality_line(checked))
    return 0


def _scale_opensim_model(args: argparse.Namespace) -> int:
    """``--model``/``--setup``: OpenSim's Scale problem on the user's model (:func:`retarget.opensim.scale_opensim`)."""
    import json
    from pathlib import Path

    import numpy as np

    from mocap.atomic import atomic_write_text
    from mocap.errors import SpecificationError
    from retarget.opensim import scale_opensim

    if Path(args.output).suffix.lower() != ".osim":
        raise SpecificationError(f"-o {args.output}: with --model the scaled model is written as an .osim")
    if args.setup is None:
        raise SpecificationError("--model needs --setup SETUP_Scale.xml (the marker pairs and weights to scale by)")
    result = scale_opensim(args.setup, model=args.model, static=args.trial, output=args.output)
    rms = None if result.marker_rms is None else round(1e3 * float(result.marker_rms), 3)
    report = {"trial": str(args.trial), "model": str(args.model), "setup": str(args.setup),
              "scaled_model": str(args.output), "static_marker_rms_before_placement_mm": rms,
              "scale_factors": {b: [float(v) for v in np.asarray(f)] for b, f in result.factors.items()}}
    if args.report:
        atomic_write_text(args.report, json.dumps(report, indent=1, allow_nan=False) + "\n")
    print(f"{args.output}: {len(result.factors)} bodies scaled"
          + (f", static-pose marker RMS {rms:.2f} mm before the markers were placed" if rms is not None else "")
          + (f"; report {args.report}" if args.report else ""))
    return 0
