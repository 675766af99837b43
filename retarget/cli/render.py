"""``retarget render MOTION -o OUT.mp4|png``: preview a motion (and its markers) as a video or a still."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from mocap.errors import SpecificationError
from retarget.cli.options import add_input_options, fps_argument, input_options, size_argument

if TYPE_CHECKING:  # for the annotations only: ``--help`` must not import numpy or the renderer
    import numpy as np

    from render.clip import ClipRenderer, Panel

NAME = "render"
HELP = "render a motion (with markers, a fit report, a comparison) to an MP4/WebM video or a PNG still"
DESCRIPTION = """\
Render a motion as a skeleton (bones as capsules, joints as spheres) on a ground grid with a shadow,
followed by a smoothed camera, with a HUD (clip, frame, time, marker RMS). --markers overlays the
measured markers of a capture (missing samples are not drawn); --report takes the per-frame marker
RMS from a fit report ("marker_rms_mm") or a calibration report ("residuals.per_frame_rms_mm") and
draws it as a strip chart with the fit's RMS threshold (one value per frame of the motion, or it is
refused); --compare puts a second motion (e.g. the retargeted character) in a panel beside the
first. MOTION may also be a capture (.c3d, .trc): its markers alone are drawn. --up/--units say
how to read MOTION, --markers-up/--markers-units the capture (as in every other command).

The video format follows the extension: .mp4 is H.264 (yuv420p, index at the front: plays in every
browser), .webm is VP9; --codec mp4v writes OpenCV's MPEG-4 part 2 (no browser plays it; with a
warning). The video is checked (every frame there, the file closes cleanly) before it is renamed into
place. --frames FIRST:LAST renders source frames FIRST..LAST only (0-based, inclusive; either may be
left out), the HUD still counting from the clip's start. Sizes are even, 16 to 8192 pixels; --fps at
most 240. A .png output is one frame (--frame N, default the middle one) or, with --sheet, a contact
sheet of 12 frames spread over the clip (or over --frames). Rendering is headless (EGL, Mesa
llvmpipe is enough); on Debian/Ubuntu it needs the packages libegl1, libgl1-mesa-dri and libegl-mesa0.

examples:
  retarget render walk.bvh -o walk.mp4
  retarget render walk.bvh --markers walk.c3d --report walk_report.json -o walk_fit.mp4
  retarget render walk.bvh --compare walk_game.bvh -o compare.webm --size 1920x1080 --fps 60
  retarget render long_take.bvh --frames 1200:1800 -o excerpt.mp4      # a short preview of a long clip
  retarget render walk.trc --up Z -o markers.mp4                        # a TRC exported Z up
  retarget render walk.bvh --frame 120 -o pose.png
  retarget render walk.bvh --sheet -o overview.png
  retarget render walk_game.glb -o keys_preview.mp4              # keyframes played back from glTF
