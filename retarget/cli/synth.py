"""``retarget synth OUT.(c3d|trc) --motion NAME --truth TRUTH.npz``: a synthetic capture with its ground truth."""

from __future__ import annotations

import argparse

from retarget.cli.options import nonneg_float, nonneg_int, positive_float

NAME = "synth"
HELP = "make a synthetic capture of a procedural motion, with its ground truth"
DESCRIPTION = """\
Capture a procedural motion of a synthetic subject and write the markers (.c3d or .trc) and the
ground truth (.npz: clean markers, joint angles, joint positions, foot contacts, the subject, and a
mask and record of every artifact).

Every artifact is off unless an option asks for it: a bare `retarget synth` writes the clean truth.
--realistic turns on a plausible studio mix (0.7 mm noise, 2 % gaps, 2 swaps, 4 spikes, 3 mm soft
tissue); explicit options override it. --cameras N films the subject with N virtual cameras instead
(projection with lens distortion, occlusion by the body, --pixel-noise, triangulation), so gaps and
errors arise the way they do in a studio.

The subject is the `human` rig unless --subject-scale (each segment within ±s), --height-scale or
--misplace-mm (each marker moved along the skin by up to m mm) draw a new one, or --subject replays
a given one (a subject JSON from --subject-out or from skeleton fitting). --subject-out writes the
true subject in the rig JSON format that skeleton fitting produces.

Inside, the capture is in metres with Z up; the file is written in its format's convention (C3D mm,
Z up; TRC mm, Y up) unless --units/--up say otherwise.

motions:
{motions}

examples:
  retarget synth walk.c3d --motion walk --truth walk_truth.npz
  retarget synth rom.c3d --motion rom --subject-scale 0.1 --misplace-mm 15 --subject-out subject.json \\
      --truth rom_truth.npz --seed 3
  retarget synth walk.c3d --motion walk --subject subject.json --realistic --truth walk_truth.npz --seed 4
  retarget synth run.trc --motion run --cameras 10 --pixel-noise 0.5 --truth run_truth.npz
"""


def _motions_text() -> str:
    from mocap.synth.motion_names import DEFAULT_SECONDS, MOTION_HELP

    return "\n".join(f"  {n:<6} {h} (default {DEFAULT_SECONDS[n]:g} s)" for n, h in MOTION_HELP.items())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from mocap.synth.motion_names import MOTION_NAMES

    parser.description = DESCRIPTION.format(motions=_motions_text())
    parser.add_argument("output", help="the capture to write (.c3d or .trc)")
    parser.add_argument("--truth", required=True, metavar="TRUTH.npz", help="where to write the ground truth")
    g = parser.add_argument_group("motion")
    g.add_argument("--motion", default="walk", choices=MOTION_NAMES, help="the procedural motion (default: walk)")
    g.add_argument("--seconds", type=positive_float, help="duration (default: the motion's, see above)")
    g.add_argument("--rate", type=positive_float, default=120.0, help="frames per second (default: 120)")
    g.add_argument("--speed", type=positive_float, default=1.0, help="tempo factor 0.5..1.6 (default: 1)")
    g.add_argument("--seed", type=int, default=0, help="random seed (default: 0); the same seed gives the same capture")
    g = parser.add_argument_group("subject")
    g.add_argument("--subject", metavar="SUBJECT.json", help="capture this subject (rig JSON) instead of drawing one")
    g.add_argument("--subject-scale", type=nonneg_float, metavar="S",
                   help="draw each segment's length scale within ±S (e.g. 0.15)")
    g.add_argument("--height-scale", type=positive_float, metavar="H",
                   help="overall size of the drawn subject (default: 1)")
    g.add_argument("--misplace-mm", type=nonneg_float, metavar="MM",
                   help="move each marker's true offset along the skin by up to MM millimetres")
    g.add_argument("--subject-out", metavar="SUBJECT.json", help="also write the true subject (rig JSON)")
    g = parser.add_argument_group("artifacts (all off by default)")
    g.add_argument("--realistic", action="store_true", help="a plausible studio mix (see above)")
    g.add_argument("--noise-mm", type=nonneg_float, metavar="SIGMA", help="Gaussian noise σ per coordinate (mm)")
    g.add_argument("--gap-fraction", type=nonneg_float, metavar="P", help="fraction of all samples dropped as gaps")
    g.add_argument("--swaps", type=nonneg_int, metavar="N", help="label swaps between nearby markers")
    g.add_argument("--spikes", type=nonneg_int, metavar="N", help="single-frame outliers of 3-10 cm")
    g.add_argument("--soft-tissue-mm", type=nonneg_float, metavar="MM", help="soft-tissue wobble amplitude (mm)")
    g = parser.add_argument_group("optical studio")
    g.add_argument("--cameras", type=nonneg_int, default=0, metavar="N", help="film with N cameras (0: off)")
    g.add_argument("--pixel-noise", type=nonneg_float, default=0.0, metavar="PX", help="2-D noise σ in pixels")
    g = parser.add_argument_group("output file")
    g.add_argument("--units", choices=("m", "cm", "mm"), help="units of the written file (default: the format's)")
    g.add_argument("--up", choices=("Y", "Z"), help="up axis of the written file (default: the format's)")


