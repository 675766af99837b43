"""The chain stage by stage, as a user runs it: each ``retarget`` command timed as a subprocess.

A 20 s range-of-motion trial at 60 Hz and an 8 s walk at 120 Hz of one synthetic subject
(``retarget synth``, seeds 0 and 1), then ``calibrate``, ``fit``, ``transfer --target game``,
``keys --tolerance-mm 10``, ``render`` (1280x720) and ``info``. Wall time includes Python's start-up,
which is what a user waits for; frames/s is the stage's frames over that wall time. The figures of
issue 19 (measured before this work, another day, another load) are printed beside them for
reference — the side-by-side comparison of the contact IK is ``bench/transfer.py``'s speed section.
The load average is printed with the figures: the machine is shared.

With ``--baseline DIR`` (a checkout of an earlier revision, e.g. ``git worktree add /tmp/base REV``)
every stage also runs with that revision's code on the same input files, right after this
checkout's, so that the two are compared side by side in one run; "inside" figures (the command's
own time, from its report) are printed where the report gives them. Both checkouts are
byte-compiled first, as an installed package is (a tree without bytecode caches, under
``PYTHONDONTWRITEBYTECODE``, compiled its sources in every command: ~0.1 s of each wall time).

Usage: python bench/pipeline.py [--size 1280x720] [--skip-render] [--baseline DIR]; the last line is JSON.
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: issue 19's table (wall seconds, frames/s) before this work, for reference only
ISSUE_19 = {"calibrate": (15.3, None), "fit": (1.4, 6928), "transfer": (5.6, 170), "keys": (3.2, 300),
            "render": (6.6, 37), "info": (1.1, None)}


def run(args: list[str], cwd: Path, code: Path = ROOT) -> float:
    """Wall seconds of ``retarget ARGS`` in ``cwd`` with the code of the checkout ``code``."""
    env = dict(os.environ, PYTHONPATH=str(code))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "retarget", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"retarget {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--skip-render", action="store_true")
    ap.add_argument("--baseline", type=Path, help="a checkout of an earlier revision to run beside this one")
    a = ap.parse_args()
    # both checkouts byte-compiled first, as an installed package is: with PYTHONDONTWRITEBYTECODE set
    # (as on the benchmark machine) a tree without caches compiles its sources in every command
    for code in [ROOT] + ([a.baseline] if a.baseline else []):
        for package in ("mocap", "retarget", "render"):
            compileall.compile_dir(str(Path(code) / package), quiet=1)
    with tempfile.TemporaryDirectory(prefix="bench-pipeline-") as tmp:
        d = Path(tmp)
        run(["synth", "rom.c3d", "--motion", "rom", "--seconds", "20", "--rate", "60", "--subject-scale", "0.1",
             "--misplace-mm", "15", "--subject-out", "subject_true.json", "--truth", "rom_truth.npz", "--seed", "0"], d)
        run(["synth", "walk.c3d", "--motion", "walk", "--seconds", "8", "--rate", "120", "--subject",
             "subject_true.json", "--realistic", "--truth", "walk_truth.npz", "--seed", "1"], d)
        stages = [
            ("calibrate", 20 * 60, ["calibrate", "rom.c3d", "-o", "subject.json", "--report", "calibration.json"]),
            ("fit", 961, ["fit", "walk.c3d", "--subject", "subject.json", "-o", "walk_fit.bvh", "--report",
                          "fit.json"]),
            ("transfer", 961, ["transfer", "walk_fit.bvh", "--target", "game", "-o", "walk_game.bvh", "--report",
                               "transfer.json", "--lowpass-hz", "10"]),
            ("keys", 961, ["keys", "walk_game.bvh", "--tolerance-mm", "10", "-o", "walk_game.glb", "--report",
                           "keys.json"]),
            ("render", None, ["render", "walk_game.bvh", "-o", "walk_game.mp4", "--size", a.size, "--quiet"]),
            ("info", None, ["info", "walk.c3d"]),
        ]
        out: dict = {"stages": {}, "issue_19": {k: {"seconds": s, "frames_per_second": f}
                                               for k, (s, f) in ISSUE_19.items()}}
        print(f"{'stage':10s} {'wall s':>8s} {'frames/s':>9s}   {'issue 19: s':>11s} {'frames/s':>9s}")
        for name, frames, args in stages:
            if name == "render" and a.skip_render:
                continue
            if a.baseline:
                out.setdefault("baseline", {})[name] = _baseline_stage(name, frames, args, d, a.baseline)
            seconds = run(args, d)
            if name == "render":
                frames = int(8 * 30) + 1  # 8 s at the default 30 fps
            fps = frames / seconds if frames else None
            out["stages"][name] = {"seconds": seconds, "frames": frames, "frames_per_second": fps}
            ref_s, ref_f = ISSUE_19[name]
            print(f"{name:10s} {seconds:8.2f} {fps or float('nan'):9.0f}   {ref_s:11.1f} "
                  f"{ref_f if ref_f is not None else float('nan'):9.0f}")
        rep = json.loads((d / "transfer.json").read_text())
        out["transfer_quality"] = {k: rep.get(k) for k in ("foot_skating_mm", "floor_penetration_mm",
                                                            "limit_violations", "ik")}
        # inside the command: the call's own time, without Python's start-up and the file reading
        keys = json.loads((d / "keys.json").read_text())
        out["inside"] = {"transfer": {"seconds": rep["seconds"], "frames_per_second": 961 / rep["seconds"]},
                         "keys": {"seconds": keys["seconds"], "frames_per_second": 961 / keys["seconds"],
                                  "keys": keys["keys"]}}
        for name, v in out["inside"].items():
            print(f"inside {name:9s} {v['seconds']:6.2f} s {v['frames_per_second']:7.0f} frames/s")
        # the floor of any command's start-up on this machine: the interpreter and numpy alone
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import numpy"], check=True)
        out["import_numpy_seconds"] = time.perf_counter() - t0
        print(f"python -c 'import numpy': {out['import_numpy_seconds']:.2f} s wall (start-up floor)")
        out["loadavg"] = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else None
        print(f"load average {out['loadavg']}")
        print(json.dumps(out))


def _baseline_stage(name: str, frames: int | None, args: list[str], d: Path, code: Path) -> dict:
    """The stage with the baseline's code on the same inputs, writing ``base_``-prefixed outputs."""
    renamed = [f"base_{v}" if k in ("-o", "--report") else v for k, v in zip(["", *args[:-1]], args)]
    seconds = run(renamed, d, code)
    figures: dict = {"seconds": seconds, "frames_per_second": frames / seconds if frames else None}
    report = next((v for k, v in zip(["", *renamed[:-1]], renamed) if k == "--report"), None)
    if report and (d / report).exists():
        inside = json.loads((d / report).read_text()).get("seconds")
        if inside:
            figures["inside_seconds"] = inside
    inside_text = f", inside {figures['inside_seconds']:.2f} s" if "inside_seconds" in figures else ""
    print(f"  baseline {name:9s} {seconds:6.2f} s wall{inside_text}")
    return figures


if __name__ == "__main__":
    main()
