"""Video outputs that cannot lie: the format by extension, the check before the rename, full disks,
a dying encoder, and shared memory that never outlives its run.

Files are read back with PyAV (FFmpeg's demuxer) and, for the MP4 layout, by parsing the boxes here.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest

from render.errors import VideoError
from render.frame_buffers import (
    SEGMENT_PREFIX,
    FrameBuffers,
    remove_stale_segments,
    segment_owner,
)
from render.frame_sink import OpenCVSink, PyAVSink
from render.video import VideoWriter, read_video_frames, read_video_info, write_video
from render.video_check import check_video, mp4_top_level_boxes
from render.video_format import VideoFormatWarning, video_format

SHM = Path("/dev/shm")
needs_dev_shm = pytest.mark.skipif(not SHM.is_dir(), reason="POSIX shared memory is not listed in /dev/shm here")


def frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    out = []
    for i in range(n):
        f = np.full((h, w, 3), 30, np.uint8)
        f[:, : (i * 3) % w] = (200, 60, 20)  # a growing red bar: frames differ
        out.append(f)
    return out


def noise(n: int, w: int = 320, h: int = 240, seed: int = 0) -> list[np.ndarray]:
    """Frames that do not compress (for filling a disk)."""
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]


def my_segments() -> list[str]:
    return [p.name for p in SHM.iterdir() if segment_owner(p.name) == os.getpid()] if SHM.is_dir() else []


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def codec_name(path: Path) -> tuple[str, str]:
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        return s.codec_context.name, s.codec_context.format.name


@pytest.mark.parametrize("encoder", ["thread", "process"])
@pytest.mark.parametrize("suffix, codec", [(".mp4", "h264"), (".webm", "vp9")])
def test_formats_by_extension(tmp_path: Path, encoder: str, suffix: str, codec: str):
    path = tmp_path / f"clip{suffix}"
    src = frames(25)
    assert write_video(path, src, fps=24.0, encoder=encoder) == 25
    assert codec_name(path) == (codec, "yuv420p")
    assert read_video_info(path) == (25, 64, 48, 24.0)
    if suffix == ".mp4":  # +faststart: the index before the media, so a browser plays while loading
        boxes = mp4_top_level_boxes(path)
        assert boxes.index("moov") < boxes.index("mdat"), boxes
    back = read_video_frames(path)
    assert len(back) == 25
    # BT.601 limited range in, the decoder's default (the same) out: colours survive within a few levels
    err = np.abs(back[20].astype(int) - src[20].astype(int))[4:-4, 4:-4]
    assert np.median(err) <= 3 and np.percentile(err, 90) <= 12
    assert leftovers(tmp_path) == [path.name]


def test_mp4v_fallback_warns_and_differs(tmp_path: Path):
    path = tmp_path / "old.mp4"
    with pytest.warns(VideoFormatWarning, match="no browser"):
        write_video(path, frames(10), fps=10.0, codec="mp4v", encoder="thread")
    assert codec_name(path)[0] == "mpeg4"
    boxes = mp4_top_level_boxes(path)
    assert boxes.index("moov") > boxes.index("mdat")  # OpenCV writes the index last...
    with pytest.raises(VideoError, match="index does not precede"):  # ...which the check can tell
        check_video(path, index_first=True)


def test_format_choice_errors(tmp_path: Path):
    with pytest.raises(VideoError, match=r"\.mp4 \(H\.264\) or \.webm"):
        video_format(tmp_path / "x.avi")
    with pytest.raises(VideoError, match="choose one of vp9"):
        video_format(tmp_path / "x.webm", "h264")
    with pytest.raises(VideoError, match="even"):
        VideoWriter(tmp_path / "x.mp4", 30.0, (63, 48))
    with pytest.raises(VideoError, match="fps"):
        VideoWriter(tmp_path / "x.mp4", float("inf"), (64, 48))
    assert not list(tmp_path.iterdir())


def test_check_catches_damaged_files(tmp_path: Path):
    path = tmp_path / "good.mp4"
    write_video(path, frames(40), fps=20.0, encoder="thread")
    assert check_video(path, frames=40, size=(64, 48), index_first=True).n_frames == 40
    with pytest.raises(VideoError, match="41 frames were rendered but the file holds 40"):
        check_video(path, frames=41)
    with pytest.raises(VideoError, match="64x48, the frames were 66x48"):
        check_video(path, size=(66, 48))
    data = path.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(VideoError, match="cut.mp4"):
        check_video(cut, frames=40)
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\0" * 1000)
    with pytest.raises(VideoError, match="cannot be read back"):
        check_video(junk)


def test_silently_dropped_frames_never_reach_the_path(tmp_path: Path, monkeypatch):
    """OpenCV's writer reports nothing when a frame is lost (as on a full disk): the count check does."""
    real = OpenCVSink.write

    def lossy(self, rgb):
        if self.n % 3 != 2:
            real(self, rgb)
        else:
            self.n += 1  # counted as written, never written: what cv2.VideoWriter does on ENOSPC

    monkeypatch.setattr(OpenCVSink, "write", lossy)
    path = tmp_path / "lossy.mp4"
    with (pytest.warns(VideoFormatWarning),
          pytest.raises(VideoError, match="12 frames were rendered but the file holds 8")):
        write_video(path, frames(12), fps=10.0, codec="mp4v", encoder="thread")
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("stage", ["write", "close"])
def test_os_error_in_the_encoder_is_one_clear_error(tmp_path: Path, monkeypatch, stage: str):
    """ENOSPC while encoding, or in the muxer's last writes (index, faststart rewrite): a VideoError
    with the errno, in words, and nothing at the path."""
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    real_write = PyAVSink.write
    if stage == "write":
        def write(self, rgb):
            if self.n == 5:
                full()
            real_write(self, rgb)
        monkeypatch.setattr(PyAVSink, "write", write)
    else:
        monkeypatch.setattr(PyAVSink, "close", full)
    path = tmp_path / "full.mp4"
    with pytest.raises(VideoError, match="full.mp4: could not write the video: the disk is full") as info:
        write_video(path, frames(12), fps=10.0, encoder="thread")
    assert info.value.errno == errno.ENOSPC
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("encoder", ["thread", "process"])
def test_a_real_full_disk(tiny_disk, encoder: str):
    disk = tiny_disk(192)
    path = disk / "preview.mp4"
    with pytest.raises(VideoError) as info:
        write_video(path, noise(40), fps=30.0, encoder=encoder)
    assert info.value.errno == errno.ENOSPC, str(info.value)
    assert "disk is full" in str(info.value) and "preview.mp4" in str(info.value)
    assert leftovers(disk) == []
    assert my_segments() == []
    small = disk / "small.mp4"  # the disk works again once the failed file is gone
    assert write_video(small, frames(10), fps=10.0, encoder=encoder) == 10


