"""Retargeting figures: feet, limits, checks, robot arm and real BVH files.

Synthetic walk, run and jump (``mocap.synth``, the ``human`` rig) go to ``game`` (as shipped and with
its knee limits corrected), ``humanoid_robot`` and ``robot_arm``; the identity, scale and rest-pose
checks run on the walk; every BVH in ``tests/data/real/bvh`` serves as a source and as a target.
Prints tables and, as the last line, JSON with the figures.

The speed section first: the demo's walk (8 s at 120 Hz, fitted; from ``--demo-dir`` as ``retarget
demo`` wrote it, else synthesised and fitted here like the demo does) retargeted to ``game`` with the
compiled LM contact IK and with IPOPT (``TransferOptions.ik_method``), side by side in one run: frames
per second, foot skating, penetration and limit violations of each.

Usage: python bench/transfer.py [--seconds 4] [--rate 60] [--frames 240] [--demo-dir DIR] [--speed-only]
"""

from __future__ import annotations

import argparse
import json
import time
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mocap.filtering import lowpass_motion
from mocap.io import bvh, load
from mocap.kinematics import forward_kinematics
from mocap.motion import Motion
from mocap.rigs import load_rig, rig_from_dict
from mocap.sample_validity import mask_invalid_samples
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, SubjectSpec, draw_subject_rig, make_motion, synthesize
from retarget.ik import MarkerIK
from retarget.motion_transfer import TransferOptions, transfer

REAL = Path(__file__).resolve().parent.parent / "tests" / "data" / "real" / "bvh"
UNITS = {"cmu_12_01_walk_cgspeed.bvh": 0.05644}


def directions(sk, q, names):
    P = forward_kinematics(sk, q)[..., :3, 3]
    out = []
    for n in names:
        j = sk.joint_index(n)
        d = P[:, sk.children(j)[0]] - P[:, j]
        out.append(d / np.linalg.norm(d, axis=-1, keepdims=True))
    return np.stack(out, axis=1)


def max_angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1))).max())


def feet_row(label, rep, seconds):
    return {"case": label, "skating_mm": rep["foot_skating_mm"], "skating_max_mm": rep["foot_skating_max_mm"],
            "naive_mm": rep["foot_skating_naive_mm"], "penetration_mm": rep["floor_penetration_mm"],
            "naive_penetration_mm": rep["floor_penetration_naive_mm"], "violations": rep["limit_violations"],
            "phases": rep["contact_phases"], "jitter": rep["jitter"], "jitter_naive": rep["jitter_naive"],
            "angle_deg": rep["joint_angle_difference_deg"]["mean"], "seconds": seconds}


def real_motion(name, frames, rate):
    m = load(REAL / name, **({"units": UNITS[name]} if name in UNITS else {}))
    step = max(1, round(m.rate / rate))
    return Motion(m.skeleton, m.q[: frames * step : step], m.rate / step, dict(m.meta))


def smooth_fit(motion: Motion) -> Motion:
    """``retarget.pipeline.stages.smooth_fit`` (not imported: ``bench/render.py`` shadows the ``render``
    package that the pipeline imports when this file runs as a script)."""
    return lowpass_motion(motion, min(10.0, 0.45 * motion.rate))


def demo_walk(demo_dir: str | None):
    """The demo's fitted walk (smoothed as the pipeline does) and the source rig's sites."""
    if demo_dir is not None:
        rig = load_rig(str(Path(demo_dir) / "subject.json"))
        return smooth_fit(load(Path(demo_dir) / "walk_fit.bvh", units="cm")), rig.sites
    rng = np.random.default_rng(0)
    subject = draw_subject_rig(SubjectSpec(height_scale=float(rng.uniform(0.93, 1.07)), segment_scale=0.10,
                                           misplace_m=0.015), rng=rng)
    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=8.0, rate=120.0), subject=subject,
                                        artifacts=ArtifactSpec.realistic()), rng=rng)
    fit = MarkerIK(subject.markers).solve(mask_invalid_samples(capture)[0])
    return smooth_fit(fit.motion), subject.sites


