"""``retarget transfer MOTION --target T -o OUT``: a motion played by another character or robot."""

from __future__ import annotations

import argparse

from retarget.cli.options import nonneg_float, positive_float, units_argument

NAME = "transfer"
HELP = "retarget a motion to another character, robot or BVH skeleton (feet planted, limits kept)"
DESCRIPTION = """\
Retarget a motion (a BVH, e.g. the output of `retarget fit`) to another skeleton: a built-in rig
(game, humanoid_robot, robot_arm, human), a rig .json file or the skeleton of any BVH file.

Joints are matched by name (Mixamo, CMU/BVH, Plug-in Gait, our rigs, Left/L/l_/_l/.L sides) and
topology; --map MAP.toml overrides or completes the match (a path, or the name of a map shipped in
retarget/maps). Rest poses are aligned (T vs A pose, bone axes, facing, Y vs Z up, units), rotations
are projected onto the target's DOFs within its limits, the root is scaled by the ratio of leg
lengths, and foot contacts detected on the source are held on the target's floor by IK. For
robot_arm the arm's tool follows the performer's right hand, scaled into the arm's reach.

The report (--report R.json) holds foot_skating_mm (mean sliding per contact phase) beside
foot_skating_naive_mm (the same for a plain rotation copy), floor_penetration_mm, limit_violations,
end_effector_error_mm, jitter (rad/s²), joint_angle_difference_deg and the joint mapping.

examples:
  retarget transfer walk.bvh --target game -o walk_game.bvh --report walk_game.json
  retarget transfer walk.bvh --target humanoid_robot -o walk_robot.bvh
  retarget transfer walk.bvh --target robot_arm -o walk_arm.bvh --report arm.json
  retarget transfer 12_01.bvh --input-units 0.05644 --target mychar.bvh --map mychar.toml -o out.bvh
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", help="the motion to retarget (.bvh)")
    parser.add_argument("--target", required=True,
                        help="game, humanoid_robot, robot_arm, human, a rig .json or a .bvh whose skeleton is used")
    parser.add_argument("--map", dest="map_file", metavar="MAP.toml",
                        help="joint mapping file that overrides or completes the automatic mapping")
    parser.add_argument("-o", "--output", required=True, help="the retargeted motion (.bvh)")
    parser.add_argument("--report", metavar="R.json", help="write the metrics and the mapping as JSON")
    parser.add_argument("--input-units", type=units_argument, help="units of MOTION (BVH default: guessed)")
    parser.add_argument("--input-up", choices=("Y", "Z"), help="up axis of MOTION (BVH default: Y)")
    parser.add_argument("--target-units", type=units_argument, help="units of a target .bvh")
    parser.add_argument("--target-up", choices=("Y", "Z"), help="up axis of a target .bvh")
    parser.add_argument("--units", type=units_argument, help="units of the output BVH (default cm)")
    parser.add_argument("--up", choices=("Y", "Z"), help="up axis of the output BVH (default Y)")
    parser.add_argument("--no-contacts", action="store_true",
                        help="plain rotation copy with scaled root: no contact detection or foot IK")
    parser.add_argument("--hands", action="store_true", help="also pull the target's hands toward the source's")
    parser.add_argument("--root-scale", type=positive_float, help="root trajectory factor (default: leg-length ratio)")
    parser.add_argument("--lowpass-hz", type=nonneg_float, default=0.0, metavar="HZ",
                        help="low-pass the source (zero-phase Butterworth) first, e.g. 10 for a fresh IK fit "
                             "whose jitter would read as foot motion (default: off; batch and demo use 10)")


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from mocap.atomic import atomic_write_text
    from mocap.errors import SpecificationError
    from mocap.filtering import lowpass_motion
    from mocap.io import load, save
    from mocap.motion import Motion
    from retarget.motion_transfer import TransferOptions, transfer
    from retarget.pipeline.resolve import mapping_spec, resolve_target
    from retarget.quality import TRANSFER, quality, quality_line

    src_path = Path(args.motion)
    opts = {k: v for k, v in (("units", args.input_units), ("up", args.input_up)) if v is not None}
    motion = load(src_path, **opts)
    if not isinstance(motion, Motion):
        raise SpecificationError(f"{src_path.name} holds markers, not a motion; fit a skeleton first "
                                 "(`retarget fit`)")
    target = resolve_target(args.target, units=args.target_units, up=args.target_up)
    spec = mapping_spec(args.map_file)
    options = TransferOptions(contacts=not args.no_contacts, hands=args.hands, root_scale=args.root_scale)
    if args.lowpass_hz:
        motion = lowpass_motion(motion, args.lowpass_hz)
    print(f"read  {src_path.name}: {motion.skeleton.n_joints} joints × {motion.n_frames} frames @ "
          f"{motion.rate:.6g} Hz, from {motion.meta.get('source_units', 'm')}, "
          f"{motion.meta.get('source_up', 'Z')} up")
    result = transfer(motion, target, mapping=spec, options=options)
    rep = result.report
    n_map = len(rep["mapping"])
    from_file = sum(1 for v in rep.get("mapping_origin", {}).values() if v == "file")
    print(f"map   {n_map} joints -> {rep['target']}" + (f" ({from_file} from {args.map_file})" if from_file else "")
          + (f", {len(rep.get('chains', {}))} chain joints" if rep.get("chains") else "")
          + f"; transferred in {rep['seconds']:.2f} s ({motion.n_frames / max(rep['seconds'], 1e-9):.0f} frames/s)")
    if rep["mode"] == "humanoid":
        print("feet  skating not measured: " + rep["not_measured"]["foot_skating_mm"]
              if rep["foot_skating_mm"] is None else
              f"feet  skating {rep['foot_skating_mm']:.2f} mm per contact phase (plain copy "
              f"{rep['foot_skating_naive_mm']:.2f} mm), penetration {rep['floor_penetration_mm']:.2f} mm, "
              f"{rep['contact_phases']} phases")
    else:
        print(f"hand  tracking error median {rep['end_effector_error_median_mm']:.2f} mm, max "
              f"{rep['end_effector_error_max_mm']:.2f} mm over {rep['reachable_frames']} reachable frames")
    print(f"limits {rep['limit_violations']} violations, jitter {rep['jitter']:.3g} rad/s²")
    rep["quality"] = quality(rep, TRANSFER)
    print(quality_line(rep["quality"]))
    save_opts = {k: v for k, v in (("units", args.units), ("up", args.up)) if v is not None}
    save(result.motion, args.output, **save_opts)
    print(f"wrote {Path(args.output).name}: {save_opts.get('units', 'cm')}, {save_opts.get('up', 'Y')} up")
    if args.report:
        atomic_write_text(args.report, json.dumps(rep, indent=2, default=_json_default) + "\n")
        print(f"wrote {Path(args.report).name}")
    return 0
