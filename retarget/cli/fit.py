"""``retarget fit CAPTURE -o OUT.bvh --report REPORT.json``: marker IK onto a skeleton."""

from __future__ import annotations

import argparse

from retarget.cli.options import add_input_options, bounded_float, input_options, nonneg_float

NAME = "fit"
HELP = "fit a skeleton to marker trajectories (inverse kinematics) and write the motion"
DESCRIPTION = """\
Fit the joint angles of a skeleton to a marker capture, frame by frame, with hard joint limits.

The skeleton and its markers come from a calibrated subject (--subject SUBJECT.json, from
`retarget calibrate`) or a built-in rig (--rig, default human); --markerset replaces the marker set:
a built-in name (gait2354: OpenSim's gait2354 markers), an OpenSim MarkerSet .xml/.osim, or a TOML/JSON
file (marker -> {segment, offset, weight}; see mocap/markersets/toml_file.py). With --subject, the
subject's calibrated offsets are kept for the markers it has: the file then gives weights (0 leaves a
marker out of the fit and of its residuals) and markers the subject lacks. Capture labels
are matched to the marker names exactly, then without a "subject:" prefix, then ignoring case; the
report lists the markers that are missing and the labels that are unknown.

The report (JSON) holds the marker RMS and largest error of every frame, each marker's RMS, the
iterations and status of every frame, the frames over the thresholds (OpenSim's guidance: RMS 2 cm,
max 4 cm) and the joint-limit violations of the written motion; its "quality" section and the
printed "quality:" line name every figure over its threshold (marker RMS over the RMS threshold, more
than 5 % of the frames failing, a limit violation). Samples that are present but not data (exact
zeros, frozen values, far from the body) are treated as missing, with a warning naming them. When a
C3D stores Plug-in Gait angles, the report compares the fitted hip, knee and ankle angles with them
(model_output_angles). Outputs are written to a temporary file and renamed. Exit status: 0 done,
1 with --strict when frames fail the thresholds, 2 bad input.

examples:
  retarget fit walk.c3d --subject subject.json -o walk.bvh --report walk_report.json
  retarget fit walk.trc --rig human -o walk.bvh --mot walk.mot --report r.json --plots plots/
  retarget fit walk.c3d --markerset my_markers.toml -o walk.bvh --report r.json --loss huber
  retarget fit subject01_walk1.trc --subject subject01.json --markerset gait2354 -o walk.bvh --report r.json
  retarget fit run.c3d -o run.bvh --report r.json --method ipopt        # the reference solver
  retarget fit subject01_walk1.trc --model subject01.osim --setup Setup_IK.xml -o walk.mot --report r.json
"""


#: Millimetre options (thresholds, the robust scale): above 0 and at most 10 m.
_mm = bounded_float(0.0, 10_000.0, " mm")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("capture", help="marker trajectories (.c3d or .trc)")
    who = parser.add_mutually_exclusive_group()
    who.add_argument("--subject", metavar="SUBJECT.json", help="a calibrated subject (rig JSON)")
    who.add_argument("--rig", default="human", help="a built-in rig (default: human) or a rig .json")
    who.add_argument("--model", metavar="MODEL.osim",
                     help="your own OpenSim model: solve OpenSim's IK problem on it and write OUT.mot (OpenSim "
                          "coordinate names, degrees) and OpenSim's marker-error table beside it")
    parser.add_argument("--clean", action="store_true",
                        help="repair spikes and label swaps before fitting (mocap.clean; a few seconds per capture; "
                             "gaps are not filled: the IK weights missing markers out)")
    parser.add_argument("--setup", metavar="SETUP.xml",
                        help="with --model: an OpenSim IK setup (marker and coordinate task weights, time range)")
    parser.add_argument("--markerset", metavar="FILE",
                        help="marker set replacing the rig's: a built-in name (gait2354), .toml/.json, "
                             "or OpenSim .xml/.osim")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.bvh",
                        help="the fitted motion (.bvh; with --model, OUT.mot)")
    parser.add_argument("--mot", metavar="OUT.mot", help="also write the joint coordinates as an OpenSim .mot")
    parser.add_argument("--report", required=True, metavar="REPORT.json", help="the fit report")
    parser.add_argument("--plots", metavar="DIR", help="write residual plots (PNG) into DIR")
    parser.add_argument("--method", choices=("lm", "ipopt", "sqp"), default="lm",
                        help="solver: lm (default, compiled Levenberg-Marquardt), ipopt, sqp")
    parser.add_argument("--loss", choices=("squared", "huber", "cauchy"), default="squared",
                        help="marker error loss; huber/cauchy resist spikes (default: squared)")
    parser.add_argument("--robust-scale-mm", type=_mm, default=10.0,
                        help="scale of the robust loss, mm (default 10)")
    parser.add_argument("--damping", type=nonneg_float, default=None,
                        help="λ of the damping towards the neighbouring frames, m²/rad² (default: from the "
                             "capture's noise, 1e-3 at 2 mm)")
    parser.add_argument("--single-pass", action="store_true",
                        help="one causal pass instead of forward + backward (lags by a fraction of a frame)")
    parser.add_argument("--rms-threshold-mm", type=_mm, default=20.0, help="failing-frame RMS (default 20)")
    parser.add_argument("--max-threshold-mm", type=_mm, default=40.0, help="failing-frame max error (default 40)")
    parser.add_argument("--strict", action="store_true", help="exit 1 when any frame fails the thresholds")
    parser.add_argument("--no-compile", action="store_true", help="do not compile with gcc (slower)")
    add_input_options(parser, what="the capture")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no summary")