def speed(demo_dir: str | None) -> dict:
    """Transfer of the demo walk to game, LM vs IPOPT contact IK (best of two runs after a warm-up)."""
    walk, sites = demo_walk(demo_dir)
    game = load_rig("game")
    out = {"frames": walk.n_frames, "rate": walk.rate}
    t0 = time.perf_counter()
    transfer(walk, game, source_sites=sites)  # compiles (or loads) the point IK library once
    out["first_call_seconds"] = time.perf_counter() - t0
    for method in ("lm", "ipopt"):
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            rep = transfer(walk, game, source_sites=sites, options=TransferOptions(ik_method=method)).report
            times.append(time.perf_counter() - t0)
        out[method] = {"seconds": min(times), "frames_per_second": walk.n_frames / min(times),
                       "skating_mm": rep["foot_skating_mm"], "skating_max_mm": rep["foot_skating_max_mm"],
                       "penetration_mm": rep["floor_penetration_mm"], "violations": rep["limit_violations"],
                       "jitter": rep["jitter"], "ik": rep["ik"]}
        r = out[method]
        print(f"walk -> game {method:5s}: {r['seconds']:.3f} s, {r['frames_per_second']:.0f} frames/s (contact IK "
              f"{r['ik']['seconds']:.3f} s, {walk.n_frames / r['ik']['seconds']:.0f} frames/s), skating "
              f"{r['skating_mm']:.4f} mm (max {r['skating_max_mm']:.4f}), penetration {r['penetration_mm']:.2e} mm, "
              f"{r['violations']} violations, IK {r['ik']}")
    out["speedup"] = out["ipopt"]["seconds"] / out["lm"]["seconds"]
    out["loadavg"] = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else None
    print(f"speed-up {out['speedup']:.2f}x; load average {out['loadavg']}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--rate", type=float, default=60.0)
    ap.add_argument("--frames", type=int, default=240, help="frames of each real BVH")
    ap.add_argument("--demo-dir", help="a `retarget demo` output folder (walk_fit.bvh, subject.json)")
    ap.add_argument("--speed-only", action="store_true", help="only the speed section")
    args = ap.parse_args()
    speed_figures = speed(args.demo_dir)
    if args.speed_only:
        print(json.dumps({"speed": speed_figures}))
        return
    human = load_rig("human")
    motions = {n: make_motion(MotionSpec(n, seconds=args.seconds, rate=args.rate), rng=0, subject=human)
               for n in ("walk", "run", "jump")}
    targets = {"game": load_rig("game"), "humanoid_robot": load_rig("humanoid_robot")}
    out: dict = {"speed": speed_figures, "feet": [], "checks": {}, "robot_arm": [], "real_source": [],
                 "real_target": []}

    print(f"{'case':28s} {'skate mm':>9s} {'max':>6s} {'naive':>8s} {'pen mm':>7s} {'viol':>4s} "
          f"{'jitter':>7s} {'naive':>7s} {'s':>5s}")
    for mname, m in motions.items():
        for tname, rig in targets.items():
            t0 = time.perf_counter()
            rep = transfer(m, rig).report
            row = feet_row(f"{mname} -> {tname}", rep, time.perf_counter() - t0)
            out["feet"].append(row)
            print(f"{row['case']:28s} {row['skating_mm']:9.2f} {row['skating_max_mm']:6.2f} {row['naive_mm']:8.2f} "
                  f"{row['penetration_mm']:7.2f} {row['violations']:4d} {row['jitter']:7.1f} "
                  f"{row['jitter_naive']:7.1f} {row['seconds']:5.1f}")

    walk = motions["walk"]
    truth = dict(zip(walk.meta["contact_sites"], np.asarray(walk.meta["site_contacts"]).T))
    rot = walk.skeleton.dof_is_rotation
    checks = out["checks"]
    checks["identity_rotation_copy_rad"] = float(np.abs(
        transfer(walk, walk.skeleton, options=TransferOptions(contacts=False)).motion.q - walk.q).max())
    checks["identity_truth_contacts_rad"] = float(np.abs(
        transfer(walk, human, source_contacts=truth).motion.q - walk.q).max())
    det = transfer(walk, human).motion.q - walk.q
    checks["identity_detected_contacts_rad_max"] = float(np.abs(det).max())
    checks["identity_detected_contacts_rad_mean"] = float(np.abs(det[:, rot]).mean())
    for f in (0.5, 2.0):
        r = transfer(walk, walk.skeleton.scaled(f), source_contacts=truth).motion.q
        checks[f"scale_{f:g}_angles_rad"] = float(np.abs(r[:, rot] - walk.q[:, rot]).max())
        checks[f"scale_{f:g}_root_m"] = float(np.abs(r[:, ~rot] - f * walk.q[:, ~rot]).max())
    d = json.loads(resources.files("mocap.rigs").joinpath("human.json").read_text())
    for j in d["joints"]:
        if j["name"] in ("shoulder_l", "shoulder_r"):
            j["rest_rotation"] = Rotation.from_euler("x", (-45 if j["name"][-1] == "l" else 45),
                                                     degrees=True).as_matrix().tolist()
            for dof in j["dofs"]:
                dof.pop("limits_deg", None)
    apose = rig_from_dict(d, source="apose")
    d2 = json.loads(resources.files("mocap.rigs").joinpath("human.json").read_text())
    d2["joints"][0]["rest_rotation"] = Rotation.from_euler("z", 90, degrees=True).as_matrix().tolist()
    facing = rig_from_dict(d2, source="facing_y")
    as_bvh = bvh.parse(bvh.to_text(walk).encode(), source="human.bvh").skeleton
    names = [n for n in walk.skeleton.joint_names if walk.skeleton.children(walk.skeleton.joint_index(n))]
    ref = directions(walk.skeleton, walk.q, names)
    for label, tgt in (("apose", apose), ("facing_y", facing), ("bvh_axes_yup_cm", as_bvh)):
        r = transfer(walk, tgt, options=TransferOptions(contacts=False)).motion
        checks[f"rest_{label}_bone_direction_deg"] = max_angle_deg(ref, directions(r.skeleton, r.q, names))
    print("\nchecks:", json.dumps(checks, indent=1))

    for mname, m in motions.items():
        rep = transfer(m, "robot_arm").report
        row = {"motion": mname, "median_mm": rep["end_effector_error_median_mm"],
               "max_mm": rep["end_effector_error_max_mm"], "reachable": rep["reachable_frames"],
               "frames": rep["frames"], "violations": rep["limit_violations"]}
        out["robot_arm"].append(row)
        print(f"robot_arm {mname:5s}: hand tracking median {row['median_mm']:.4f} mm, max {row['max_mm']:.4f} mm, "
              f"{row['reachable']}/{row['frames']} frames reachable, {row['violations']} violations")

    if REAL.is_dir():
        print(f"\n{'real BVH':42s} {'skate mm':>9s} {'naive':>8s} {'pen':>5s} {'viol':>4s} {'phases':>6s} {'map':>4s}")
        for f in sorted(REAL.glob("*.bvh")):
            m = real_motion(f.name, args.frames, args.rate)
            for tname in ("humanoid_robot", "game"):
                rep = transfer(m, targets[tname]).report
                row = {"file": f.name, "target": tname, **feet_row("", rep, 0.0), "mapped": len(rep["mapping"]),
                       "auto": set(rep["mapping_origin"].values()) == {"auto"}}
                out["real_source"].append(row)
                print(f"{f.stem[:26] + ' -> ' + tname:42s} {row['skating_mm']:9.2f} {row['naive_mm']:8.2f} "
                      f"{row['penetration_mm']:5.2f} {row['violations']:4d} {row['phases']:6d} {row['mapped']:4d}")
            rep = transfer(walk, m).report
            row = {"file": f.name, **feet_row("", rep, 0.0), "mapped": len(rep["mapping"]),
                   "auto": set(rep["mapping_origin"].values()) == {"auto"}}
            out["real_target"].append(row)
            print(f"{'walk -> ' + f.stem[:30]:42s} {row['skating_mm']:9.2f} {row['naive_mm']:8.2f} "
                  f"{row['penetration_mm']:5.2f} {row['violations']:4d} {row['phases']:6d} {row['mapped']:4d}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
