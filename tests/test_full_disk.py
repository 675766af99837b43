"""Every command that writes, on a real full disk (a small tmpfs, ``tiny_disk``), and the batch runner
with one clip's folder on such a disk: exit 2 or a failed clip with a clear reason, nothing unfinished
left in place, the other clips complete.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path

import pytest

from mocap.atomic import TEMP_PREFIX
from mocap.io import save
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
from render.frame_buffers import SHM_DIR, segment_owner
from retarget.cli import main

pytestmark = pytest.mark.slow

FILLER = "filler"


def fill(disk: Path) -> None:
    """Fill ``disk`` to the last byte (tmpfs: ENOSPC from then on)."""
    with open(disk / FILLER, "ab", buffering=0) as fh:  # unbuffered: nothing left to flush at close
        try:
            while True:
                fh.write(b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC


def files(disk: Path) -> list[str]:
    return sorted(str(p.relative_to(disk)) for p in disk.rglob("*") if p.name != FILLER)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("inputs")
    traj, truth = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=0.5, rate=60.0),
                                         artifacts=ArtifactSpec(noise_mm=0.5)), rng=3)
    save(traj, d / "walk.c3d")
    save(truth.motion_of_subject(), d / "walk.bvh")
    return {"c3d": d / "walk.c3d", "bvh": d / "walk.bvh"}


COMMANDS = {
    "convert": lambda i, o: ["convert", i["c3d"], o / "walk.trc"],
    "synth": lambda i, o: ["synth", o / "s.c3d", "--seconds", "0.5", "--truth", o / "s.npz"],
    "calibrate": lambda i, o: ["calibrate", i["c3d"], "-o", o / "subject.json", "--frames", "10", "--quiet"],
    "fit": lambda i, o: ["fit", i["c3d"], "-o", o / "walk.bvh", "--report", o / "r.json", "-q"],
    "transfer": lambda i, o: ["transfer", i["bvh"], "--target", "game", "-o", o / "g.bvh"],
    "keys": lambda i, o: ["keys", i["bvh"], "-o", o / "k.glb"],
    "render-mp4": lambda i, o: ["render", i["bvh"], "-o", o / "v.mp4", "--size", "320x180", "--quiet"],
    "render-webm": lambda i, o: ["render", i["bvh"], "-o", o / "v.webm", "--size", "320x180", "--quiet"],
    "render-png": lambda i, o: ["render", i["bvh"], "-o", o / "v.png", "--size", "320x180", "--quiet"],
    "demo": lambda i, o: ["demo", "-o", o / "demo", "--seconds", "1", "--size", "160x90", "--quiet"],
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_writing_command_on_a_full_disk(name, inputs, tiny_disk, capsys, tmp_path):
    disk = tiny_disk(128)
    fill(disk)
    argv = [str(a) for a in COMMANDS[name](inputs, disk)]
    code = main(argv)
    err = capsys.readouterr().err
    (tmp_path / "message.txt").write_text(err)  # the figure reported: exit code and message
    assert code == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"retarget {argv[0]}: error: "), err
    assert "the disk is full" in last and "Traceback" not in err, err
    assert files(disk) in ([], ["demo"]), files(disk)  # no output, no temporary file (demo: its folder)


def _clips(folder: Path, n: int) -> None:
    folder.mkdir()
    for i in range(n):
        traj, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=1.0, rate=60.0),
                                         artifacts=ArtifactSpec(noise_mm=1.0)), rng=200 + i)
        save(traj, folder / f"clip{i:02d}.c3d")


def _stale_segments() -> list[str]:
    out = []
    for name in os.listdir(SHM_DIR) if SHM_DIR.is_dir() else []:
        pid = segment_owner(name)
        if pid is not None and subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode:
            out.append(name)
    return out


def test_batch_with_previews_one_clip_on_a_full_disk(tmp_path, tiny_disk, capsys):
    """Clip 1's folder is a 400 KiB disk: its fit, transfer and keys fit, its video does not."""
    _clips(tmp_path / "in", 3)
    out = tmp_path / "out"
    out.mkdir()
    disk = tiny_disk(400)
    (out / "clip01").symlink_to(disk)
    code = main(["batch", str(tmp_path / "in"), "-o", str(out), "--jobs", "2", "--size", "640x360", "--quiet"])
    err = capsys.readouterr().err
    assert code == 1, err
    summary = json.loads((out / "summary.json").read_text())
    states = {c["name"]: c for c in summary["clips"]}
    assert [states[f"clip0{i}"]["state"] for i in range(3)] == ["done", "failed", "done"]
    reason = states["clip01"]["error"]
    assert reason.startswith("preview.mp4: could not write the video: the disk is full"), reason
    (tmp_path / "reason.txt").write_text(reason)
    assert "preview.mp4" not in files(disk) and not [f for f in files(disk) if f.startswith(TEMP_PREFIX)]
    assert json.loads((disk / "status.json").read_text())["state"] == "failed"
    for name in ("clip00", "clip02"):
        from render.video import read_video_info

        assert read_video_info(out / name / "preview.mp4").n_frames == 31
    assert _stale_segments() == []


def test_status_json_on_a_full_disk_fails_the_clip_and_is_recorded_later(tmp_path, tiny_disk, monkeypatch):
    """The disk fills just after clip 0's outputs (before its status.json) and has room again
    after clip 0 is reported: clip 0 fails, its status is written at the end, clip 1 completes."""
    import retarget.pipeline.batch as batch

    _clips(tmp_path / "in", 2)
    disk = tiny_disk(1024)
    jobs = batch.discover_clips([str(tmp_path / "in")], disk, target="humanoid_robot", steps=("fit",))
    real = batch.process_clip

    def then_fill(job):
        result = real(job)
        if job.name == "clip00":
            fill(disk)
        return result

    def free_again(status, done, total):
        (disk / FILLER).unlink(missing_ok=True)

    monkeypatch.setattr(batch, "process_clip", then_fill)
    summary = batch.run_batch(jobs, disk, n_workers=1, on_result=free_again)
    states = {c.name: c for c in summary.clips}
    assert states["clip00"].state == "failed" and states["clip01"].state == "done"
    assert "its status could not be recorded: cannot write" in states["clip00"].error
    assert "status.json: the disk is full" in states["clip00"].error
    recorded = json.loads((disk / "clip00" / "status.json").read_text())
    assert recorded["state"] == "failed" and "the disk is full" in recorded["error"]
    assert not batch.is_complete(jobs[0]) and batch.is_complete(jobs[1])
    assert summary.write_errors == [] and summary.exit_code == 1


def test_summary_on_a_full_disk_is_reported_not_raised(tmp_path, tiny_disk):
    import retarget.pipeline.batch as batch

    _clips(tmp_path / "in", 1)
    disk = tiny_disk(1024)
    jobs = batch.discover_clips([str(tmp_path / "in")], disk, target="humanoid_robot", steps=("fit",))
    summary = batch.run_batch(jobs, disk, n_workers=1, on_result=lambda *a: fill(disk))
    assert [c.state for c in summary.clips] == ["done"]
    assert summary.write_errors and "summary.json: the disk is full" in summary.write_errors[0]
    assert summary.exit_code == 1
    assert not [f for f in files(disk) if Path(f).name.startswith(TEMP_PREFIX)]