#: the writers' conventions, for the message
_FORMAT_FRAME = {".c3d": ("mm", "Z"), ".trc": ("mm", "Y")}


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    import numpy as np

    from mocap.atomic import atomic_write_text
    from mocap.errors import SpecificationError
    from mocap.rigs import Rig, rig_from_file
    from mocap.synth import (
        ArtifactSpec,
        CaptureSpec,
        MotionSpec,
        OpticalSpec,
        SubjectSpec,
        synthesize,
    )

    out, truth_path = Path(args.output), Path(args.truth)
    ext = out.suffix.lower()
    if ext not in _FORMAT_FRAME:
        raise SpecificationError(f"{out.name}: the capture must be .c3d or .trc, not {out.suffix or 'no extension'!r}")
    if truth_path.suffix.lower() != ".npz":
        raise SpecificationError(f"{truth_path.name}: the truth file must end in .npz")
    from mocap.io import save

    drawing = {"--subject-scale": args.subject_scale, "--height-scale": args.height_scale,
               "--misplace-mm": args.misplace_mm}
    if args.subject:
        given = [k for k, v in drawing.items() if v is not None]
        if given:
            raise SpecificationError(f"--subject replays a given subject; {', '.join(given)} would draw a new one "
                                     "(use one or the other)")
        subject: Rig | SubjectSpec = rig_from_file(args.subject)
    else:
        subject = SubjectSpec(height_scale=1.0 if args.height_scale is None else args.height_scale,
                              segment_scale=args.subject_scale or 0.0,
                              misplace_m=(args.misplace_mm or 0.0) / 1000.0)
    overrides = {k: v for k, v in (("noise_mm", args.noise_mm), ("gap_fraction", args.gap_fraction),
                                   ("swaps", args.swaps), ("spikes", args.spikes),
                                   ("soft_tissue_mm", args.soft_tissue_mm)) if v is not None}
    artifacts = ArtifactSpec.realistic(**overrides) if args.realistic else ArtifactSpec(**overrides)
    if args.pixel_noise and not args.cameras:
        raise SpecificationError("--pixel-noise needs the optical studio (--cameras N)")
    spec = CaptureSpec(MotionSpec(args.motion, args.seconds, args.rate, args.speed), subject, artifacts,
                       OpticalSpec(cameras=args.cameras, pixel_noise_px=args.pixel_noise))
    traj, truth = synthesize(spec, rng=args.seed)

    opts = {k: v for k, v in (("units", args.units), ("up", args.up)) if v is not None}
    save(traj, out, **opts)
    truth.save(truth_path)
    if args.subject_out:
        atomic_write_text(args.subject_out, json.dumps(json.loads(truth.subject_json), indent=1) + "\n")

    s = truth.artifact_summary()
    units, up = opts.get("units", _FORMAT_FRAME[ext][0]), opts.get("up", _FORMAT_FRAME[ext][1])
    print(f"synth: {args.motion}, {(traj.n_frames - 1) / traj.rate:.3g} s at {traj.rate:g} Hz -> "
          f"{traj.n_frames} frames x {traj.n_markers} markers (seed {args.seed})")
    if args.subject:
        print(f"subject: {args.subject} (given)")
    else:
        sc = truth.segment_scales
        mis = np.linalg.norm(truth.marker_offsets - truth.nominal_marker_offsets, axis=1)
        print(f"subject: segment scales {sc.min():.3f}..{sc.max():.3f}, "
              f"markers misplaced up to {mis.max() * 1000:.1f} mm")
    parts = []
    if artifacts.noise_mm:
        parts.append(f"noise {artifacts.noise_mm:g} mm")
    if s["dropout_fraction"]:
        parts.append(f"gaps {100 * s['dropout_fraction']:.2f} %")
    if s["swaps"]:
        parts.append(f"{s['swaps']} swaps")
    if s["spikes"]:
        parts.append(f"{s['spikes']} spikes")
    if artifacts.soft_tissue_mm:
        parts.append(f"soft tissue {artifacts.soft_tissue_mm:g} mm (rms {s['soft_tissue_rms_mm']:.2f} mm)")
    print("artifacts: " + (", ".join(parts) if parts else "none (clean capture)"))
    if args.cameras:
        print(f"optical: {args.cameras} cameras, {args.pixel_noise:g} px noise; "
              f"occluded {100 * s['occluded_fraction']:.2f} % of samples; "
              f"3-D error median {s['measurement_error_median_mm']:.3f} mm, "
              f"p95 {s['measurement_error_p95_mm']:.3f} mm")
    written = [f"{out} (converted from metres, Z up to {units}, {up} up)", str(truth_path)]
    if args.subject_out:
        written.append(str(args.subject_out))
    print("wrote " + ", ".join(written))
    return 0
