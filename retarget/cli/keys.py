"""``retarget keys MOTION``: reduce a motion to keyframes within a joint-position tolerance."""

from __future__ import annotations

import argparse

from retarget.cli.options import TOLERANCE_MM, add_input_options, input_options, positive_float

NAME = "keys"
HELP = "reduce a motion to keyframes that stay within a joint-position tolerance"
DESCRIPTION = """\
Choose keyframes so that interpolating between them reproduces the motion within the tolerance on
every frame, for every joint (world space, root included) and the tip of every rotating leaf joint.
Keys are forced where a foot contact begins and ends (detected from foot height and speed), so that
the reduction does not make the feet slide.

  --method greedy    extend each span until it fails (fast)
  --method optimal   fewest keys for the bound (breadth-first search over all feasible spans)
  --interp spline    (default) glTF CUBICSPLINE keys whose tangents are the clamped C2 spline through
                     the values: what Blender (which drops the file's tangents) and three.js both play
  --interp slerp     glTF LINEAR; the bound holds for slerp (three.js) and nlerp (Blender)
  --interp cubic     cubic Hermite with tangents fitted per span: fewest keys, but three.js only
                     (Blender drops the tangents; with --gltf-curves readers, the default, the glTF
                     writer adds keys until Blender plays the same curve)
  --gltf-curves keys writes the keys exactly as found (no keys added for the readers)
--method applies to slerp and cubic; spline keys have their own search (pose keys: --per-joint needs
--interp slerp or cubic).

The output format follows the extension of -o:
  .gltf / .glb   glTF 2.0: a node per joint under a Z-up -> Y-up root node, metres, one animation
                 with the keys, and (unless --no-mesh) a skinned bone mesh to look at
  .json          the keys: skeleton, key frames, poses (radians, metres, Z up) and cubic tangents
  .bvh           the motion reconstructed from the keys at the original frame rate

--report R.json writes frames, keys, ratio (keys/frames), max_error_mm, mean_error_mm, seconds (the
search), plus the tolerance, method, interpolation, greedy key count and forced keys.

examples:
  retarget keys walk.bvh --tolerance-mm 10 -o walk_keys.glb
  retarget keys walk.bvh --tolerance-mm 5 --method greedy --interp slerp -o walk_keys.gltf
  retarget keys dance.bvh --tolerance-mm 10 -o dance_keys.json --report dance_keys_report.json
  retarget keys walk.bvh --tolerance-mm 10 -o walk_from_keys.bvh --baseline --report r.json
"""

OUTPUTS = (".gltf", ".glb", ".json", ".bvh")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", help="the motion to reduce (.bvh, or any file mocap.io.load reads as a motion)")
    parser.add_argument("--tolerance-mm", type=TOLERANCE_MM, default=10.0,
                        help="largest joint-position error allowed on any frame, in millimetres, above 0 and "
                             "at most 1000 (default 10)")
    parser.add_argument("--method", choices=("greedy", "optimal"), default="optimal",
                        help="key search (default optimal)")
    parser.add_argument("--interp", choices=("spline", "slerp", "cubic"), default="spline",
                        help="interpolation between keys (default spline: Blender and three.js; "
                             "cubic: three.js only)")
    parser.add_argument("--gltf-curves", choices=("readers", "keys"), default="readers",
                        help="glTF: add keys where a reader would stray from the keys' curve (readers, default) "
                             "or write the keys as they are")
    parser.add_argument("-o", "--output", required=True, help="output file: .gltf, .glb, .json or .bvh")
    parser.add_argument("--report", help="write a JSON report of the reduction here")
    parser.add_argument("--contacts", choices=("auto", "none"), default="auto",
                        help="force keys where foot contacts begin and end (auto: detect them; default)")
    parser.add_argument("--per-joint", action="store_true", help="give every joint its own key times")
    parser.add_argument("--no-tips", action="store_true",
                        help="bound the joints only, not the tips of the rotating leaf joints")
    parser.add_argument("--max-span-s", type=positive_float,
                        help="longest time between two keys, seconds (default: no limit)")
    parser.add_argument("--no-mesh", action="store_true", help="glTF: the skeleton nodes only, no bone mesh")
    parser.add_argument("--baseline", action="store_true",
                        help="also find (by bisection) how many uniformly spaced keys reach the same max "
                             "error, and add it to the report")
    add_input_options(parser)