@needs_dev_shm
def test_killed_encoder_process(tmp_path: Path):
    path = tmp_path / "killed.mp4"
    with (pytest.raises(VideoError, match="killed.mp4: encoding failed: the encoder process ended"),
          VideoWriter(path, 30.0, (64, 48), encoder="process") as w):
        for i, f in enumerate(frames(50)):
            if i == 10:
                w._proc._proc.send_signal(signal.SIGKILL)
                w._proc._proc.wait()
            w.write(f)
    assert leftovers(tmp_path) == [] and my_segments() == []


@needs_dev_shm
def test_shared_memory_released_on_every_path(tmp_path: Path):
    with VideoWriter(tmp_path / "ok.mp4", 30.0, (64, 48), encoder="process") as w:
        assert len(my_segments()) == w.n_buffers == 8
        w.write(frames(1)[0])
    assert my_segments() == []
    with (pytest.raises(KeyError),  # the caller's own error in the middle of a video
          VideoWriter(tmp_path / "raise.mp4", 30.0, (64, 48), encoder="process") as w):
        w.write(frames(1)[0])
        raise KeyError("boom")
    assert my_segments() == [] and leftovers(tmp_path) == ["ok.mp4"]
    bufs = FrameBuffers(2, 8, 8)
    assert len(my_segments()) == 2
    del bufs  # collected without release(): the finaliser unlinks
    assert my_segments() == []


@needs_dev_shm
def test_stale_segments_of_dead_runs_are_removed():
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], check=True,
                          capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    alive_pid = os.getppid()
    made = []
    for pid in (dead_pid, alive_pid):
        s = shared_memory.SharedMemory(name=f"{SEGMENT_PREFIX}{pid}-0badf00d-0", create=True, size=16)
        s.close()
        made.append(s)
    other = shared_memory.SharedMemory(name="someone-elses-segment-0", create=True, size=16)
    try:
        removed = remove_stale_segments()
        assert f"{SEGMENT_PREFIX}{dead_pid}-0badf00d-0" in removed
        names = {p.name for p in SHM.iterdir()}
        assert f"{SEGMENT_PREFIX}{dead_pid}-0badf00d-0" not in names
        assert f"{SEGMENT_PREFIX}{alive_pid}-0badf00d-0" in names and "someone-elses-segment-0" in names
    finally:
        for s in (*made, other):
            try:
                s.unlink()
            except FileNotFoundError:
                pass
        other.close()


def test_unwritable_outputs(tmp_path: Path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(VideoError, match="a part of the path is a file"):
        write_video(tmp_path / "afile" / "v.mp4", frames(3), fps=10.0, encoder="thread")
    (tmp_path / "adir.mp4").mkdir()
    with pytest.raises(VideoError, match="adir.mp4: could not write the video: a directory"):
        write_video(tmp_path / "adir.mp4", frames(3), fps=10.0, encoder="thread")
    assert leftovers(tmp_path) == ["adir.mp4", "afile"]
