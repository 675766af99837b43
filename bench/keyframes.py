"""Benchmark of keyframe extraction: keys/frames, max error and seconds per tolerance and method.

Motions: :mod:`mocap.synth`'s walk and run at 120 Hz (6 s) with their true contacts, the test suite's
procedural walk (4 s) and the real BVH captures in tests/data/real/bvh (contacts detected). For each tolerance,
interpolation and method it prints the key count, the ratio, the max and mean joint-position error
(measured on the reconstruction) and the search time; at 10 mm it also finds by bisection how many
uniformly spaced keys reach the same max error. The LAST LINE is one JSON object.

    python bench/keyframes.py [--tolerances 5,10,20] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def motions(quick: bool):
    """``[(name, Motion, contacts)]``: the synthetic walk, then the real captures."""
    sys.path.insert(0, str(ROOT / "tests"))
    from support.keyframe_motions import bvh_files, load_bvh, make_motion, synth_motions

    out = []
    synth = {n: (m, c) for n, m, c in synth_motions(rate=120.0, seconds=6.0)}
    if "walk" in synth:
        out.append(("synth_walk_120Hz", *synth["walk"]))
        if not quick:
            out.append(("synth_run_120Hz", *synth["run"]))
    m, c = make_motion("walk", rate=120.0, duration=4.0)
    out.append(("test_walk_120Hz", m, c))
    for path in bvh_files():
        if quick and "mocapbank" not in path.name:
            continue
        out.append((path.stem, load_bvh(path), "auto"))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tolerances", default="5,10,20", help="millimetres, comma separated")
    p.add_argument("--quick", action="store_true", help="the walk and one small capture only")
    args = p.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from retarget.keyframes import extract_keyframes, uniform_baseline

    tolerances = [float(t) for t in args.tolerances.split(",")]
    rows = []
    summary = {}
    print(f"{'motion':34s} {'frames':>6s} {'tol mm':>6s} {'interp':>6s} {'method':>8s} "
          f"{'keys':>5s} {'ratio':>7s} {'max mm':>7s} {'mean mm':>7s} {'s':>6s}")
    for name, m, contacts in motions(args.quick):
        for tol in tolerances:
            for interp in ("slerp", "cubic"):
                found = {}
                for method in ("greedy", "optimal"):
                    t0 = time.perf_counter()
                    r = extract_keyframes(m, tol * 1e-3, method=method, interpolation=interp, contacts=contacts)
                    wall = time.perf_counter() - t0
                    found[method] = r
                    rows.append({"motion": name, "frames": m.n_frames, "rate": round(m.rate, 3),
                                 "tolerance_mm": tol, "interpolation": interp, "method": method,
                                 "keys": r.n_keys, "ratio": round(r.ratio, 4),
                                 "max_error_mm": round(r.max_error * 1e3, 3),
                                 "mean_error_mm": round(r.mean_error * 1e3, 3),
                                 "seconds": round(r.seconds, 3), "wall_seconds": round(wall, 3),
                                 "forced_keys": int(r.forced_frames.size), "exhaustive": r.exhaustive})
                    print(f"{name[:34]:34s} {m.n_frames:6d} {tol:6g} {interp:>6s} {method:>8s} {r.n_keys:5d} "
                          f"{100 * r.ratio:6.1f}% {r.max_error * 1e3:7.2f} {r.mean_error * 1e3:7.2f} {r.seconds:6.2f}")
                if tol == 10.0:
                    o = found["optimal"]
                    u = uniform_baseline(m, o.max_error, interpolation=interp)
                    uf = uniform_baseline(m, o.max_error, interpolation=interp, tangents="fitted")
                    free = extract_keyframes(m, tol * 1e-3, method="optimal", interpolation=interp, contacts=None)
                    uu = uniform_baseline(m, free.max_error, interpolation=interp)
                    print(f"{'':34s} uniform sampling at {o.max_error * 1e3:.2f} mm: {u.n_keys} keys "
                          f"(x{u.n_keys / o.n_keys:.2f}); with fitted tangents {uf.n_keys} "
                          f"(x{uf.n_keys / o.n_keys:.2f}); without forced contact keys "
                          f"{free.n_keys} vs uniform {uu.n_keys} (x{uu.n_keys / free.n_keys:.2f})")
                    summary[f"{name}/{interp}"] = {
                        "frames": m.n_frames, "keys_optimal": o.n_keys, "keys_greedy": found["greedy"].n_keys,
                        "ratio_optimal": round(o.ratio, 4), "max_error_mm": round(o.max_error * 1e3, 3),
                        "uniform_keys": u.n_keys, "uniform_over_optimal": round(u.n_keys / o.n_keys, 2),
                        "uniform_fitted_keys": uf.n_keys,
                        "uniform_fitted_over_optimal": round(uf.n_keys / o.n_keys, 2),
                        "keys_without_contacts": free.n_keys,
                        "uniform_over_optimal_without_contacts": round(uu.n_keys / free.n_keys, 2),
                    }
    result = {"benchmark": "keyframes", "tolerances_mm": tolerances, "at_10mm": summary, "runs": rows,
              "cpus": os.cpu_count(), "load_average": round(os.getloadavg()[0], 2)}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
