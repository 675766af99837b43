"""Write the seed's example scenes as short videos and stills: ``python -m render OUT_DIR``.

The car drives with its four instanced wheels turning, the robot arm swings, and a synthetic walk is
shown with markers coloured by residual next to the same skeleton as a second panel.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from render.camera import Intrinsics, PinholeCamera
from render.clip import ClipRenderer, ClipSpec, Panel, render_video
from render.examples import Car, RobotArmScene, demo_walk, robot_arm_pose
from render.gl import Renderer
from render.hud import draw_text
from render.video import VideoWriter, save_png

__all__ = ["main", "write_examples"]


def _scene_video(path: Path, renderer: Renderer, frames: int, fps: float, pose, camera, caption: str) -> None:
    with VideoWriter(path, fps, (renderer.width, renderer.height)) as writer:
        for f in range(frames):
            scene = pose(f)
            buf = writer.buffer()
            renderer.render(scene, camera)
            renderer.read(buf)
            draw_text(buf, [caption, f"{renderer.stats.draw_calls} draw calls"])
            writer.submit(buf)


def write_examples(out_dir: str | Path, *, size: tuple[int, int] = (640, 360), seconds: float = 2.0,
                   fps: float = 30.0) -> list[Path]:
    """Render car.mp4, robot_arm.mp4, walk.mp4 and walk.png into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w, h = size
    n = max(2, int(round(seconds * fps)))
    k = Intrinsics.from_fov(w, h)
    paths = [out / "car.mp4", out / "robot_arm.mp4", out / "walk.mp4", out / "walk.png"]
    with Renderer(w, h) as r:
        car = Car()
        cam = PinholeCamera.looking_at(k, [3.0, -7.0, 2.5], [2.0, 0.0, 0.5])

        def car_at(f: int):
            car.set_time(f / fps, speed=2.0)
            return car.root

        _scene_video(paths[0], r, n, fps, car_at, cam, "car: one wheel mesh, 4 instances, 1 draw call")
        t = np.arange(n) / fps
        angles = np.stack([0.8 * np.sin(t), 0.5 + 0.4 * np.sin(1.3 * t), -1.0 + 0.6 * np.sin(1.7 * t)], 1)
        world, parents = robot_arm_pose(angles)
        arm = RobotArmScene(world, parents)

        def arm_at(f: int):
            arm.set_frame(f)
            return arm.root

        cam = PinholeCamera.looking_at(k, [2.2, -2.4, 1.4], [0.0, 0.0, 0.6])
        _scene_video(paths[1], r, n, fps, arm_at, cam, "robot arm: world_T_joint (F, 4, 4, 4) + parents")
    d = demo_walk(n, fps)
    panels = [Panel("capture: markers by residual", d.world_T_joint, d.parents, d.markers, d.model_markers,
                    trail_joints=(8, 12)),
              Panel("skeleton", d.world_T_joint, d.parents)]
    clip = ClipRenderer(panels, ClipSpec(width=w, height=h, fps=fps, clip_name="demo walk"), rate=d.rate)
    with clip:
        render_video(clip, paths[2])
        save_png(paths[3], clip.render(clip.n_frames // 2))
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m render", description=__doc__.split("\n\n")[0])
    ap.add_argument("out_dir")
    ap.add_argument("--size", default="640x360", help="WIDTHxHEIGHT, even (default 640x360)")
    ap.add_argument("--seconds", type=float, default=2.0)
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    for p in write_examples(args.out_dir, size=(w, h), seconds=args.seconds):
        print(p)
    return 0
