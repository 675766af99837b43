"""Keys of the demo's walk per interpolation: key counts, the error as each glTF reader plays them, frames/s.

The walk is the demo's chain run afresh (synthetic 8 s, 120 Hz capture → fit on ``human`` → low-pass →
``transfer`` to ``game``; keys forced at the contacts the transfer planted, as ``retarget demo`` does),
or a BVH file given on the command line (contacts detected). For each ``--interp`` of ``retarget
keys`` at 10 mm it prints:

* ``keys`` — the extractor's key count (optimal search for cubic and slerp, the spline's own search);
* ``three.js mm`` — max joint/tip error against the dense motion as three.js plays the keys written as
  found (``curves="keys"``: the file's tangents, slerp);
* ``Blender mm`` — the same as Blender plays that file (CUBICSPLINE: the clamped C² spline through the
  values, LINEAR: nlerp; :mod:`mocap.spline_tangents`, matched to Blender in tests/test_blender_gltf.py);
* ``file frames`` — key frames :func:`mocap.io.gltf.save_gltf` writes by default (``curves="readers"``:
  keys added until both readers play the keys' curve within 0.01 mm), and on the longest sampler;
* ``frames/s`` — frames of the walk per second of the extraction (wall and CPU time of
  ``extract_keyframes``, the search plus its final measurement), best of ``--repeat`` runs.

    python bench/keyframes_readers.py [WALK.bvh] [--repeat N]

The LAST LINE is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mocap.io import load
from mocap.io.gltf import gltf_document
from mocap.keyframes import Keyframes
from mocap.spline_tangents import secant_tangents, spline_tangents
from retarget.contacts import contacts_per_foot
from retarget.keyframes import extract_keyframes, keyframe_errors

TOL = 0.010
MODES = ("spline", "slerp", "cubic")


def demo_walk(path: Path | None):
    """``(motion, contacts, source)``: the file given (contacts detected), else the demo's chain afresh."""
    if path is not None:
        return load(path), "auto", str(path)
    from mocap.rigs import load_rig
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget import pipeline

    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=8.0, rate=120.0)), rng=0)
    fit = pipeline.smooth_fit(pipeline.fit_capture(capture, load_rig("human")).motion)
    tr = pipeline.transfer_motion(fit, "game")
    return tr.motion, contacts_per_foot(tr.contacts, tr.contact_points), "synthetic walk on game (demo chain)"


def blender_curve(keys: Keyframes) -> Keyframes:
    """What Blender plays for ``keys`` written as found: the spline through the values, or nlerp."""
    return secant_tangents(keys) if keys.interpolation == "slerp" else spline_tangents(keys)


def written_frames(keys: Keyframes) -> tuple[int, int]:
    """(key frames in the file, keys on the longest sampler) with ``curves="readers"``."""
    doc, _ = gltf_document(keys, mesh=False)
    return doc.asset.extras["written_key_frames"], max(doc.accessors[s.input].count
                                                       for s in doc.animations[0].samplers)


def timed(motion, contacts, interp: str, repeat: int):
    """The result and the best (wall, CPU) seconds of ``repeat`` extractions."""
    best_wall, best_cpu, r = np.inf, np.inf, None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        r = extract_keyframes(motion, TOL, method="optimal", interpolation=interp, contacts=contacts)
        best_wall = min(best_wall, time.perf_counter() - w)
        best_cpu = min(best_cpu, time.process_time() - c)
    return r, best_wall, best_cpu


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("walk", nargs="?", type=Path, help="a BVH motion (default: the demo's walk, made afresh)")
    p.add_argument("--repeat", type=int, default=3, help="extractions per mode; the best time counts")
    args = p.parse_args(argv)
    motion, contacts, source = demo_walk(args.walk)
    F = motion.n_frames
    print(f"{source}: {F} frames at {motion.rate:g} Hz, tolerance {TOL * 1e3:g} mm, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'interp':7s} {'keys':>5s} {'three.js mm':>12s} {'Blender mm':>11s} {'file frames':>12s} "
          f"{'longest':>8s} {'frames/s':>9s} {'(CPU)':>7s}")
    rows = {}
    for interp in MODES:
        r, wall, cpu = timed(motion, contacts, interp, args.repeat)
        e3 = float(keyframe_errors(motion, r.keys).max() * 1e3)
        eb = float(keyframe_errors(motion, blender_curve(r.keys)).max() * 1e3)
        nf, longest = written_frames(r.keys)
        rows[interp] = {"keys": int(r.n_keys), "greedy_keys": int(r.greedy_keys), "three_js_max_mm": round(e3, 4),
                        "blender_max_mm": round(eb, 4), "file_key_frames": int(nf), "longest_sampler": int(longest),
                        "seconds": round(wall, 4), "cpu_seconds": round(cpu, 4),
                        "frames_per_second": round(F / wall, 1), "frames_per_cpu_second": round(F / cpu, 1)}
        print(f"{interp:7s} {r.n_keys:5d} {e3:12.3f} {eb:11.3f} {nf:12d} {longest:8d} {F / wall:9.0f} {F / cpu:7.0f}")
    print(json.dumps({"benchmark": "keyframes_readers", "source": source, "frames": int(F),
                      "tolerance_mm": TOL * 1e3, "load_average": round(os.getloadavg()[0], 2),
                      "cpus": os.cpu_count(), **rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
