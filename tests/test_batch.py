"""The batch runner: failing clips recorded, outputs atomic, re-runs resume, Dask gives the same outputs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mocap.io import load, save
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
from retarget.cli import main
from retarget.pipeline.batch import clip_hash, discover_clips, is_complete, run_batch

pytestmark = pytest.mark.slow

STEPS = ("fit", "transfer", "keys")


def make_clips(folder: Path, n: int, *, seconds: float = 1.0, broken: bool = False) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        traj, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=seconds, rate=60.0),
                                         artifacts=ArtifactSpec(noise_mm=1.0)), rng=100 + i)
        p = folder / f"clip{i:02d}.c3d"
        save(traj, p)
        paths.append(p)
    if broken:
        good = paths[0].read_bytes()
        (folder / "broken_truncated.c3d").write_bytes(good[: len(good) // 3])
        (folder / "broken_empty.trc").write_bytes(b"")
        traj = load(paths[1])
        from mocap.markers import Trajectories

        renamed = Trajectories(tuple(f"X{i}" for i in range(traj.n_markers)), traj.positions, traj.rate)
        save(renamed, folder / "broken_names.c3d")
    return paths


def test_twenty_clips_three_broken_seventeen_complete(tmp_path):
    make_clips(tmp_path / "in", 17, broken=True)
    out = tmp_path / "out"
    code = main(["batch", str(tmp_path / "in"), "--target", "humanoid_robot", "-o", str(out),
                 "--steps", ",".join(STEPS), "--jobs", "2", "--quiet"])
    assert code == 1  # some clips failed
    summary = json.loads((out / "summary.json").read_text())
    states = {c["name"]: c for c in summary["clips"]}
    assert summary["total"] == 20 and summary["done"] == 17 and summary["failed"] == 3
    assert "truncated" in states["broken_truncated"]["error"] or "block" in states["broken_truncated"]["error"]
    assert "marker" in states["broken_names"]["error"] and "missing" in states["broken_names"]["error"]
    assert states["broken_empty"]["error"]
    for name, c in states.items():
        if not name.startswith("broken"):
            assert c["state"] == "done"
            motion = load(out / name / "retargeted.bvh", units="cm")
            assert motion.n_frames == load(tmp_path / "in" / f"{name}.c3d").n_frames
    assert (out / "summary.csv").read_text().count("\n") == 21
    assert "<table>" in (out / "index.html").read_text()
    assert not list(out.rglob(".tmp-*"))


def test_kill_and_resume(tmp_path):
    make_clips(tmp_path / "in", 6, seconds=1.5)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "retarget", "batch", str(tmp_path / "in"), "--target", "humanoid_robot",
           "-o", str(out), "--steps", ",".join(STEPS), "--jobs", "1", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline:
        if len(list(out.glob("*/status.json"))) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/status.json")}
    assert 2 <= len(finished) < 6, "the kill should land halfway"
    subprocess.run(cmd, check=False, timeout=600)
    jobs = discover_clips([str(tmp_path / "in")], out, target="humanoid_robot", steps=STEPS,
                          options={"tolerance_mm": 10.0, "size": "640x360", "rig": "human", "markerset": None,
                                   "clean": False})
    assert all(is_complete(j, clip_hash(j)) for j in jobs)
    for name, mtime in finished.items():  # finished before the kill: not redone
        assert (out / name / "status.json").stat().st_mtime_ns == mtime
    assert not list(out.rglob(".tmp-*"))
    for j in jobs:
        load(Path(j.out_dir) / "retargeted.bvh", units="cm")  # every output valid


def test_dask_cluster_gives_the_same_outputs_as_the_process_pool(tmp_path):
    import distributed
    make_clips(tmp_path / "in", 3)
    jobs_local = discover_clips([str(tmp_path / "in")], tmp_path / "local", target="game", steps=STEPS)
    jobs_dask = discover_clips([str(tmp_path / "in")], tmp_path / "dask", target="game", steps=STEPS)
    local = run_batch(jobs_local, tmp_path / "local", n_workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_batch(jobs_dask, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert local.exit_code == remote.exit_code == 0
    for a, b in zip(jobs_local, jobs_dask):
        for name in ("fit.bvh", "retargeted.bvh", "keys.glb"):
            assert (Path(a.out_dir) / name).read_bytes() == (Path(b.out_dir) / name).read_bytes(), name


def test_manifest_and_unknown_step_errors(tmp_path):
    make_clips(tmp_path / "in", 1)
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[clip]]\ncapture = "in/clip00.c3d"\nname = "first"\ntarget = "humanoid_robot"\n')
    jobs = discover_clips([str(manifest)], tmp_path / "out")
    assert [j.name for j in jobs] == ["first"] and jobs[0].target == "humanoid_robot"
    assert main(["batch", str(manifest), "-o", str(tmp_path / "o"), "--steps", "fit,dance"]) == 2
    assert main(["batch", str(tmp_path / "nothing*.c3d"), "-o", str(tmp_path / "o")]) == 2


_FAULTS = """
import resource, sys
import numpy as np
from retarget.pipeline.malloc_thresholds import reuse_large_blocks

