"""Quality flags (retarget.quality): every figure over its threshold is named, unmeasured ones are
said to be unmeasured, and the batch marks such clips suspect (exit code 3) apart from done and failed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mocap.io import save
from mocap.markers import Trajectories
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
from retarget import quality as q
from retarget.cli import main
from retarget.ik import MarkerIK


@pytest.fixture(scope="module")
def walk():
    traj, truth = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=1.0, rate=60.0),
                                         artifacts=ArtifactSpec(noise_mm=1.0)), rng=7)
    return traj, truth


def _shifted(traj: Trajectories, marker: int, by_m: float) -> Trajectories:
    """One marker moved ``by_m`` metres sideways in every frame: a marker on the wrong spot."""
    pos = traj.positions.copy()
    pos[:, marker, 0] += by_m
    return Trajectories(traj.names, pos, traj.rate)


def test_a_good_fit_is_within_every_threshold(walk):
    traj, truth = walk
    report = MarkerIK(truth.subject().markers).solve(traj).report()
    checked = q.quality(report, q.FIT)
    assert checked["over_threshold"] == [] and len(checked["within"]) == len(q.FIT)
    assert q.quality_line(checked) == f"quality: all {len(q.FIT)} checked figures within their thresholds"


def test_a_misplaced_marker_is_named_over_threshold(walk):
    """A marker 10 cm off in every frame puts every frame over the fit's 40 mm largest-error threshold;
    the flag gives the measured share (recomputed here from the report) against the 5 % limit."""
    traj, truth = walk
    report = MarkerIK(truth.subject().markers).solve(_shifted(traj, 5, 0.10)).report()
    checked = q.quality(report, q.FIT)
    over = {o["figure"]: o for o in checked["over_threshold"]}
    share = 100.0 * len(report["failing_frames"]) / report["frames"]
    assert share > 90.0
    assert over["frames over the marker-error thresholds"]["value"] == pytest.approx(share)
    assert over["frames over the marker-error thresholds"]["threshold"] == q.FAILING_FRAMES_PERCENT
    line = q.quality_line(checked)
    assert line.startswith("quality: OVER THRESHOLD: ") and "frames over the marker-error thresholds" in line


def test_unmeasured_figures_are_neither_passed_nor_failed():
    report = {"foot_skating_mm": None, "floor_penetration_mm": 7.5, "limit_violations": 2}
    checked = q.quality(report, q.TRANSFER)
    assert checked["not_measured"] == ["foot skating per contact phase"]
    assert [o["figure"] for o in checked["over_threshold"]] == ["floor penetration", "joint-limit violations"]
    assert checked["over_threshold"][1]["text"] == "joint-limit violations 2 ≠ 0"
    assert "not measured: foot skating per contact phase" in q.quality_line(checked)


def test_keys_over_their_tolerance_are_flagged():
    assert q.quality({"max_error_mm": 10.0, "tolerance_mm": 10.0}, q.KEYS)["over_threshold"] == []
    assert q.quality({"max_error_mm": 10.2, "tolerance_mm": 10.0}, q.KEYS)["over_threshold"]


@pytest.mark.slow
def test_batch_marks_a_clip_suspect_with_its_reasons_and_keeps_it_on_resume(walk, tmp_path, capsys):
    traj, _ = walk
    (tmp_path / "in").mkdir()
    save(traj, tmp_path / "in" / "good.c3d")
    save(_shifted(traj, 5, 0.10), tmp_path / "in" / "misplaced.c3d")
    out = tmp_path / "out"
    args = ["batch", str(tmp_path / "in"), "--target", "humanoid_robot", "-o", str(out), "--steps", "fit,transfer",
            "--jobs", "1"]
    assert main(args) == 3  # complete, but a clip is suspect
    summary = json.loads((out / "summary.json").read_text())
    states = {c["name"]: c for c in summary["clips"]}
    assert states["good"]["state"] == "done" and states["good"]["suspect"] == ""
    assert states["misplaced"]["state"] == "suspect"
    assert "fit: frames over the marker-error thresholds" in states["misplaced"]["suspect"]
    assert summary["done"] == 2 and summary["suspect"] == 1 and summary["failed"] == 0
    status = json.loads((out / "misplaced" / "status.json").read_text())
    fit_report = json.loads((out / "misplaced" / "fit_report.json").read_text())
    assert status["metrics"]["suspect"] and fit_report["quality"]["over_threshold"]
    err = capsys.readouterr().err
    assert "misplaced: suspect — fit: frames over the marker-error thresholds" in err
    # a re-run skips both clips (complete) and still reports the suspect one
    assert main(args) == 3
    again = json.loads((out / "summary.json").read_text())
    assert {c["name"]: c["state"] for c in again["clips"]} == {"good": "skipped", "misplaced": "skipped"}
    assert again["suspect"] == 1
    assert "misplaced: skipped (suspect) — fit:" in capsys.readouterr().err
    assert np.isfinite(states["good"]["marker_rms_mm"])


def test_fit_and_keys_commands_print_their_quality_line(walk, tmp_path, capsys):
    traj, truth = walk
    save(_shifted(traj, 5, 0.10), tmp_path / "misplaced.c3d")
    assert main(["fit", str(tmp_path / "misplaced.c3d"), "-o", str(tmp_path / "fit.bvh"),
                 "--report", str(tmp_path / "fit.json")]) == 0
    out = capsys.readouterr().out
    assert "quality: OVER THRESHOLD: frames over the marker-error thresholds" in out
    report = json.loads((tmp_path / "fit.json").read_text())
    assert report["quality"]["over_threshold"][0]["figure"] == "frames over the marker-error thresholds"
    assert main(["keys", str(tmp_path / "fit.bvh"), "-o", str(tmp_path / "k.glb"), "--tolerance-mm", "10"]) == 0
    assert "quality: the 1 checked figure is within its threshold" in capsys.readouterr().out
