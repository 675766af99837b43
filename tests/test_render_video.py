"""Videos read back with PyAV, PNG stills, contact sheets, the HUD, and ``retarget render``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from render.errors import VideoError
from render.hud import draw_text, hud_lines
from render.video import VideoWriter, contact_sheet, load_png, read_video_frames, read_video_info, save_png, write_video


def frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    out = []
    for i in range(n):
        f = np.full((h, w, 3), 30, np.uint8)
        f[:, : (i * 5) % w] = (200, 60, 20)  # a growing red bar: frames differ, colour order checkable
        out.append(f)
    return out


@pytest.mark.parametrize("encoder", ["thread", "process"])
def test_video_reads_back_with_count_size_and_rate(tmp_path: Path, encoder: str):
    path = tmp_path / "clip.mp4"
    assert write_video(path, frames(12), fps=24.0, encoder=encoder) == 12
    info = read_video_info(path)
    assert info == (12, 64, 48, 24.0)
    back = read_video_frames(path)
    assert len(back) == 12
    # RGB in, RGB out (the writer converts to OpenCV's BGR): the bar is red, not blue
    bar = back[-1][:, :20].reshape(-1, 3).mean(0)
    assert bar[0] > 150 and bar[2] < 80
    assert not list(tmp_path.glob(".tmp-*")), "the temporary file was renamed"


@pytest.mark.parametrize("encoder", ["thread", "process"])
def test_writer_buffers_are_zero_copy(tmp_path: Path, encoder: str):
    with VideoWriter(tmp_path / "b.mp4", 10.0, (32, 16), encoder=encoder, buffers=2) as w:
        for i in range(7):  # more frames than buffers: they are recycled
            buf = w.buffer()
            buf[:] = i * 30
            w.submit(buf)
        with pytest.raises(VideoError, match="submit"):
            w.submit(np.zeros((16, 32, 3), np.uint8))
    back = read_video_frames(tmp_path / "b.mp4")
    assert len(back) == 7 and abs(int(back[6].mean()) - 180) < 8


def test_writer_rejects_wrong_frames_and_leaves_no_file(tmp_path: Path):
    path = tmp_path / "bad.mp4"
    with pytest.raises(VideoError, match=r"frame 1 is uint8 \(48, 62, 3\); the video is \(48, 64, 3\) uint8"):
        with VideoWriter(path, 30.0, (64, 48)) as w:
            w.write(frames(1)[0])
            w.write(np.zeros((48, 62, 3), np.uint8))
    assert not path.exists() and not list(tmp_path.glob(".tmp-*"))
    with pytest.raises(VideoError, match="even"):
        VideoWriter(path, 30.0, (63, 48))
    with pytest.raises(VideoError, match="no frames"):
        with VideoWriter(path, 30.0, (64, 48)):
            pass
    assert not path.exists()
    with pytest.raises(VideoError, match="codec 'xvid' does not go in a .mp4 file; choose one of h264, mp4v"):
        VideoWriter(tmp_path / "x.mp4", 30.0, (64, 48), codec="xvid")
    for encoder in ("thread", "process"):  # an encoder FFmpeg does not have fails at the start
        w = VideoWriter(tmp_path / "x.mp4", 30.0, (64, 48), encoder=encoder)
        w.format = dataclasses.replace(w.format, encoder="libnothere")
        with pytest.raises(VideoError, match="x.mp4: encoding failed: .*libnothere"):
            with w:
                pass
    assert not list(tmp_path.iterdir())


def test_png_and_contact_sheet(tmp_path: Path):
    imgs = frames(5)
    save_png(tmp_path / "a.png", imgs[3])
    assert np.array_equal(load_png(tmp_path / "a.png"), imgs[3])
    sheet = contact_sheet(imgs, cols=3, labels=[f"f{i}" for i in range(5)], pad=2)
    assert sheet.shape == (2 * 48 + 3 * 2, 3 * 64 + 4 * 2, 3)
    assert np.array_equal(sheet[2 + 48 + 2:2 + 48 + 2 + 48, 2:2 + 64][30:], imgs[3][30:])  # below the label
    assert not np.array_equal(sheet[2:2 + 48, 2:2 + 64][:20, 32:], imgs[0][:20, 32:])  # the label, top right
    with pytest.raises(VideoError, match="image 1"):
        contact_sheet([imgs[0], imgs[0][:10]])


def test_hud_text():
    img = np.full((120, 200, 3), 240, np.uint8)
    lines = hud_lines(clip="walk", frame=4, n_frames=10, time=0.133, rms=0.0123)
    assert lines == ["walk", "frame 5/10   t = 0.13 s", "marker RMS  12.3 mm"]
    assert hud_lines(clip="x", frame=0, n_frames=1, time=0.0, rms=float("nan"))[-1] == "marker RMS  --"
    draw_text(img, lines)
    assert (img < 100).any()


def write_bvh(path: Path, frames: int = 20) -> Path:
    from mocap.io import save
    from mocap.motion import Motion
    from mocap.rigs import load_rig

    sk = load_rig("human").skeleton
    t = np.arange(frames) / 30.0
    q = np.zeros((frames, sk.n_dofs))
    q[:, 0] = 1.0 * t
    q[:, 2] = 0.95
    q[:, 6:] = 0.2 * np.sin(2 * np.pi * t[:, None] + np.arange(sk.n_dofs - 6))
    save(Motion(sk, q, 30.0), path)
    return path


@pytest.mark.gl
def test_retarget_render_command(tmp_path: Path, gl):
    from retarget.cli import main

    bvh = write_bvh(tmp_path / "walk.bvh")
    out = tmp_path / "walk.mp4"
    assert main(["render", str(bvh), "-o", str(out), "--size", "160x96", "--fps", "15", "--quiet"]) == 0
    info = read_video_info(out)
    assert (info.width, info.height, info.fps) == (160, 96, 15.0)
    assert info.n_frames == 10  # 20 frames at 30 Hz = 0.633 s -> 10 frames at 15 fps
    png = tmp_path / "pose.png"
    assert main(["render", str(bvh), "--compare", str(bvh), "-o", str(png), "--size", "160x96", "--frame", "5",
                 "--quiet"]) == 0
    assert load_png(png).shape == (96, 160, 3)
    sheet = tmp_path / "sheet.png"
    assert main(["render", str(bvh), "--sheet", "-o", str(sheet), "--size", "192x96", "--quiet"]) == 0
    assert load_png(sheet).shape[1] > 192
    report = tmp_path / "fit.json"
    report.write_text('{"marker_rms_mm": [12.0, null' + ', 14.5' * 18 + ']}')  # a fit report: one value a frame
    assert main(["render", str(bvh), "--report", str(report), "-o", str(png), "--size", "160x96", "--quiet"]) == 0
    # markers from a capture (here the joint centres, with a gap), and a capture rendered on its own
    from mocap.io import load, save, trajectories_from_motion
    from mocap.markers import Trajectories

    tr = trajectories_from_motion(load(bvh))
    pos = tr.positions.copy()
    pos[3:6, 2] = np.nan
    save(Trajectories(tr.names, pos, tr.rate), tmp_path / "cap.trc")
    assert main(["render", str(bvh), "--markers", str(tmp_path / "cap.trc"), "-o", str(png), "--size", "160x96",
                 "--frame", "4", "--quiet"]) == 0
    assert main(["render", str(tmp_path / "cap.trc"), "-o", str(out), "--size", "160x96", "--quiet"]) == 0
    assert read_video_info(out).n_frames == 20


def test_retarget_render_command_errors(tmp_path: Path, capsys):
    from retarget.cli import main

    bvh = write_bvh(tmp_path / "walk.bvh", frames=3)
    assert main(["render", str(bvh), "-o", str(tmp_path / "x.avi")]) == 2
    assert "must end in .mp4" in capsys.readouterr().err
    assert main(["render", str(bvh), "-o", str(tmp_path / "x.mp4"), "--frame", "1"]) == 2
    assert main(["render", str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "x.png")]) == 2
    with pytest.raises(SystemExit):
        main(["render", str(bvh), "-o", str(tmp_path / "x.mp4"), "--size", "161x90"])
    assert "even" in capsys.readouterr().err


@pytest.mark.gl
def test_examples_write_their_videos(tmp_path: Path, gl):
    """The seed's example scenes (``python -m render OUT``) run, at a tiny size."""
    from render.demo import main

    assert main([str(tmp_path), "--size", "96x64", "--seconds", "0.2"]) == 0
    for name in ("car.mp4", "robot_arm.mp4", "walk.mp4"):
        info = read_video_info(tmp_path / name)
        assert (info.n_frames, info.width, info.height) == (6, 96, 64), name
    assert load_png(tmp_path / "walk.png").shape == (64, 96, 3)