def faults():  # minor page faults of 50 fresh 1 MiB arrays, after one has been freed
    a = np.ones(1 << 17)
    del a
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(50):
        a = np.ones(1 << 17)
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0

before = faults()
if sys.argv[1] == "run_clip":  # a clip that fails at once (no such capture) still sets the thresholds
    from retarget.pipeline.batch import ClipJob, run_clip
    assert run_clip(ClipJob("x", sys.argv[2] + "/missing.c3d", sys.argv[2] + "/x")).state == "failed"
    applied = not reuse_large_blocks()  # already done by run_clip
else:
    applied = reuse_large_blocks()
print(before, applied, faults(), reuse_large_blocks())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc thresholds (Linux)")
@pytest.mark.parametrize("via", ["direct", "run_clip"])
def test_a_batch_worker_reuses_large_blocks_even_where_dask_fixed_the_malloc_thresholds(via, tmp_path):
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which also freezes glibc's mmap
    threshold at 128 KiB: every 1 MiB numpy array is then a fresh mmap, faulted in page by page (256
    faults each). After reuse_large_blocks (run_clip calls it) the freed block is reused: no faults;
    and once is enough."""
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root, MALLOC_TRIM_THRESHOLD_="65536")
    before, applied, after, again = subprocess.run([sys.executable, "-c", _FAULTS, via, str(tmp_path)], env=env,
                                                   capture_output=True, text=True, check=True).stdout.split()
    assert int(before) > 50 * 200 and applied == "True" and int(after) < 50 and again == "False"


def test_jobs_carry_absolute_paths_for_workers_started_elsewhere(tmp_path, monkeypatch):
    """A job runs in another process, on a Dask worker perhaps started in another directory: a
    relative output folder, subject or target file must not be resolved against the worker's
    directory (outputs landed in the worker's working directory, and a re-run redid every clip)."""
    make_clips(tmp_path / "in", 1)
    (tmp_path / "subject.json").write_text("{}")
    (tmp_path / "target.bvh").write_text("")
    monkeypatch.chdir(tmp_path)
    (job,) = discover_clips(["in"], "out", subject="subject.json", target="target.bvh", steps=("fit",))
    assert job.out_dir == str(tmp_path.resolve() / "out" / job.name)
    assert job.capture.startswith(str(tmp_path.resolve()))
    assert job.subject == str(tmp_path.resolve() / "subject.json")
    assert job.target == str(tmp_path.resolve() / "target.bvh")
    (job,) = discover_clips(["in"], "out", target="game", steps=("fit",))
    assert job.target == "game" and job.subject is None  # built-in rigs stay names
