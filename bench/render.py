"""Benchmark of the preview renderer: render + read back + encode at 1280x720 with shadows.

The scene is the brief's: a walking figure with 20 bones (capsules) and 21 joints (spheres), 40 measured
markers coloured by residual, 40 model markers and the residual lines between them, a HUD with the
residual strip, the ground grid and one shadow-casting light. The same clip is encoded as H.264 MP4
(the default), VP9 WebM and the old mp4v MP4 in one run, the runs interleaved so that the machine's
load falls on each alike. Prints the figures; the LAST LINE is one JSON object.

    python bench/render.py [--frames 150] [--size 1280x720] [--msaa 0] [--repeat 3]

The wall-clock frames/s depend on what else runs on the machine; the CPU milliseconds per frame
(this process and the encoder process) do not, and 1000 x cores / CPU ms is the ceiling on an idle
machine (rendering and encoding overlap).

pyrender is measured on the same figure only if it is installed (it is not a dependency); otherwise
the ratio is given against the figures recorded on this machine (pyrender 3.7 fps, the first moderngl
prototype 26 fps).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RECORDED = {"pyrender_fps": 3.7, "moderngl_prototype_fps": 26.0}


def build_clip(width: int, height: int, frames: int, msaa: int):
    from render.clip import ClipRenderer, ClipSpec, Panel
    from render.examples import demo_walk

    rate = 30.0
    d = demo_walk(frames, rate, n_markers=40)
    panel = Panel("bench", d.world_T_joint, d.parents, d.markers, d.model_markers)
    spec = ClipSpec(width=width, height=height, fps=rate, samples=msaa, clip_name="bench walk")
    return ClipRenderer([panel], spec, rate=rate), d


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the encoder process)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def bench_render_only(clip, frames: int) -> tuple[float, float]:
    """(frames per second, CPU milliseconds per frame over all threads) of render + read back + HUD."""
    out = np.empty((clip.spec.height, clip.spec.width, 3), np.uint8)
    clip.render(0, out)  # warm-up: shaders, buffers
    t, c = time.perf_counter(), _cpu()
    for i in range(frames):
        clip.render(i % clip.n_frames, out)
    return frames / (time.perf_counter() - t), 1000.0 * (_cpu() - c) / frames


#: The encodings compared: name -> (file suffix, codec).
CODECS = {"h264": (".mp4", "h264"), "mp4v": (".mp4", "mp4v"), "vp9": (".webm", "vp9")}


def bench_video(clip, path: Path, codec: str) -> tuple[float, float, int, int]:
    """(frames per second, CPU ms per frame, frames, file bytes) of render + read back + HUD + encode
    (+ the check of the written file) in ``codec``."""
    import warnings

    from render.clip import render_video
    from render.video_format import VideoFormatWarning

    t, c = time.perf_counter(), _cpu()
    with warnings.catch_warnings():  # mp4v is measured on purpose
        warnings.simplefilter("ignore", VideoFormatWarning)
        n = render_video(clip, path, codec=codec)
    return n / (time.perf_counter() - t), 1000.0 * (_cpu() - c) / n, n, path.stat().st_size


def bench_pyrender(d, width: int, height: int, frames: int) -> float | None:
    """The same joints, bones and markers drawn by pyrender (if installed), with its directional
    shadows, read back and encoded the same way; one scene rebuilt per frame, as pyrender is used."""
    if importlib.util.find_spec("pyrender") is None:
        return None
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if not hasattr(np, "infty"):  # pyrender 0.1.45 still uses the alias NumPy 2 removed
        np.infty = np.inf
    import cv2
    import pyrender
    import trimesh

    from render.transforms import look_at, matrix_from_scale, matrix_from_translation
    from render.views import bone_instances, point_instances

    sphere = trimesh.creation.icosphere(subdivisions=2)
    rod = trimesh.creation.cylinder(radius=1.0, height=1.0)  # along Z, centred
    ground = trimesh.creation.box((20.0, 20.0, 0.01))
    cv_from_gl = np.diag([1.0, -1.0, -1.0, 1.0])  # pyrender cameras look along -Z with Y up
    renderer = pyrender.OffscreenRenderer(width, height)
    out = Path(tempfile.mkdtemp()) / "pyrender.mp4"
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (width, height))
    t = time.perf_counter()
    for f in range(frames):
        scene = pyrender.Scene(ambient_light=[0.3, 0.3, 0.3], bg_color=[0.93, 0.94, 0.96])
        jt, _ = point_instances(d.world_T_joint[f, :, :3, 3], 0.028)
        mt, _ = point_instances(d.markers[f], 0.014)
        bt, ext, _ = bone_instances(d.world_T_joint[f], d.parents, 0.02)
        rods = bt @ matrix_from_translation(np.stack([0 * ext, 0 * ext, ext / 2], 1)) @ matrix_from_scale(
            np.stack([np.ones_like(ext), np.ones_like(ext), ext], 1))
        scene.add(pyrender.Mesh.from_trimesh(sphere, poses=np.concatenate([jt, mt])))
        scene.add(pyrender.Mesh.from_trimesh(rod, poses=rods))
        scene.add(pyrender.Mesh.from_trimesh(ground))
        target = d.world_T_joint[f, 0, :3, 3]
        scene.add(pyrender.PerspectiveCamera(yfov=np.radians(40.0)),
                  pose=look_at(target + [2.2, -3.8, 0.9], target) @ cv_from_gl)
        scene.add(pyrender.DirectionalLight(intensity=3.0), pose=look_at([2, -1, 5], [0, 0, 0]) @ cv_from_gl)
        color, _ = renderer.render(scene, flags=pyrender.RenderFlags.SHADOWS_DIRECTIONAL)
        writer.write(cv2.cvtColor(color, cv2.COLOR_RGB2BGR))
    writer.release()
    renderer.delete()
    return frames / (time.perf_counter() - t)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--msaa", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="runs of each measurement; the best is reported")
    args = ap.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))

    clip, demo = build_clip(width, height, args.frames, args.msaa)
    ctx = clip.renderer.ctx
    load = os.getloadavg()[0]
    print(f"renderer: {ctx.info['GL_RENDERER']} / {ctx.info['GL_VERSION']}; {os.cpu_count()} CPUs, "
          f"load average {load:.2f} at the start (other processes slow every figure down)")
    runs = [bench_render_only(clip, args.frames) for _ in range(args.repeat)]
    render_fps, render_cpu = max(runs)
    stats = clip.renderer.stats
    print(f"scene: {len(demo.parents) - 1} bones, {len(demo.parents)} joints, {demo.markers.shape[1]} markers "
          f"(+ model markers and residual lines), {width}x{height}, shadows, MSAA {args.msaa}")
    print(f"draw calls per frame: {stats.draw_calls} ({stats.instances} instances)")
    print(f"render + read back + HUD:          {render_fps:6.1f} frames/s  ({render_cpu:5.1f} CPU ms/frame)")
    runs_by = {name: [] for name in CODECS}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):  # interleaved: load changes hit every codec alike
            for name, (suffix, codec) in CODECS.items():
                runs_by[name].append(bench_video(clip, Path(tmp) / f"bench-{name}{suffix}", codec))
    video = {}
    cores = os.cpu_count() or 1
    for name, vruns in runs_by.items():
        fps, _, n, size = max(vruns)
        mbps = size * 8 / (n / clip.spec.fps) / 1e6
        video[name] = {"fps": round(fps, 2), "cpu_ms_per_frame": round(min(r[1] for r in vruns), 1),
                       "idle_ceiling_fps": round(1000.0 * cores / min(r[1] for r in vruns), 1),
                       "bytes": size, "mbit_per_s": round(mbps, 2), "runs_fps": [round(r[0], 1) for r in vruns]}
        print(f"render + read back + HUD + encode, {name:4s}: {fps:6.1f} frames/s  "
              f"({video[name]['cpu_ms_per_frame']:5.1f} CPU ms/frame: {video[name]['idle_ceiling_fps']:.0f} frames/s "
              f"on {cores} idle cores; {n} frames, {size / 1e6:.2f} MB = {mbps:.1f} Mb/s; "
              f"runs {', '.join(f'{r[0]:.1f}' for r in vruns)})")
    video_fps, n = video["h264"]["fps"], args.frames
    end_load = os.getloadavg()[0]
    print(f"load average {end_load:.2f} at the end")
    py_fps = bench_pyrender(demo, width, height, min(args.frames, 60))
    if py_fps is None:
        ratio = video_fps / RECORDED["pyrender_fps"]
        print(f"pyrender not installed; vs. the recorded pyrender {RECORDED['pyrender_fps']} fps: x{ratio:.1f}, "
              f"vs. the recorded moderngl prototype {RECORDED['moderngl_prototype_fps']} fps: "
              f"x{video_fps / RECORDED['moderngl_prototype_fps']:.2f}")
    else:
        ratio = video_fps / py_fps
        print(f"pyrender (same figure, shadows, encode): {py_fps:6.1f} frames/s; ratio x{ratio:.1f}")
    result = {
        "benchmark": "render", "width": width, "height": height, "frames": n, "msaa": args.msaa,
        "shadows": True, "bones": int(len(demo.parents) - 1), "markers": int(demo.markers.shape[1]),
        "draw_calls": stats.draw_calls, "render_readback_fps": round(render_fps, 2),
        "codec": "h264", "fps": video_fps, "cpu_ms_per_frame": video["h264"]["cpu_ms_per_frame"],
        "mp4v_fps": video["mp4v"]["fps"], "vp9_fps": video["vp9"]["fps"], "video": video,
        "render_cpu_ms_per_frame": round(render_cpu, 1),
        "load_average": round(load, 2), "load_average_end": round(end_load, 2),
        "target_fps": 60.0, "meets_target": bool(video_fps >= 60.0),
        "pyrender_fps": None if py_fps is None else round(py_fps, 2),
        "ratio_vs_pyrender": round(ratio, 2), "ratio_basis": "measured" if py_fps is not None else "recorded",
        "recorded": RECORDED, "cpus": os.cpu_count(),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