"""

VIDEO_SUFFIXES = (".mp4", ".webm")


def frame_range(text: str) -> tuple[int | None, int | None]:
    """``--frames FIRST:LAST``: source frames, 0-based and inclusive; either side may be empty."""
    first, sep, last = text.partition(":")
    try:
        a = int(first) if first.strip() else None
        b = int(last) if last.strip() else None
    except ValueError:
        a = b = -1
    if not sep or (a is not None and a < 0) or (b is not None and b < 0) or (a is not None and b is not None and b < a):
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST, two frame numbers >= 0 with FIRST <= LAST "
                                         f"(either may be left out), got {text!r}")
    return a, b


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("motion", help="a .bvh or .gltf/.glb motion (or a .c3d/.trc capture: markers only)")
    parser.add_argument("-o", "--output", required=True,
                        help="OUT.mp4 (H.264) or OUT.webm (VP9) video, or OUT.png (a still or --sheet)")
    parser.add_argument("--markers", metavar="CAPTURE", help="a .c3d or .trc capture to overlay")
    parser.add_argument("--report", metavar="REPORT.json",
                        help="a fit or calibration report: per-frame marker RMS and the fit's threshold")
    parser.add_argument("--compare", metavar="OTHER.bvh", help="a second motion, drawn in a panel on the right")
    parser.add_argument("--size", type=size_argument, default=(1280, 720),
                        help="WIDTHxHEIGHT, even, 16 to 8192 pixels (default 1280x720)")
    parser.add_argument("--fps", type=fps_argument, default=30.0,
                        help="video frame rate, at most 240 (default 30)")
    parser.add_argument("--codec", choices=("h264", "vp9", "mp4v"),
                        help="video codec (default: by extension, .mp4 h264, .webm vp9; mp4v plays in no browser)")
    parser.add_argument("--frames", type=frame_range, metavar="FIRST:LAST",
                        help="source frames to render (0-based, inclusive; default: all)")
    parser.add_argument("--frame", type=int, help="source frame of a .png still (default: the middle one)")
    parser.add_argument("--sheet", action="store_true", help="with .png: a contact sheet of 12 frames")
    parser.add_argument("--msaa", type=int, choices=(0, 2, 4),
                        help="multisampling: smoother edges, about 2.5x the time at 4 "
                             "(default: 4 for .png, 0 for video)")
    add_input_options(parser, what="MOTION")
    add_input_options(parser, prefix="markers-", what="the --markers capture")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def _report_rms(path: str, n_frames: int) -> tuple[np.ndarray, float | None]:
    """Per-frame RMS ``(F,)`` metres and the RMS threshold (metres or None) from a report file."""
    import json
    from pathlib import Path

    from mocap.errors import FormatError
    from render.adapters import report_rms, report_rms_threshold

    try:
        report = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise FormatError(path, None, f"cannot read the report: {exc}") from None
    rms = report_rms(report) if isinstance(report, dict) else None
    if rms is None:
        raise FormatError(path, None, "no per-frame marker RMS in the report (a fit report's \"marker_rms_mm\" "
                                      "list or a calibration report's \"residuals\": {\"per_frame_rms_mm\"})")
    key = "marker_rms_mm" if isinstance(report.get("marker_rms_mm"), list) else "residuals.per_frame_rms_mm"
    if len(rms) != n_frames:  # another clip's values would label the wrong frames
        raise FormatError(path, key, f"{len(rms)} values, but the motion has {n_frames} frames: "
                                     "a report of another clip?")
    return rms, report_rms_threshold(report)


def _load_panels(args: argparse.Namespace) -> tuple[list[Panel], float]:
    from pathlib import Path

    from mocap.errors import FormatError
    from mocap.io import load
    from mocap.markers import Trajectories
    from mocap.motion import Motion
    from render.adapters import panel_from_motion, resample_nearest
    from render.clip import Panel

    main = load(args.motion, **input_options(args.motion, args.up, args.units))
    capture: Trajectories | None = None
    if args.markers:
        loaded = load(args.markers, **input_options(args.markers, args.markers_up, args.markers_units))
        if isinstance(loaded, Trajectories):
            capture = loaded
        else:
            raise FormatError(args.markers, None, "--markers needs a marker capture (.c3d, .trc)")
    elif args.markers_up is not None or args.markers_units is not None:
        raise SpecificationError("--markers-up/--markers-units describe a --markers capture; none is given")
    if not isinstance(main, (Trajectories, Motion)):
        raise FormatError(args.motion, None, "expected a motion (.bvh, .gltf, .glb) or a marker capture (.c3d, .trc)")
    rate, n = main.rate, main.n_frames
    rms, threshold = _report_rms(args.report, n) if args.report else (None, None)
    if isinstance(main, Trajectories):
        markers = main.positions if capture is None else resample_nearest(capture.positions, capture.rate, rate, n)
        panels = [Panel(Path(args.motion).stem, markers=markers, rms=rms, rms_threshold=threshold)]
    else:
        panels = [panel_from_motion(main, title=Path(args.motion).stem, markers=capture, rms=rms,
                                    rms_threshold=threshold)]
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


def _check_outputs(args: argparse.Namespace, out: Path) -> str:
    """The output's kind (``.mp4``, ``.webm``, ``.png``) after checking the options that go with it."""
    kind = out.suffix.lower()
    if kind not in (*VIDEO_SUFFIXES, ".png"):
        raise SpecificationError(f"-o {out.name}: the output must end in .mp4 (H.264), .webm (VP9) "
                                 "or .png (still, sheet)")
    if kind in VIDEO_SUFFIXES and (args.frame is not None or args.sheet):
        raise SpecificationError("--frame and --sheet make stills: use them with a .png output")
    if kind == ".png" and args.codec:
        raise SpecificationError("--codec is for a video output (.mp4, .webm)")
    if args.frame is not None and (args.sheet or args.frames):
        raise SpecificationError("--frame makes one still: not with --sheet or --frames")
    if kind == ".png" and args.frames and not args.sheet:
        raise SpecificationError("--frames with a .png output needs --sheet (a still is one --frame)")
    return kind


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from render.clip import ClipRenderer, ClipSpec

    out = Path(args.output)
    kind = _check_outputs(args, out)
    if kind in VIDEO_SUFFIXES:
        from render.video_format import video_format

        video_format(out, args.codec)  # a codec that does not go in this file: refused before rendering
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


def _write(clip: ClipRenderer, args: argparse.Namespace, out: Path) -> str:
    """Render ``clip`` to ``out``: the video, a still or a contact sheet; returns a summary."""
    import sys

    import numpy as np

    from render.clip import render_video
    from render.video import contact_sheet, save_png

    width, height = args.size
    first, last = args.frames or (None, None)
    frames = clip.output_frames(first or 0, last) if args.frames else range(clip.n_frames)
    if out.suffix.lower() in VIDEO_SUFFIXES:
        from tqdm import tqdm

        with tqdm(total=len(frames), unit="frame", desc=out.name,
                  disable=args.quiet or not sys.stderr.isatty()) as bar:
            n = render_video(clip, out, frames=frames, codec=args.codec, progress=bar.update)
        a, b = clip.source_frame(frames[0]), clip.source_frame(frames[-1])
        shown = f"source frames {a}..{b}, " if args.frames else ""
        return f"{n} frames, {shown}{width}x{height} at {args.fps:g} fps"
    if args.sheet:
        import cv2

        outs = np.linspace(frames[0], frames[-1], min(12, len(frames))).round().astype(int)
        size = (width // 3 // 2 * 2, height // 3 // 2 * 2)
        thumbs = [cv2.resize(clip.render(i), size, interpolation=cv2.INTER_AREA) for i in outs]
        labels = [f"frame {clip.source_frame(i) + 1}" for i in outs]  # 1-based, as the HUD counts
        save_png(out, contact_sheet(thumbs, cols=4, labels=labels))
        return f"contact sheet of {len(outs)} frames"
    src = clip.n_source_frames
    frame = src // 2 if args.frame is None else args.frame
    if not 0 <= frame < src:
        raise SpecificationError(f"--frame {frame}: the motion has frames 0..{src - 1}")
    save_png(out, clip.render_source(frame))
    return f"frame {frame}, {width}x{height}"
