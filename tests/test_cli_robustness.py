"""The CLI under bad options, unwritable outputs, empty captures and closed pipes (issue 20's list).

Each case is run through ``retarget.cli.main`` (or the installed module in a subprocess where the
process itself matters) and checked for exit status 2 and one line that says what went wrong, with
no traceback and nothing left at the output's path.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mocap.atomic import TEMP_PREFIX, atomic_write_text
from mocap.io import save
from mocap.synth import CaptureSpec, MotionSpec, synthesize
from retarget.cli import main


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """A short synthetic walk (capture, its true motion as BVH) and a capture without one sample."""
    d = tmp_path_factory.mktemp("inputs")
    traj, truth = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=0.5, rate=60.0)), rng=1)
    save(traj, d / "walk.c3d")
    save(truth.motion_of_subject(), d / "walk.bvh")
    empty = dataclasses.replace(traj, positions=np.full_like(traj.positions, np.nan))
    save(empty, d / "nan.c3d")
    save(empty, d / "nan.trc")
    return {"c3d": d / "walk.c3d", "bvh": d / "walk.bvh", "nan_c3d": d / "nan.c3d", "nan_trc": d / "nan.trc",
            "frames": traj.n_frames}


def run(capsys, *argv: object) -> tuple[int, str, str]:
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    out, err = capsys.readouterr()
    return int(code or 0), out, err


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(TEMP_PREFIX))


@pytest.mark.parametrize("argv,option,words", [
    (["render", "m.bvh", "-o", "x.mp4", "--fps", "inf"], "--fps", "positive"),
    (["render", "m.bvh", "-o", "x.mp4", "--fps", "1000"], "--fps", "at most 240"),
    (["render", "m.bvh", "-o", "x.mp4", "--size", "100000x100000"], "--size", "at most 8192x8192"),
    (["render", "m.bvh", "-o", "x.mp4", "--size", "0x0"], "--size", "at least 16x16"),
    (["render", "m.bvh", "-o", "x.mp4", "--frames", "9:3"], "--frames", "FIRST <= LAST"),
    (["render", "m.bvh", "-o", "x.mp4", "--codec", "theora"], "--codec", "invalid choice"),
    (["batch", "in", "-o", "out", "--tolerance-mm", "0"], "--tolerance-mm", "positive"),
    (["batch", "in", "-o", "out", "--tolerance-mm", "nan"], "--tolerance-mm", "positive"),
    (["batch", "in", "-o", "out", "--size", "0x0"], "--size", "at least 16x16"),
    (["batch", "in", "-o", "out", "--size", "100000x100000"], "--size", "at most 8192x8192"),
    (["batch", "in", "-o", "out", "--jobs", "0"], "--jobs", "from 1 to 256"),
    (["batch", "in", "-o", "out", "--jobs", "-1"], "--jobs", "from 1 to 256"),
    (["keys", "m.bvh", "-o", "k.glb", "--tolerance-mm", "-5"], "--tolerance-mm", "positive"),
    (["fit", "c.c3d", "-o", "f.bvh", "--report", "r.json", "--rms-threshold-mm", "inf"], "--rms-threshold-mm",
     "positive"),
    (["fit", "c.c3d", "-o", "f.bvh", "--report", "r.json", "--damping", "nan"], "--damping", ">= 0"),
    (["calibrate", "c.c3d", "-o", "s.json", "--frames", "0"], "--frames", "from 1"),
    (["demo", "--seconds", "inf"], "--seconds", "positive"),
    (["demo", "--size", "7x7"], "--size", "at least 16x16"),
])
def test_bad_options_are_refused_when_parsed(argv, option, words, capsys):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert f"argument {option}" in err and words in err, err
    assert "Traceback" not in err


def test_library_refuses_zero_workers(tmp_path):
    from mocap.errors import SpecificationError
    from retarget.pipeline.batch import run_batch

    with pytest.raises(SpecificationError, match="n_workers must be at least 1"):
        run_batch([], tmp_path, n_workers=0)


def test_atomic_errors_name_the_output_not_the_temporary_file(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(IsADirectoryError) as info:
        atomic_write_text(tmp_path / "taken", "x")
    assert info.value.filename == str(tmp_path / "taken") and info.value.filename2 is None
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError) as info:
        atomic_write_text(tmp_path / "file" / "out.json", "x")
    assert info.value.filename == str(tmp_path / "file" / "out.json")
    assert info.value.errno in (errno.EEXIST, errno.ENOTDIR)
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("place", ["directory", "below_a_file", "proc"])
@pytest.mark.parametrize("command", ["transfer", "keys", "convert"])
def test_unwritable_outputs_are_one_clear_line(command, place, inputs, tmp_path, capsys):
    ext = {"transfer": ".bvh", "keys": ".glb", "convert": ".trc"}[command]
    if place == "directory":
        out = tmp_path / f"taken{ext}"
        out.mkdir()
        reason = "a directory of that name is in the way"
    elif place == "below_a_file":
        (tmp_path / "plain").write_text("")
        out = tmp_path / "plain" / f"out{ext}"
        reason = "a part of the path is a file, not a directory"
    else:
        out = Path(f"/proc/out{ext}")
        reason = "no file can be created there"
    source = inputs["c3d"] if command == "convert" else inputs["bvh"]
    argv = {"transfer": ["transfer", source, "--target", "game", "-o", out],
            "keys": ["keys", source, "-o", out],
            "convert": ["convert", source, out]}[command]
    code, _, err = run(capsys, *argv)
    assert code == 2, err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"retarget {command}: error: cannot write {out}: {reason}"), err
    assert "Traceback" not in err
    if place == "directory":
        assert out.is_dir() and not list(out.iterdir())
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("command,capture", [("calibrate", "nan_c3d"), ("fit", "nan_c3d"), ("fit", "nan_trc")])
def test_a_capture_without_one_sample_is_refused(command, capture, inputs, tmp_path, capsys):
    argv = (["calibrate", inputs[capture], "-o", tmp_path / "s.json", "--report", tmp_path / "r.json", "--quiet"]
            if command == "calibrate" else
            ["fit", inputs[capture], "-o", tmp_path / "f.bvh", "--report", tmp_path / "r.json", "-q"])
    code, _, err = run(capsys, *argv)
    assert code == 2
    name = inputs[capture].name
    assert f"error: {name}: no marker has a sample in any of its {inputs['frames']} frames" in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_info_into_a_closed_pipe_ends_quietly(inputs):
    """``retarget info --json FILE | head`` with ``head`` gone: no BrokenPipeError traceback."""
    read, write = os.pipe()
    os.close(read)  # the reader went away before anything was written
    try:
        proc = subprocess.run([sys.executable, "-m", "retarget", "info", "--json", str(inputs["c3d"])],
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=120,
                              cwd=Path(__file__).parents[1])
    finally:
        os.close(write)
    assert "Traceback" not in proc.stderr and "BrokenPipeError" not in proc.stderr, proc.stderr
    assert proc.returncode == 141


def test_info_json_still_prints(inputs, capsys):
    code, out, _ = run(capsys, "info", "--json", inputs["c3d"])
    assert code == 0 and json.loads(out)["frames"] == inputs["frames"]
