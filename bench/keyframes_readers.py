"""Key counts for the demo's walk when the 10 mm bound must hold in Blender and in three.js.

For each way of keying the walk it prints the keys the extractor chose, the max joint/tip error
against the dense motion as three.js plays the file (the keys' own interpolant) and as Blender plays
it (CUBICSPLINE: the clamped C² spline through the values; LINEAR: nlerp — see
:mod:`mocap.spline_tangents`), and the key frames :func:`mocap.io.gltf.save_gltf` writes so that both
readers play the keys' curve within 0.01 mm (``curves="readers"``):

* ``cubic``  — today's extractor: Hermite tangents fitted span by span (three.js only);
* ``slerp``  — today's extractor: slerp keys (Blender nlerps them);
* ``spline`` — a prototype of the extractor the readers need: pose keys whose curve is the clamped
  C² spline through the key values (what both readers play), chosen by refinement (start from the
  ends and the contact keys, add the worst frame of every span over the bound, repeat) and pruning
  (drop each key whose removal keeps the bound);
* ``linear`` — slerp keys refined until nlerp is within the bound too.

    python bench/keyframes_readers.py [WALK.bvh]     (default: demo_out/walk_game.bvh, or a fresh walk)

The LAST LINE is one JSON object.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mocap.io import load
from mocap.io.gltf import gltf_document
from mocap.io.gltf_curves import NLERP_CHECKED
from mocap.keyframes import Keyframes
from mocap.spline_tangents import secant_tangents, spline_tangents
from retarget.keyframes import extract_keyframes, keyframe_errors

TOL = 0.010


def demo_walk(path: Path | None):
    """The demo's walk on ``game``: the file given, demo_out's, or the demo's chain run afresh (8 s, 120 Hz)."""
    for p in [path, ROOT / "demo_out" / "walk_game.bvh"]:
        if p is not None and Path(p).exists():
            return load(p), str(p)
    from mocap.rigs import load_rig
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget import pipeline
    from retarget.smoothing import lowpass_motion
    from retarget.transfer import transfer

    capture, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=8.0, rate=120.0)), rng=0)
    fit = lowpass_motion(pipeline.fit_capture(capture, load_rig("human")).motion, pipeline.LOWPASS_HZ)
    return transfer(fit, "game").motion, "synthetic walk on game (demo chain)"


def frame_error(motion, keys: Keyframes) -> np.ndarray:
    """(F,) metres: the worst joint or tip per frame."""
    return keyframe_errors(motion, keys).max(axis=1)


def refine(motion, frames: np.ndarray, play, *, forced: np.ndarray) -> np.ndarray:
    """Add the worst frame of every span over the bound until none is; then drop keys that can go."""
    frames = np.asarray(frames, dtype=np.int64)
    while True:
        err = frame_error(motion, play(frames))
        if err.max() <= TOL:
            break
        span = np.clip(np.searchsorted(frames, np.arange(motion.n_frames), side="right") - 1, 0, frames.size - 2)
        add = [np.flatnonzero(span == s)[np.argmax(err[span == s])] for s in np.unique(span[err > TOL])]
        frames = np.union1d(frames, np.setdiff1d(add, frames))
    keep = set(forced.tolist()) | {0, motion.n_frames - 1}
    for f in sorted(set(frames.tolist()) - keep, key=lambda f: err[f]):
        trial = frames[frames != f]
        if frame_error(motion, play(trial)).max() <= TOL:
            frames = trial
    return frames


def written_frames(keys: Keyframes) -> tuple[int, int]:
    """(key frames in the file, keys on the longest sampler) with ``curves="readers"``."""
    doc, _ = gltf_document(keys, mesh=False)
    return doc.asset.extras["written_key_frames"], max(doc.accessors[s.input].count
                                                       for s in doc.animations[0].samplers)


def main(argv: list[str]) -> int:
    motion, source = demo_walk(Path(argv[0]) if argv else None)
    print(f"{source}: {motion.n_frames} frames at {motion.rate:g} Hz, tolerance {TOL * 1e3:g} mm")
    rows = {}
    t = time.perf_counter()
    cubic = extract_keyframes(motion, TOL, interpolation="cubic")
    t_cubic = time.perf_counter() - t
    t = time.perf_counter()
    slerp = extract_keyframes(motion, TOL, interpolation="slerp")
    t_slerp = time.perf_counter() - t
    forced = cubic.forced_frames

    def spline_keys(fr):
        return spline_tangents(Keyframes.from_motion(motion, fr, interpolation="slerp"))

    def both_linear(fr):
        """Slerp keys (three.js) and the nlerp Blender plays; marked so the glTF writer adds no keys."""
        k = Keyframes.from_motion(motion, fr, interpolation="slerp", meta={NLERP_CHECKED: True})
        return k, secant_tangents(k)

    t = time.perf_counter()
    sp_frames = refine(motion, np.union1d(forced, [0, motion.n_frames - 1]), spline_keys, forced=forced)
    t_spline = time.perf_counter() - t

    t = time.perf_counter()  # the error of a slerp key set: the worse of slerp (three.js) and nlerp (Blender)
    lin = slerp.keys.frames
    while True:
        k, nl = both_linear(lin)
        err = np.maximum(frame_error(motion, k), frame_error(motion, nl))
        if err.max() <= TOL:
            break
        span = np.clip(np.searchsorted(lin, np.arange(motion.n_frames), side="right") - 1, 0, lin.size - 2)
        lin = np.union1d(lin, [np.flatnonzero(span == s)[np.argmax(err[span == s])] for s in np.unique(span[err > TOL])])
    t_linear = time.perf_counter() - t

    cases = {
        "cubic": (cubic.keys, cubic.keys, spline_tangents(cubic.keys), t_cubic),
        "slerp": (slerp.keys, slerp.keys, secant_tangents(slerp.keys), t_slerp),
        "spline": (spline_keys(sp_frames), spline_keys(sp_frames), spline_keys(sp_frames), t_spline),
        "linear": (both_linear(lin)[0], both_linear(lin)[0], both_linear(lin)[1], t_slerp + t_linear),
    }
    print(f"{'keys':8s} {'keys':>5s} {'three.js mm':>12s} {'Blender mm':>11s} {'file frames':>12s} "
          f"{'longest sampler':>16s} {'s':>6s}")
    for name, (keys, three, blender, secs) in cases.items():
        e3 = float(frame_error(motion, three).max() * 1e3)
        eb = float(frame_error(motion, blender).max() * 1e3)
        nf, longest = written_frames(keys)
        rows[name] = {"keys": int(keys.n_keys), "three_js_max_mm": e3, "blender_max_mm": eb,
                      "file_key_frames": int(nf), "longest_sampler": int(longest), "seconds": round(secs, 2)}
        print(f"{name:8s} {keys.n_keys:5d} {e3:12.3f} {eb:11.3f} {nf:12d} {longest:16d} {secs:6.1f}")
    print(json.dumps({"source": source, "frames": int(motion.n_frames), "tolerance_mm": TOL * 1e3, **rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