def _load_motion(path: str, up, units):
    from mocap.errors import SpecificationError
    from mocap.io import load
    from mocap.motion import Motion

    obj = load(path, **input_options(path, up, units))
    if not isinstance(obj, Motion):
        raise SpecificationError(f"{path}: holds {type(obj).__name__}, not a motion (fit a skeleton first)")
    return obj


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from mocap.atomic import atomic_path, atomic_write_text
    from mocap.errors import SpecificationError
    from retarget.keyframes import (
        extract_keyframes,
        save_keyframes_json,
        uniform_baseline,
    )
    from retarget.quality import KEYS, quality, quality_line

    out = Path(args.output)
    ext = out.suffix.lower()
    if ext not in OUTPUTS:
        raise SpecificationError(f"-o {out}: unknown output extension {out.suffix or '(none)'!r}; "
                                 f"use one of {', '.join(OUTPUTS)}")
    if not (args.tolerance_mm > 0):
        raise SpecificationError(f"--tolerance-mm must be positive, got {args.tolerance_mm}")
    motion = _load_motion(args.motion, args.up, args.units)
    meta = motion.meta
    print(f"{Path(args.motion).name}: {motion.n_frames} frames at {motion.rate:g} Hz, "
          f"{motion.skeleton.n_joints} joints (from {meta.get('source_units', '?')}, "
          f"{meta.get('source_up', '?')} up)")
    max_span = None if args.max_span_s is None else max(1, round(args.max_span_s * motion.rate))
    result = extract_keyframes(motion, args.tolerance_mm * 1e-3, method=args.method, interpolation=args.interp,
                               contacts=args.contacts, per_joint=args.per_joint, tips=not args.no_tips,
                               max_span=max_span)
    report = result.report()
    report["input"] = str(args.motion)
    report["output"] = str(out)
    if args.baseline:
        u = uniform_baseline(motion, result.max_error, interpolation=args.interp, tips=not args.no_tips)
        report["uniform_keys"] = u.n_keys
        report["uniform_max_error_mm"] = u.max_error * 1e3
    keys = result.keys
    if ext in (".gltf", ".glb"):
        from mocap.io.gltf import save_gltf

        with atomic_path(out) as tmp:
            save_gltf(keys, tmp, mesh=not args.no_mesh, name=Path(args.motion).stem, curves=args.gltf_curves)
        print(f"wrote {out} (glTF 2.0: Y up, metres; converted from the Z-up world at the root node)")
    elif ext == ".json":
        with atomic_path(out) as tmp:
            save_keyframes_json(keys, tmp, report=report)
        print(f"wrote {out} (keyframes: metres, Z up, radians)")
    else:
        from mocap.io import save

        with atomic_path(out) as tmp:
            save(keys.to_motion(), tmp)
        print(f"wrote {out} (the motion reconstructed from the keys at {motion.rate:g} Hz)")
    extra = "" if not args.baseline else f"; uniform sampling needs {report['uniform_keys']} for the same max error"
    print(f"keys: {report['keys']}/{report['frames']} frames ({100 * report['ratio']:.1f} %), "
          f"max error {report['max_error_mm']:.2f} mm, mean {report['mean_error_mm']:.2f} mm "
          f"(tolerance {args.tolerance_mm:g} mm, {args.method}, {args.interp}, "
          f"{report['forced_keys']} forced by contacts) in {report['seconds']:.2f} s{extra}")
    report["quality"] = quality(report, KEYS)
    print(quality_line(report["quality"]))
    if args.report:
        atomic_write_text(args.report, json.dumps(report, indent=1))
    return 0
