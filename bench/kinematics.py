"""Forward kinematics and Jacobian throughput on the ``human`` rig (frames per second).

Prints a table and, as the last line, JSON. Usage: python bench/kinematics.py [--frames 2000]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mocap import load_rig
from mocap.kinematics import (
    forward_kinematics,
    forward_kinematics_matrix_stack,
    point_jacobian,
)


def rate(fn, frames: int, repeat: int) -> float:
    fn()  # warm up
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return frames / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rig = load_rig("human")
    sk, ms = rig.skeleton, rig.markers
    rng = np.random.default_rng(0)
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    q = rng.uniform(lo, hi, (args.frames, sk.n_dofs))
    fk = rate(lambda: forward_kinematics(sk, q), args.frames, args.repeat)
    jac = rate(lambda: point_jacobian(sk, q, ms.joints, ms.offsets), args.frames, args.repeat)
    few = q[:50]
    stack = rate(lambda: [forward_kinematics_matrix_stack(sk, x) for x in few], len(few), args.repeat)
    print(f"human rig: {sk.n_joints} joints, {sk.n_dofs} DOFs, {ms.n_markers} markers, {args.frames} frames")
    print(f"  forward kinematics (vectorised)      {fk:12,.0f} frames/s")
    print(f"  marker Jacobian (moving-axis, {ms.n_markers}×3×{sk.n_dofs}) {jac:10,.0f} frames/s")
    print(f"  recursive matrix stack (reference)   {stack:12,.0f} frames/s")
    print(json.dumps({"rig": "human", "frames": args.frames, "fk_frames_per_s": round(fk),
                      "jacobian_frames_per_s": round(jac), "matrix_stack_frames_per_s": round(stack)}))


if __name__ == "__main__":
    main()