def _mot_table(motion):
    import numpy as np

    from mocap.io import CoordinateTable

    sk = motion.skeleton
    return CoordinateTable(sk.dof_names, motion.q, motion.times, motion.rate, ~np.asarray(sk.dof_is_rotation),
                           name="Coordinates", meta={"source": "retarget fit"})


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    import numpy as np

    from mocap.errors import SpecificationError
    from mocap.io import load, save
    from mocap.markers import Trajectories
    from mocap.rigs import load_rig
    from retarget.ik import IKOptions, MarkerIK
    from retarget.ik.model_angles import model_angle_comparison
    from retarget.ik.report import plot_report, write_report
    from retarget.pipeline.stages import clean_samples, require_samples
    from retarget.quality import FIT, quality, quality_line

    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, flush=True)

    capture = Path(args.capture)
    if args.model or args.setup:
        return _fit_opensim_model(args, say)
    if Path(args.output).suffix.lower() != ".bvh":
        raise SpecificationError(f"-o {args.output}: the fitted motion is written as .bvh")
    if args.mot and Path(args.mot).suffix.lower() not in (".mot", ".sto"):
        raise SpecificationError(f"--mot {args.mot}: expected a .mot file name")
    traj = load(capture, **input_options(capture, args.up, args.units))
    if not isinstance(traj, Trajectories):
        raise SpecificationError(f"{capture.name}: expected marker trajectories (.c3d or .trc), "
                                 f"got a {type(traj).__name__}")
    require_samples(traj, capture)
    # exact zeros, frozen and far samples are an exporter's "absent", not data: masked, and said on stderr
    traj = clean_samples(traj, log=lambda msg: print(f"retarget fit: warning: {capture.name}: {msg}; "
                                                     "they are treated as missing", file=sys.stderr))
    say(f"read {capture.name}: {traj.n_markers} markers x {traj.n_frames} frames @ {traj.rate:.6g} Hz "
        f"(from {traj.source_units}, {traj.source_up} up)")
    rig = load_rig(args.subject) if args.subject else load_rig(args.rig)
    markers = rig.markers
    if args.markerset:
        from mocap.markersets import keep_calibrated_offsets, load_marker_set

        markers = load_marker_set(args.markerset, rig.skeleton, base=rig.markers)
        if args.subject:
            markers, kept = keep_calibrated_offsets(markers, rig.markers)
            if kept:
                say(f"--markerset with --subject: the calibrated offsets of {kept} marker(s) are kept; "
                    f"{Path(args.markerset).name} gives their weights and any marker the subject lacks")
    kw = {} if args.damping is None else {"damping": args.damping}
    options = IKOptions(method=args.method, loss=args.loss, robust_scale=args.robust_scale_mm / 1e3,
                        rms_threshold=args.rms_threshold_mm / 1e3, max_threshold=args.max_threshold_mm / 1e3,
                        passes=1 if args.single_pass else 2, compile=False if args.no_compile else None, **kw)
    if args.clean:
        from mocap.rigs import Rig
        from retarget.pipeline.stages import repair_capture

        traj = repair_capture(traj, Rig(rig.skeleton, markers, rig.sites), log=say)
    solver = MarkerIK(markers, options=options, log=say)
    progress = (not args.quiet) and sys.stderr.isatty() and traj.n_frames >= 500
    result = solver.solve(traj, progress=progress, source=capture.name)
    match = result.match
    if match.missing or match.unknown or match.renamed:
        say(f"markers: {match.describe()}")
    save(result.motion, args.output)
    if args.mot:
        save(_mot_table(result.motion), args.mot)
    report = result.report()
    report["capture"] = capture.name
    report["outputs"] = {"bvh": Path(args.output).name, "mot": Path(args.mot).name if args.mot else None}
    if args.plots:
        report["plots"] = [p.name for p in plot_report(result, args.plots)]
    report["quality"] = quality(report, FIT)
    failing = report["failing_frames"]
    good = np.ones(result.motion.n_frames, dtype=bool)
    good[np.asarray(failing, dtype=int)] = False
    angles = model_angle_comparison(traj.model_outputs, result.motion.skeleton, result.motion.q, good)
    if angles is not None:
        report["model_output_angles"] = angles
    write_report(report, args.report)
    s = report["summary"]
    say(f"fitted {report['frames']} frames in {report['seconds']:.2f} s ({report['frames_per_second']:.0f} frames/s, "
        f"{report['solver']['method']}{', compiled' if report['solver']['compiled'] else ''}): "
        f"marker RMS mean {s['marker_rms_mm_mean']} mm, worst frame {s['marker_rms_mm_max']} mm, "
        f"largest error {s['marker_max_mm_max']} mm; {len(failing)} frame(s) over "
        f"{report['thresholds']['rms_mm']:g}/{report['thresholds']['max_mm']:g} mm; "
        f"{report['limit_violations']} limit violations")
    say(quality_line(report["quality"]))
    if angles is not None:
        say("the file's Plug-in Gait angles vs ours (mean difference, correlation): " + ", ".join(
            f"{r['output']} {r['component']} {r['mean_diff_deg']:+.1f}° r {r['correlation']}" for r in angles["compared"]))
    say(f"wrote {Path(args.output).name}" + (f", {Path(args.mot).name}" if args.mot else "")
        + f", {Path(args.report).name}" + (f", plots in {args.plots}" if args.plots else ""))
    return 1 if (args.strict and failing) else 0


