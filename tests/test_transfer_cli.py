"""``retarget transfer``: from files to files, a report, and errors with exit code 2."""

from __future__ import annotations

import json

import pytest
from support.transfer_motions import REAL_BVH_DIR, synth_motion

from mocap.io import load, save
from mocap.motion import Motion
from retarget.cli import main


@pytest.fixture(scope="module")
def walk_bvh(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "walk.bvh"
    save(synth_motion("walk", seconds=1.6, rate=50.0)[0], path)
    return path


@pytest.mark.parametrize("target", ["humanoid_robot", "robot_arm"])
def test_transfer_writes_the_motion_and_the_report(walk_bvh, tmp_path, capsys, target):
    out, rep = tmp_path / "out.bvh", tmp_path / "r.json"
    assert main(["transfer", str(walk_bvh), "--target", target, "-o", str(out), "--report", str(rep)]) == 0
    report = json.loads(rep.read_text())
    for key in ("foot_skating_mm", "foot_skating_naive_mm", "floor_penetration_mm", "limit_violations",
                "end_effector_error_mm", "jitter", "mapping"):
        assert key in report
    assert report["limit_violations"] == 0
    if target == "humanoid_robot":
        assert report["foot_skating_mm"] <= 2.0 and report["mapping"]["hip_l"] == "l_hip"
    else:
        assert report["end_effector_error_max_mm"] < 1.0
    motion = load(out, units="cm")  # written in cm; an arm is no human figure to guess its units from
    assert isinstance(motion, Motion) and motion.n_frames == 81
    text = capsys.readouterr().out
    assert "read  walk.bvh" in text and "wrote out.bvh" in text


@pytest.mark.slow
def test_transfer_to_a_bvh_skeleton_with_a_map(walk_bvh, tmp_path):
    target = REAL_BVH_DIR / "bvhpython_test_mocapbank.bvh"
    mapfile = tmp_path / "m.toml"
    mapfile.write_text('[joints]\n"neck" = ""\n')
    out, rep = tmp_path / "o.bvh", tmp_path / "r.json"
    assert main(["transfer", str(walk_bvh), "--target", str(target), "--map", str(mapfile), "-o", str(out),
                 "--report", str(rep)]) == 0
    report = json.loads(rep.read_text())
    assert "neck" not in report["mapping"] and report["foot_skating_mm"] <= 2.0


@pytest.mark.parametrize("args, message", [
    (["--target", "dragon"], "unknown target 'dragon'"),
    (["--target", "game", "--map", "nope"], "mapping file 'nope' not found"),
    (["--target", "game", "--map", "example"], "has no joint"),
    (["--target", "game", "--root-scale", "-2"], "--root-scale: must be a positive number"),
])
def test_bad_input_exits_2_with_a_message(walk_bvh, tmp_path, capsys, args, message):
    try:
        code = main(["transfer", str(walk_bvh), "-o", str(tmp_path / "o.bvh"), *args])
    except SystemExit as exc:  # options are checked while parsing (argparse exits with 2)
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err


def test_help_shows_examples(capsys):
    with pytest.raises(SystemExit):
        main(["transfer", "--help"])
    assert "examples:" in capsys.readouterr().out
