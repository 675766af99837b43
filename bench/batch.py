"""Batch scaling: one local worker vs two, and the Dask path vs the process pool, on 8 clips.

Prints a table and, as the last line, JSON with the figures. Ratios are measured side by side in
one run (the machine is shared and noisy). Usage: python bench/batch.py [--clips 8] [--seconds 4]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

# the checkout's packages first: this directory's render.py would otherwise shadow the render package
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mocap.io import save
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
from retarget.pipeline.batch import discover_clips, run_batch

STEPS = ("fit", "transfer", "keys")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--clips", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=4.0)
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        for i in range(args.clips):
            traj, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=args.seconds, rate=120.0),
                                             artifacts=ArtifactSpec.realistic()), rng=i)
            save(traj, root / "in" / f"clip{i}.c3d")
        # warm the compiled-kernel cache so no run pays the one-off code generation
        run_batch(discover_clips([str(root / "in" / "clip0.c3d")], root / "warm", steps=STEPS), root / "warm",
                  n_workers=1)

        def timed(label, **kw):
            out = root / label
            jobs = discover_clips([str(root / "in")], out, steps=STEPS)
            t0 = time.perf_counter()
            s = run_batch(jobs, out, **kw)
            dt = time.perf_counter() - t0
            # every clip must complete; "suspect" clips (figures over their thresholds: these synthetic
            # subjects are fitted on the uncalibrated rig) completed all their stages
            assert not s.failed, [c.error for c in s.failed]
            print(f"{label:<14} {dt:7.2f} s  {args.clips / dt:5.2f} clips/s  ({len(s.suspect)} suspect)")
            return dt

        one = timed("pool-1", n_workers=1)
        two = timed("pool-2", n_workers=2)
        from distributed import LocalCluster

        # a cluster as README shows it: workers that import the pipeline when they start (--preload),
        # started before the batch (an existing cluster outlives many batches)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                          preload=["retarget.pipeline.batch"]) as cluster:
            dask = timed("dask-2", scheduler=cluster.scheduler_address)
            dask_again = timed("dask-2 again", scheduler=cluster.scheduler_address)
        result = {"clips": args.clips, "seconds_per_clip": args.seconds, "pool1_s": round(one, 2),
                  "pool2_s": round(two, 2), "dask2_s": round(dask, 2), "speedup_2_workers": round(one / two, 3),
                  "dask_vs_pool": round(dask / two, 3),
                  "dask2_again_s": round(dask_again, 2), "dask_again_vs_pool": round(dask_again / two, 3)}
        print(f"2 workers vs 1: {one / two:.2f}x (issue 19: >= 1.85); Dask vs pool: {dask / two:.2f}, "
              f"a second batch on the same workers {dask_again / two:.2f} (issue 19: <= 1.10)")
        print(json.dumps(result))
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