def _fit_opensim_model(args: argparse.Namespace, say) -> int:
    """``--model``/``--setup``: OpenSim's IK problem on the user's model (:func:`retarget.opensim.fit_opensim`)."""
    import json
    from pathlib import Path

    from mocap.atomic import atomic_write_text
    from mocap.errors import SpecificationError
    from retarget.opensim import fit_opensim

    if Path(args.output).suffix.lower() not in (".mot", ".sto"):
        raise SpecificationError(f"-o {args.output}: with --model the coordinates are written as an OpenSim .mot")
    if args.up or args.units:
        raise SpecificationError("--up/--units do not apply with --model: the model and its TRC are OpenSim's (Y up)")
    result, report = fit_opensim(args.capture, model=args.model, setup=args.setup, output=args.output,
                                 log=None if args.quiet else say)
    report = dict(report, capture=Path(args.capture).name, outputs={"mot": Path(args.output).name})
    atomic_write_text(args.report, json.dumps(report, indent=1, allow_nan=False, default=float) + "\n")
    rms = report.get("marker_rms_mm", {})
    say(f"fitted {Path(args.capture).name} on {Path(args.model or '').name or 'the setup model'}: marker RMS "
        f"mean {rms.get('mean', float('nan')):.2f} mm, max {rms.get('max', float('nan')):.2f} mm; wrote "
        f"{Path(args.output).name} and {Path(args.report).name}")
    return 0
