"""``retarget view FILE... [--port N] [--no-browser]``: the interactive viewer.

Wiring into the ``retarget`` CLI is one module in its commands package with ``NAME = "view"``,
``HELP``, ``DESCRIPTION`` and these two functions (``add_arguments(parser)``, ``run(args) -> int``).
"""

from __future__ import annotations

import argparse

NAME = "view"
HELP = "look at motions, captures and fits in the browser; pose by dragging joints (IK)"
DESCRIPTION = """\
Serve an interactive viewer on this machine and open it in the browser: the skeletons (joints and
bones), markers coloured by residual, the floor and foot contacts; play/pause, a timeline, frame
stepping; several files side by side or overlaid. Drag any joint: the server solves the IK (damped
least squares, joint limits as hard bounds) with the feet pinned ("pin feet") and streams the pose
back. "key" stores the edited pose at the frame, "undo" goes back, "save" writes NAME_edited.bvh/.gltf/.glb
beside the file (or in --out-dir).

FILE: motions (.bvh, .gltf, .glb), marker captures (.c3d, .trc; overlaid on the first motion), a fit
report (.json: per-frame and per-marker RMS) and a rig or calibrated subject (.json: joint limits and
the marker set, for residuals). A motion whose joints are a built-in rig's uses that rig's limits.

The server binds 127.0.0.1 and prints its URL with a random token; only that URL works. Ctrl-C stops it.

examples:
  retarget view walk_fit.bvh walk.c3d fit_report.json subject.json
  retarget view walk.bvh walk_game.bvh --layout overlay
  retarget view walk.bvh --no-browser --port 8765
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE", help="motions, captures, a fit report, a rig/subject")
    parser.add_argument("--port", type=int, default=0, help="TCP port (default: a free one)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to bind (default 127.0.0.1: this machine only; the token still applies)")
    parser.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    parser.add_argument("--rig", help="rig for joint limits and markers (built-in name or .json)")
    parser.add_argument("--out-dir", help="where 'save' writes (default: beside each file)")


def run(args: argparse.Namespace) -> int:
    from retarget.viewer.server import serve

    server = serve(args.files, port=args.port, host=args.host, open_browser=not args.no_browser, rig=args.rig,
                   out_dir=args.out_dir)
    for actor in server.scene.actors:
        print(f"{actor.name}: {actor.n_frames} frames at {actor.rate:g} Hz; {actor.note}")
    print(f"viewer at {server.url}  (Ctrl-C to stop)", flush=True)
    try:
        server.wait()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0
