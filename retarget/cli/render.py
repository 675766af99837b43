"""``retarget render MOTION -o OUT.mp4|png``: preview a motion (and its markers) as a video or a still."""

from __future__ import annotations

import argparse

from retarget.cli.options import positive_float, size_argument

NAME = "render"
HELP = "render a motion (with markers, a fit report, a comparison) to an MP4 video or PNG still"
DESCRIPTION = """\
Render a motion as a skeleton (bones as capsules, joints as spheres) on a ground grid with a shadow,
followed by a smoothed camera, with a HUD (clip, frame, time, marker RMS). --markers overlays the
measured markers of a capture (missing samples are not drawn); --report takes the per-frame marker
RMS from a fit or calibration report (its "per_frame_rms_mm" list); --compare puts a second motion
(e.g. the retargeted character) in a panel beside the first. MOTION may also be a capture (.c3d,
.trc): its markers alone are drawn.

Video is MPEG-4 part 2 ('mp4v', what OpenCV's wheels can encode) at --fps; the frame size must be
even. A .png output is one frame (--frame N, default the middle one) or, with --sheet, a contact
sheet of 12 frames spread over the clip. Rendering is headless (EGL, Mesa llvmpipe is enough); on
Debian/Ubuntu it needs the packages libegl1, libgl1-mesa-dri and libegl-mesa0.

examples:
  retarget render walk.bvh -o walk.mp4
  retarget render walk.bvh --markers walk.c3d --report walk_report.json -o walk_fit.mp4
  retarget render walk.bvh --compare walk_game.bvh -o compare.mp4 --size 1920x1080 --fps 60
  retarget render walk.bvh --frame 120 -o pose.png
  retarget render walk.bvh --sheet -o overview.png
  retarget render walk_game.glb -o keys_preview.mp4              # keyframes played back from glTF
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", help="a .bvh or .gltf/.glb motion (or a .c3d/.trc capture: markers only)")
    parser.add_argument("-o", "--output", required=True, help="OUT.mp4 (video) or OUT.png (still or --sheet)")
    parser.add_argument("--markers", metavar="CAPTURE", help="a .c3d or .trc capture to overlay")
    parser.add_argument("--report", metavar="REPORT.json", help="a fit/calibration report: per-frame marker RMS")
    parser.add_argument("--compare", metavar="OTHER.bvh", help="a second motion, drawn in a panel on the right")
    parser.add_argument("--size", type=size_argument, default=(1280, 720), help="WIDTHxHEIGHT (default 1280x720)")
    parser.add_argument("--fps", type=positive_float, default=30.0, help="video frame rate (default 30)")
    parser.add_argument("--frame", type=int, help="source frame of a .png still (default: the middle one)")
    parser.add_argument("--sheet", action="store_true", help="with .png: a contact sheet of 12 frames")
    parser.add_argument("--msaa", type=int, choices=(0, 2, 4),
                        help="multisampling: smoother edges, about 2.5x the time at 4 "
                             "(default: 4 for .png, 0 for .mp4)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _load_panels(args: argparse.Namespace):
    import json
    from pathlib import Path

    from mocap.errors import FormatError
    from mocap.io import load
    from mocap.markers import Trajectories
    from mocap.motion import Motion
    from render.adapters import panel_from_motion, report_rms, resample_nearest
    from render.clip import Panel

    main = load(args.motion)
    capture = load(args.markers) if args.markers else None
    if capture is not None and not isinstance(capture, Trajectories):
        raise FormatError(args.markers, None, "--markers needs a marker capture (.c3d, .trc)")
    rms = None
    if args.report:
        try:
            report = json.loads(Path(args.report).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise FormatError(args.report, None, f"cannot read the report: {exc}") from None
        rms = report_rms(report) if isinstance(report, dict) else None
        if rms is None:
            raise FormatError(args.report, None, "no per_frame_rms_mm list in the report")
    if isinstance(main, Trajectories):
        rate, n = main.rate, main.n_frames
        markers = main.positions if capture is None else resample_nearest(capture.positions, capture.rate, rate, n)
        panels = [Panel(Path(args.motion).stem, markers=markers, rms=rms)]
    elif isinstance(main, Motion):
        rate = main.rate
        panels = [panel_from_motion(main, title=Path(args.motion).stem, markers=capture, rms=rms)]
    else:
        raise FormatError(args.motion, None, "expected a motion (.bvh, .gltf, .glb) or a marker capture (.c3d, .trc)")
    if args.compare:
        other = load(args.compare)
        if not isinstance(other, Motion):
            raise FormatError(args.compare, None, "--compare needs a motion file (.bvh)")
        world = other.world_transforms()
        if other.rate != rate:  # show it on the first motion's clock
            n = int(round(other.n_frames / other.rate * rate))
            world = resample_nearest(world, other.rate, rate, max(n, 1))
        panels.append(Panel(Path(args.compare).stem, world, other.skeleton.parents))
    return panels, rate


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from mocap.errors import SpecificationError
    from render.clip import ClipRenderer, ClipSpec

    out = Path(args.output)
    kind = out.suffix.lower()
    if kind not in (".mp4", ".png"):
        raise SpecificationError(f"-o {out.name}: the output must end in .mp4 (video) or .png (still, sheet)")
    if kind == ".mp4" and (args.frame is not None or args.sheet):
        raise SpecificationError("--frame and --sheet make stills: use them with a .png output")
    if args.frame is not None and args.sheet:
        raise SpecificationError("--frame and --sheet exclude each other")
    panels, rate = _load_panels(args)
    width, height = args.size
    msaa = args.msaa if args.msaa is not None else (4 if kind == ".png" else 0)
    spec = ClipSpec(width=width, height=height, fps=args.fps, samples=msaa, clip_name=Path(args.motion).stem)
    start = time.perf_counter()
    with ClipRenderer(panels, spec, rate=rate) as clip:
        summary = _write(clip, args, out)
    if not args.quiet:
        print(f"wrote {out} ({summary}) in {time.perf_counter() - start:.1f} s")
    return 0


def _write(clip, args: argparse.Namespace, out) -> str:
    """Render ``clip`` to ``out``: the video, a still or a contact sheet; returns a summary."""
    import sys

    import numpy as np

    from mocap.errors import SpecificationError
    from render.clip import render_video
    from render.video import contact_sheet, save_png

    width, height = args.size
    if out.suffix.lower() == ".mp4":
        from tqdm import tqdm

        with tqdm(total=clip.n_frames, unit="frame", desc=out.name,
                  disable=args.quiet or not sys.stderr.isatty()) as bar:
            n = render_video(clip, out, progress=bar.update)
        return f"{n} frames, {width}x{height} at {args.fps:g} fps"
    if args.sheet:
        import cv2

        outs = np.linspace(0, clip.n_frames - 1, min(12, clip.n_frames)).round().astype(int)
        size = (width // 3 // 2 * 2, height // 3 // 2 * 2)
        thumbs = [cv2.resize(clip.render(i), size, interpolation=cv2.INTER_AREA) for i in outs]
        labels = [f"frame {clip.source_frame(i) + 1}" for i in outs]
        save_png(out, contact_sheet(thumbs, cols=4, labels=labels))
        return f"contact sheet of {len(outs)} frames"
    src = clip.n_source_frames
    frame = src // 2 if args.frame is None else args.frame
    if not 0 <= frame < src:
        raise SpecificationError(f"--frame {frame}: the motion has frames 0..{src - 1}")
    save_png(out, clip.render_source(frame))
    return f"frame {frame}, {width}x{height}"
