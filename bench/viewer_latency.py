"""Benchmark of the viewer's posing loop: latency from a drag event to the updated pose on screen.

A synthetic walk of the ``human`` rig (BVH) is served by :func:`retarget.viewer.serve`; headless
chromium (Debian's, via playwright, WebGL by SwiftShader, composited in software) drags the right hand with both feet pinned
around a circle of radius 0.12 m in the view plane, one mouse event at a time: each event waits for
its pose. Per event the page records, with ``performance.now()``:

- ``drawn``     from the ``pointermove`` handler to the end of the ``renderer.render`` call that draws
                the pose the server returned (request, IK solve, reply, draw);
- ``presented`` to the next animation frame after that (the compositor has taken the canvas);

and, to show what one canvas update costs the browser, the page's frame interval idle and while it redraws
the scene every frame;

and, to see where the time goes, ``reply_received`` (event → the pose message arrives), the server's
own solve time and ``page_draw`` (message → drawn). Printed: median and p95 over ``--events`` events (200), and
the worst pin error (mm) and limit violations over the drag. The LAST LINE is one JSON object.

    python bench/viewer_latency.py [--events 200] [--rig human]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# chromium as it runs without a GPU: WebGL by SwiftShader, the page composited in software (what chromium
# itself falls back to; forcing the compositor onto SwiftShader too costs 20-30 ms per frame here);
# tests/conftest.py uses the same flags
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                 "--disable-gpu-compositing", "--no-sandbox"]


def _project(cam: dict, x: np.ndarray) -> np.ndarray:
    P = np.array(cam["projection"]).reshape(4, 4).T
    V = np.array(cam["view"]).reshape(4, 4).T
    h = P @ V @ np.append(x, 1.0)
    n = h[:3] / h[3]
    return np.array([cam["left"] + (n[0] + 1) / 2 * cam["width"], cam["top"] + (1 - n[1]) / 2 * cam["height"]])


FRAME_INTERVALS_JS = """(redraw) => new Promise((done) => {
  const t = [];
  function frame() {
    t.push(performance.now());
    if (redraw) window.viewer.state.dirty = true;
    if (t.length < 70) requestAnimationFrame(frame); else done(t.slice(10));
  }
  requestAnimationFrame(frame);
})"""


def frame_intervals(page) -> dict:
    """Median animation-frame interval (ms) of the page idle and while it redraws the scene every frame.

    The second is what one canvas update costs the browser (draw, raster, composite). Without a GPU it is
    far above the display's 16.7 ms, and it bounds how soon the next frame can show a pose.
    """
    out = {}
    for name, redraw in (("idle_frame_ms", False), ("redraw_frame_ms", True)):
        out[name] = round(float(np.median(np.diff(page.evaluate(FRAME_INTERVALS_JS, redraw)))), 2)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=200)
    ap.add_argument("--rig", default="human")
    ap.add_argument("--joint", default="wrist_r")
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    from mocap.io import save
    from mocap.kinematics import joint_positions
    from mocap.rigs import load_rig
    from mocap.synth import MotionSpec, make_motion
    from retarget.viewer import serve

    exe = os.environ.get("VIEWER_CHROMIUM") or shutil.which("chromium")
    if not exe:
        print("no chromium on the PATH (apt-get install chromium)", file=sys.stderr)
        return 2
    rig = load_rig(args.rig)
    motion = make_motion(MotionSpec("walk", seconds=2.0, rate=60.0), rng=0, subject=rig) if args.rig == "human" \
        else None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{args.rig}.bvh"
        if motion is None:  # other rigs: their zero pose held for a second
            from mocap.motion import Motion

            sk = rig.skeleton
            motion = Motion(sk, np.repeat(sk.clip_to_limits(sk.zero_pose()), 60, axis=0), 60.0)
        save(motion, path)
        server = serve([path], open_browser=False, out_dir=tmp)
        sk = server.scene.actors[0].motion.skeleton
        hand = sk.joint_index(args.joint)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 720})
                page.goto(server.url)
                page.wait_for_function("window.viewer && window.viewer.ready", timeout=60000)
                frame = motion.n_frames // 2
                page.locator("#timeline").fill(str(frame))
                cam = page.evaluate("window.viewer.cameraMatrices()")
                x0 = joint_positions(sk, server.scene.actors[0].motion.q[frame])[hand]
                V = np.array(cam["view"]).reshape(4, 4).T
                right, up = V[0, :3], V[1, :3]
                start = _project(cam, x0)
                page.mouse.move(*start)
                page.mouse.down()
                page.wait_for_function("!window.viewer.state.inflight && !window.viewer.state.queue.length")
                page.evaluate("window.viewer.state.latencies.length = 0")
                t0 = time.perf_counter()
                for i in range(args.events):
                    a = 2 * np.pi * (i + 1) / args.events
                    goal = x0 + 0.12 * (np.sin(a) * right + (1 - np.cos(a)) * up)
                    page.mouse.move(*_project(cam, goal))
                    page.evaluate(f"window.viewer.latencies({i + 1})")  # a promise: no polling in the page
                wall = time.perf_counter() - t0
                lat = page.evaluate("window.viewer.state.latencies")
                page.mouse.up()
                page.wait_for_function("!window.viewer.state.inflight && !window.viewer.state.queue.length")
                final = page.evaluate("window.viewer.state.lastPose[0]")
                frames = frame_intervals(page)
                software = page.evaluate("window.viewer.softwareGL")
                browser.close()
        finally:
            server.stop()
    drawn = np.array([r["drawn"] - r["event"] for r in lat])
    presented = np.array([r["presented"] - r["event"] for r in lat])
    solve = np.array([r["solve_ms"] for r in lat])
    received = np.array([r["received"] - r["event"] for r in lat])
    draw = np.array([r["drawn"] - r["received"] for r in lat])
    stats = {}
    for name, v in (("drawn_ms", drawn), ("presented_ms", presented), ("reply_received_ms", received),
                    ("server_solve_ms", solve), ("page_draw_ms", draw)):
        stats[name] = {"median": round(float(np.median(v)), 2), "p95": round(float(np.percentile(v, 95)), 2),
                       "max": round(float(v.max()), 2)}
        print(f"{name:>16}: median {stats[name]['median']:6.2f}  p95 {stats[name]['p95']:6.2f}  "
              f"max {stats[name]['max']:6.2f}  over {len(v)} events")
    worst_pin = max(r["pin_error_mm"] for r in lat)
    violations = sum(r["violations"] for r in lat)
    lag = np.array([r["distance_mm"] for r in lat])
    print(f"during the drag: hand behind its target by median {np.median(lag):.3f} mm (max {lag.max():.3f}), "
          f"pins at most {worst_pin:.6f} mm off, {violations} limit violations; after release "
          f"{final['distance_mm']:.5f} mm; {args.events} events in {wall:.1f} s")
    print(f"WebGL: {software or 'a GPU'}; redrawing the scene every frame, the page manages a frame every "
          f"{frames['redraw_frame_ms']:.1f} ms (idle: every {frames['idle_frame_ms']:.1f} ms); a pose is on screen "
          "at the frame after it is drawn")
    result = {"benchmark": "viewer_latency", "rig": args.rig, "joint": args.joint, "events": len(lat), **stats,
              "max_pin_error_mm": worst_pin, "limit_violations": violations,
              "median_lag_mm": round(float(np.median(lag)), 4),
              "final_distance_mm": round(final["distance_mm"], 5), "final_pin_error_mm": final["pin_error_mm"],
              "final_violations": final["violations"], **frames,
              "software_gl": software, "cpus": os.cpu_count(),
              "load_average": round(os.getloadavg()[0], 2)}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
