"""Benchmark of marker IK on the ``human`` rig (51 DOFs, 41 markers): every solver variant.

The capture is synthetic, with ground truth: ``mocap.synth``'s walk (or ``--kind run``) of the
``human`` rig, ``--frames`` frames at 120 Hz, σ = 2 mm Gaussian noise per coordinate and 5 % of the
samples missing in gaps (``--clean`` for neither; ``--source own`` for the simpler generator of the
IK tests, ``tests/support/ik_captures.py``). Each variant fits the same capture; the table gives frames per second (wall
clock, and per second of this process's CPU time — the fair figure when the machine is shared), the
mean joint-angle error against the truth, the mean joint-centre error, the marker RMS, iterations per
frame and the failing frames. One-off costs (building the CasADi graph, gcc, IPOPT's set-up) are listed
separately and not in the frames per second. The LAST LINE is one JSON object.

    python bench/ik.py [--frames 1000] [--kind walk|run] [--clean] [--source synth|own]
                       [--variants lm,lm-1pass,...] [--seed 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the synthetic-capture generator shared with the tests

VARIANTS = {
    # name: (description, IKOptions keyword arguments)
    "lm": ("LM, compiled (gcc), forward+backward passes — the default", {}),
    "lm-1pass": ("LM, compiled, one causal pass", {"passes": 1}),
    "lm-huber": ("LM, compiled, Huber loss (IRLS), 2 passes", {"loss": "huber"}),
    "lm-vm": ("LM on CasADi's virtual machine (no compiler), 2 passes", {"compile": False}),
    "ipopt": ("IPOPT, exact Hessian, default options, 1 pass", {"method": "ipopt", "passes": 1}),
    "ipopt-warm": ("IPOPT with warm-start options, 1 pass",
                   {"method": "ipopt", "passes": 1,
                    "nlp_options": {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-6,
                                    "ipopt.warm_start_bound_push": 1e-9,
                                    "ipopt.warm_start_mult_bound_push": 1e-9,
                                    "ipopt.mu_strategy": "monotone"}}),
    "ipopt-jit": ("IPOPT, functions JIT-compiled by CasADi (gcc -O1), 1 pass",
                  {"method": "ipopt", "passes": 1,
                   "nlp_options": {"jit": True, "compiler": "shell",
                                   "jit_options": {"flags": ["-O1"], "verbose": False}}}),
    "sqp": ("sqpmethod + qrqp, Gauss-Newton hess_lag, 1 pass", {"method": "sqp", "passes": 1}),
    "dls": ("textbook damped least squares (numpy, retarget.ik.dls), warm-started, 1 pass", None),
}
DEFAULT_VARIANTS = "lm,lm-1pass,lm-huber,lm-vm,ipopt,ipopt-warm,ipopt-jit,sqp,dls"


def make_capture(frames: int, kind: str, clean: bool, seed: int, source: str = "synth"):
    from support.ik_captures import capture, gait_q, human

    sk, ms = human()
    noise, gaps = (0.0, 0.0) if clean else (2.0, 0.05)
    if source == "synth":
        from mocap.rigs import load_rig
        from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize

        spec = CaptureSpec(motion=MotionSpec(kind, seconds=(frames - 1) / 120.0, rate=120.0), subject=load_rig("human"),
                           artifacts=ArtifactSpec(noise_mm=noise, gap_fraction=gaps))
        tr, truth = synthesize(spec, rng=seed)
        return sk, ms, np.asarray(truth.q), tr
    rng = np.random.default_rng(seed)
    q = gait_q(sk, frames, 120.0, kind=kind, rng=rng)
    tr = capture(ms, q, 120.0, noise=noise / 1e3, gaps=gaps, rng=rng)
    return sk, ms, q, tr


def score(sk, ms, q_true, q, tr, extra) -> dict:
    from mocap.kinematics import joint_positions
    from retarget import metrics

    ang = np.degrees(metrics.joint_angle_error(q, q_true, sk.dof_is_rotation))
    pos = metrics.joint_position_error(joint_positions(sk, q), joint_positions(sk, q_true)) * 1e3
    res = metrics.marker_errors(ms.positions(q), tr.positions)
    rms = metrics.marker_rms(res) * 1e3
    out = {"mean_joint_error_deg": round(float(ang.mean()), 4), "max_joint_error_deg": round(float(ang.max()), 3),
           "mean_joint_position_error_mm": round(float(pos.mean()), 3),
           "marker_rms_mm": round(float(np.nanmean(rms)), 4),
           "limit_violations": metrics.limit_violations(q, sk.lower, sk.upper)}
    out.update(extra)
    return out


def run_variant(name: str, sk, ms, q_true, tr) -> dict:
    from retarget.ik import IKOptions, MarkerIK

    _, kw = VARIANTS[name]
    F = tr.n_frames
    if kw is None:  # the DLS reference: frame by frame from the previous solution (first: rigid fit)
        from retarget.ik.dls import solve_points

        start = MarkerIK(ms, options=IKOptions(passes=1))
        t0, c0 = time.perf_counter(), time.process_time()
        q = np.empty((F, sk.n_dofs))
        prev = None
        its = 0
        for f in range(F):
            x = tr.positions[f]
            w = (~np.isnan(x[:, 0])).astype(float)
            q0 = start.initial_pose(np.nan_to_num(x), w) if prev is None else prev
            r = solve_points(sk, ms.joints, ms.offsets, x, q0, damping=1e-3, max_iterations=100, tolerance=1e-7)
            q[f] = prev = r.q
            its += int(r.iterations)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return score(sk, ms, q_true, q, tr, {"frames_per_second": round(F / wall, 1),
                                             "frames_per_cpu_second": round(F / cpu, 1),
                                             "iterations_per_frame": round(its / F, 2), "setup_seconds": 0.0,
                                             "failing_frames": None, "compiled": False})
    t0 = time.perf_counter()
    ik = MarkerIK(ms, options=IKOptions(**kw))
    ik.solve(tr.frames(slice(0, 20)))  # warm up (first calls into the library, the second kernel)
    setup = time.perf_counter() - t0
    c0 = time.process_time()
    result = ik.solve(tr)
    cpu = time.process_time() - c0
    return score(sk, ms, q_true, result.q, tr, {
        "frames_per_second": round(result.frames_per_second, 1), "frames_per_cpu_second": round(F / cpu, 1),
        "iterations_per_frame": round(float(result.iterations.mean()), 2), "setup_seconds": round(setup, 2),
        "failing_frames": len(result.failing_frames()), "compiled": bool(result.solver["compiled"]),
        "status": {str(k): int(v) for k, v in zip(*np.unique(result.status, return_counts=True))}})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--kind", choices=("walk", "run"), default="walk")
    ap.add_argument("--clean", action="store_true", help="no noise and no gaps")
    ap.add_argument("--variants", default=DEFAULT_VARIANTS, help=f"comma-separated, from: {', '.join(VARIANTS)}")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--source", choices=("synth", "own"), default="synth",
                    help="mocap.synth's gait (default) or the IK tests' own generator")
    args = ap.parse_args(argv)
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}; known: {', '.join(VARIANTS)}")
    source = args.source
    if source == "synth" and importlib.util.find_spec("mocap.synth") is None:
        source = "own"
    sk, ms, q_true, tr = make_capture(args.frames, args.kind, args.clean, args.seed, source)
    what = "noise-free" if args.clean else "σ = 2 mm, 5 % gaps"
    print(f"human rig: {sk.n_dofs} DOFs, {ms.n_markers} markers; {args.kind} ({source}), {args.frames} frames "
          f"@ 120 Hz, {what}")
    rows = {}
    header = (f"{'variant':<11} {'fps':>7} {'cpu fps':>8} {'it/frame':>8} {'joint err °':>11} {'joint mm':>9} "
              f"{'RMS mm':>7} {'fail':>5} {'setup s':>8}")
    print(header)
    print("-" * len(header))
    for name in names:
        try:
            row = run_variant(name, sk, ms, q_true, tr)
        except Exception as exc:  # noqa: BLE001 - a variant that cannot run here is reported, not fatal
            row = {"error": f"{type(exc).__name__}: {exc}"}
            print(f"{name:<11} failed: {row['error']}")
            rows[name] = row
            continue
        rows[name] = row
        fail = "-" if row["failing_frames"] is None else row["failing_frames"]
        print(f"{name:<11} {row['frames_per_second']:>7.0f} {row['frames_per_cpu_second']:>8.0f} "
              f"{row['iterations_per_frame']:>8.2f} {row['mean_joint_error_deg']:>11.4f} "
              f"{row['mean_joint_position_error_mm']:>9.3f} {row['marker_rms_mm']:>7.3f} {fail!s:>5} "
              f"{row['setup_seconds']:>8.2f}")
    print()
    for name in names:
        print(f"  {name:<11} {VARIANTS[name][0]}")
    best = rows.get("lm", {})
    summary = {"rig": "human", "frames": args.frames, "kind": args.kind, "source": source,
               "noise_mm": 0.0 if args.clean else 2.0,
               "gaps": 0.0 if args.clean else 0.05,
               "frames_per_second": best.get("frames_per_second"),
               "frames_per_cpu_second": best.get("frames_per_cpu_second"),
               "mean_joint_error_deg": best.get("mean_joint_error_deg"),
               "marker_rms_mm": best.get("marker_rms_mm"), "variants": rows}
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
