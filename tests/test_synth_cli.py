"""``retarget synth``: files written, the truth matches them, subjects replay, bad input exits 2."""

import json

import numpy as np
import pytest

import mocap.io as io
from mocap.rigs import rig_from_file
from mocap.synth import Truth
from retarget.cli import main


def test_bare_synth_writes_the_clean_truth(tmp_path, capsys):
    out, truth = tmp_path / "walk.c3d", tmp_path / "walk_truth.npz"
    assert main(["synth", str(out), "--motion", "walk", "--seconds", "1.5", "--rate", "60", "--truth", str(truth)]) == 0
    text = capsys.readouterr().out
    assert "none (clean capture)" in text and "mm, Z up" in text
    traj, t = io.load(out), Truth.load(truth)
    assert traj.n_frames == 91 and traj.names == tuple(t.marker_names)
    np.testing.assert_allclose(traj.positions, t.markers_clean, atol=2e-6, rtol=0)  # float32 millimetres


def test_a_calibration_subject_replays_in_a_second_trial(tmp_path, capsys):
    subject = tmp_path / "subject.json"
    assert main(["synth", str(tmp_path / "rom.trc"), "--motion", "tpose", "--seconds", "0.5", "--rate", "30",
                 "--subject-scale", "0.1", "--misplace-mm", "15", "--subject-out", str(subject),
                 "--truth", str(tmp_path / "rom.npz"), "--seed", "3"]) == 0
    rig = rig_from_file(subject)
    first = Truth.load(tmp_path / "rom.npz")
    np.testing.assert_allclose(rig.markers.offsets, first.marker_offsets, atol=0)
    np.testing.assert_allclose(rig.skeleton.offsets, first.subject().skeleton.offsets, atol=0)
    assert json.loads(subject.read_text())["units"] == "m"
    assert main(["synth", str(tmp_path / "walk.c3d"), "--subject", str(subject), "--realistic", "--seconds", "1",
                 "--rate", "60", "--truth", str(tmp_path / "walk.npz"), "--seed", "4"]) == 0
    second = Truth.load(tmp_path / "walk.npz")
    np.testing.assert_allclose(second.marker_offsets, first.marker_offsets, atol=0)
    s = second.artifact_summary()
    assert s["swaps"] == 2 and s["spikes"] == 4 and abs(s["gap_fraction"] - 0.02) < 0.004
    assert "noise 0.7 mm" in capsys.readouterr().out


def test_explicit_options_override_the_realistic_preset(tmp_path):
    assert main(["synth", str(tmp_path / "a.trc"), "--realistic", "--swaps", "0", "--spikes", "1",
                 "--seconds", "1", "--rate", "30", "--truth", str(tmp_path / "a.npz")]) == 0
    s = Truth.load(tmp_path / "a.npz").artifact_summary()
    assert s["swaps"] == 0 and s["spikes"] == 1


@pytest.mark.parametrize("args, words", [
    (["x.bvh", "--truth", "x.npz"], ".c3d or .trc"),
    (["x.c3d", "--truth", "x.json"], ".npz"),
    (["x.c3d", "--truth", "x.npz", "--subject", "s.json", "--misplace-mm", "5"], "--misplace-mm"),
    (["x.c3d", "--truth", "x.npz", "--subject", "missing.json"], "missing.json"),
    (["x.c3d", "--truth", "x.npz", "--pixel-noise", "0.5"], "--cameras"),
    (["x.c3d", "--truth", "x.npz", "--speed", "5"], "speed"),
])
def test_bad_input_exits_2_with_a_message(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.json").write_text("{}")
    assert main(["synth", *args]) == 2
    assert words in capsys.readouterr().err
