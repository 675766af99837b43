"""The README's first command: ``retarget demo`` produces every promised file (at a small size here)."""

import json

import cv2
import pytest

from retarget.cli import main

pytestmark = pytest.mark.slow


def test_demo_writes_every_output(tmp_path):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--seconds", "2", "--size", "320x180", "--quiet"]) == 0
    for name in ("calibration.c3d", "walk.c3d", "walk_truth.npz", "subject.json", "subject_true.json",
                 "walk_fit.bvh", "fit_report.json", "walk_game.bvh", "transfer_report.json", "walk_game.gltf",
                 "walk_game.glb", "walk_game_keys.json", "keys_report.json", "preview.mp4", "report.json",
                 "report.html", "still_middle.png", "plot_fit_residuals.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    report = json.loads((out / "report.json").read_text())
    cap = cv2.VideoCapture(str(out / "preview.mp4"))
    try:
        frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        n_read = 0
        while cap.read()[0]:
            n_read += 1
    finally:
        cap.release()
    assert frames == n_read == report["video"]["frames"] == 61
    assert size == (320, 180)
    assert report["fit"]["limit_violations_in_written_bvh"] == 0
    assert report["transfer"]["limit_violations"] == 0
    assert report["keys"]["max_error_mm"] <= 10.0 + 1e-6
    html = (out / "report.html").read_text()
    assert "preview.mp4" in html and "plot_keys.png" in html
    assert not list(out.rglob(".tmp-*"))
