"""``retarget render`` wiring: the fit report's residual overlay, frame ranges, WebM and --codec,
--up/--units for the input (issue 15)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap.io import save, trajectories_from_motion
from mocap.motion import Motion
from mocap.rigs import load_rig
from render.video import load_png, read_video_info
from render.video_format import VideoFormatWarning
from retarget.cli import main

N = 20  # frames at 30 Hz
SIZE = ["--size", "320x180"]


@pytest.fixture(scope="module")
def bvh(tmp_path_factory) -> Path:
    sk = load_rig("human").skeleton
    t = np.arange(N) / 30.0
    q = np.zeros((N, sk.n_dofs))
    q[:, 0], q[:, 2] = 1.0 * t, 0.95
    q[:, 6:] = 0.2 * np.sin(2 * np.pi * t[:, None] + np.arange(sk.n_dofs - 6))
    path = tmp_path_factory.mktemp("motion") / "walk.bvh"
    save(Motion(sk, q, 30.0), path)
    return path


def fit_report(path: Path, n: int, *, key: str = "top") -> Path:
    values = list(np.linspace(5.0, 60.0, n))
    data = {"marker_rms_mm": values, "thresholds": {"rms_mm": 20.0, "max_mm": 40.0}} if key == "top" else \
        {"residuals": {"per_frame_rms_mm": values}}
    path.write_text(json.dumps(data))
    return path


@pytest.mark.gl
def test_report_overlay_draws_the_strip_chart(bvh, tmp_path, gl):
    plain, overlay = tmp_path / "plain.png", tmp_path / "overlay.png"
    assert main(["render", str(bvh), "-o", str(plain), *SIZE, "--frame", "10", "--quiet"]) == 0
    report = fit_report(tmp_path / "fit.json", N)
    assert main(["render", str(bvh), "--report", str(report), "-o", str(overlay), *SIZE, "--frame", "10",
                 "--quiet"]) == 0
    a, b = load_png(plain).astype(int), load_png(overlay).astype(int)
    corner = (slice(180 - 40, 180), slice(320 - 150, 320))  # the strip chart's card, bottom right
    assert np.abs(a[corner] - b[corner]).mean() > 20  # a light card over the dark ground
    elsewhere = (slice(0, 60), slice(0, 320))
    assert np.abs(a[elsewhere] - b[elsewhere]).mean() < 1


@pytest.mark.gl
def test_calibration_report_key_is_read(bvh, tmp_path, gl):
    report = fit_report(tmp_path / "cal.json", N, key="nested")
    assert main(["render", str(bvh), "--report", str(report), "-o", str(tmp_path / "x.png"), *SIZE,
                 "--quiet"]) == 0


@pytest.mark.parametrize("key,place", [("top", "marker_rms_mm"), ("nested", "residuals.per_frame_rms_mm")])
def test_report_of_another_length_is_a_format_error(bvh, tmp_path, capsys, key, place):
    report = fit_report(tmp_path / "other.json", N + 7, key=key)
    assert main(["render", str(bvh), "--report", str(report), "-o", str(tmp_path / "x.mp4"), *SIZE]) == 2
    err = capsys.readouterr().err
    assert f"error: other.json, {place}: {N + 7} values, but the motion has {N} frames" in err, err
    assert not (tmp_path / "x.mp4").exists()


def test_report_without_values_names_the_keys(bvh, tmp_path, capsys):
    report = tmp_path / "r.json"
    report.write_text('{"frames": 3}')
    assert main(["render", str(bvh), "--report", str(report), "-o", str(tmp_path / "x.mp4")]) == 2
    assert 'other.json' not in (err := capsys.readouterr().err) and '"marker_rms_mm"' in err, err


@pytest.mark.gl
@pytest.mark.parametrize("name,first_last,frames", [("part.mp4", "5:14", 10), ("tail.webm", "12:", 8),
                                                    ("head.mp4", ":3", 4)])
def test_frame_range_and_formats(bvh, tmp_path, gl, name, first_last, frames):
    out = tmp_path / name
    assert main(["render", str(bvh), "-o", str(out), *SIZE, "--frames", first_last, "--quiet"]) == 0
    info = read_video_info(out)
    assert (info.n_frames, info.width, info.height) == (frames, 320, 180)
    if name.endswith(".webm"):
        assert out.read_bytes()[:4] == b"\x1a\x45\xdf\xa3"  # EBML: a Matroska/WebM file


@pytest.mark.gl
def test_codec_option(bvh, tmp_path, gl, capsys):
    out = tmp_path / "old.mp4"
    with pytest.warns(VideoFormatWarning, match="plays in VLC and ffmpeg but in no browser"):
        assert main(["render", str(bvh), "-o", str(out), *SIZE, "--codec", "mp4v", "--quiet"]) == 0
    assert read_video_info(out).n_frames == N
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["render", str(bvh), "-o", str(tmp_path / "v.webm"), "--codec", "h264", *SIZE]) == 2
    assert "codec 'h264' does not go in a .webm file" in capsys.readouterr().err


def test_range_past_the_end_and_misplaced_options(bvh, tmp_path, capsys):
    cases = [(["--frames", "5:99"], "the clip has source frames 0..19"),
             (["--frames", "1:4", "--frame", "2"], "--frame makes one still"),
             (["--markers-up", "Z"], "describe a --markers capture"),
             (["--up", "auto"], "--up auto is for marker files")]
    for extra, words in cases:
        out = tmp_path / ("x.png" if "--frame" in extra else "x.mp4")
        assert main(["render", str(bvh), "-o", str(out), *SIZE, *extra]) == 2, extra
        assert words in capsys.readouterr().err, extra


@pytest.mark.gl
def test_up_and_units_of_the_input(bvh, tmp_path, gl):
    """A TRC written Z up and in metres renders the same frame when told so as the same capture in
    the TRC convention (Y up, mm) read with the defaults."""
    from mocap.io import load

    tr = trajectories_from_motion(load(bvh))
    save(tr, tmp_path / "yup.trc")
    save(tr, tmp_path / "zup.trc", up="Z", units="m")
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", str(tmp_path / "yup.trc"), "-o", str(a), *SIZE, "--frame", "9", "--quiet"]) == 0
    assert main(["render", str(tmp_path / "zup.trc"), "--up", "Z", "--units", "m", "-o", str(b), *SIZE,
                 "--frame", "9", "--quiet"]) == 0
    pa, pb = load_png(a).astype(int), load_png(b).astype(int)
    body = (slice(20, 150), slice(0, 320))  # the title differs (the file name); the markers must not
    assert np.abs(pa[body] - pb[body]).mean() < 0.5
    wrong = tmp_path / "c.png"
    assert main(["render", str(tmp_path / "zup.trc"), "-o", str(wrong), *SIZE, "--frame", "9", "--quiet"]) == 0
    assert np.abs(load_png(wrong).astype(int)[body] - pa[body]).mean() > 0.5
