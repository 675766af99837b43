"""The batch runner: many clips through the pipeline, resumable, one bad clip never stops the rest.

Each clip gets its own folder under the output directory holding the outputs of every step and a
``status.json`` written *last*, atomically. A clip counts as complete only when its ``status.json``
says ``done`` (or ``suspect``: complete, with figures over their thresholds) with the same input hash
and every output it lists exists, so a batch killed at any moment (even with SIGKILL) resumes where
it was: finished clips are skipped, the rest are redone, and leftover temporary files (``.tmp-*``)
are removed first. Statuses and the summary files: :mod:`retarget.pipeline.batch_summary`.

A write that fails (a full disk: ``ENOSPC``, a directory in the way) fails that clip with the reason in
words and the batch goes on; a ``status.json`` that could not be written is written again by the
parent once the others are done (if the disk allows by then: otherwise the clip simply has no status
and the next run redoes it). A full disk under ``summary.json`` is reported, not raised, after every
clip has run. Shared-memory frame buffers of a killed earlier run are removed first.

Execution: a local process pool by default, or an existing Dask distributed cluster
(``scheduler="tcp://host:8786"``). Both run the same :func:`run_clip`, so their outputs are identical.
"""

from __future__ import annotations

import glob
import hashlib
import json
import multiprocessing
import os
import time
import tomllib
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from threadpoolctl import threadpool_limits

from mocap.atomic import TEMP_PREFIX, atomic_write_text, write_failure_text
from mocap.errors import FormatError, MocapError, SpecificationError
from render.frame_buffers import remove_stale_segments
from retarget.pipeline.batch_summary import BatchSummary, ClipStatus, write_summary
from retarget.pipeline.malloc_thresholds import reuse_large_blocks
from retarget.pipeline.stages import process_clip

__all__ = [
    "STEPS",
    "BatchSummary",
    "ClipJob",
    "ClipStatus",
    "clip_hash",
    "discover_clips",
    "is_complete",
    "run_batch",
    "run_clip",
]

STEPS = ("fit", "transfer", "keys", "render")
CAPTURE_SUFFIXES = (".c3d", ".trc")
#: Bumped when the pipeline changes what it writes, so that a re-run redoes older outputs.
PIPELINE_VERSION = "1"


@dataclass(frozen=True)
class ClipJob:
    """One clip to process: its input capture and the options that decide its outputs."""

    name: str
    capture: str
    out_dir: str
    target: str = "game"
    subject: str | None = None
    steps: tuple[str, ...] = STEPS
    options: tuple[tuple[str, object], ...] = ()  # sorted (key, value) pairs, hashable

    def option(self, key: str, default=None):
        return dict(self.options).get(key, default)


# --- finding clips ----------------------------------------------------------------------------
def _clip_name(path: Path, taken: set[str]) -> str:
    base = path.stem
    name, k = base, 2
    while name in taken:
        name, k = f"{base}_{k}", k + 1
    taken.add(name)
    return name


def discover_clips(inputs: Sequence[str], out_dir: str | Path, *, target: str = "game",
                   subject: str | None = None, steps: Sequence[str] = STEPS,
                   options: dict | None = None) -> list[ClipJob]:
    """Expand files, folders, globs and TOML manifests into clip jobs (sorted, stable names).

    A manifest (``.toml``) has ``[[clip]]`` tables with ``capture`` and optional ``name``, ``subject``,
    ``target`` and any option; relative paths are relative to the manifest.

    Every path in a job is absolute (the output folder, and a subject or target given as a file): a
    job runs in another process, on a Dask worker perhaps started in another directory.
    """
    out_dir = Path(out_dir).resolve()
    subject, target = _absolute_if_file(subject), _absolute_if_file(target) or target
    unknown = [s for s in steps if s not in STEPS]
    if unknown:
        raise SpecificationError(f"unknown step(s) {', '.join(unknown)}; steps: {', '.join(STEPS)}")
    opts = dict(options or {})
    jobs: list[ClipJob] = []
    taken: set[str] = set()
    files: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.suffix.lower() == ".toml" and p.is_file():
            jobs.extend(_manifest_jobs(p, out_dir, target, subject, steps, opts, taken))
        elif p.is_dir():
            files.extend(sorted(q for q in p.rglob("*") if q.suffix.lower() in CAPTURE_SUFFIXES))
        elif p.exists():
            files.append(p)
        else:
            matches = sorted(Path(m) for m in glob.glob(item, recursive=True))
            if not matches:
                raise SpecificationError(f"no capture matches {item!r}")
            files.extend(m for m in matches if m.suffix.lower() in CAPTURE_SUFFIXES)
    for f in files:
        name = _clip_name(f, taken)
        jobs.append(ClipJob(name, str(f.resolve()), str(out_dir / name), target, subject, tuple(steps),
                            tuple(sorted(opts.items()))))
    if not jobs:
        raise SpecificationError("no C3D/TRC captures found in the inputs")
    return jobs


def _absolute_if_file(value: str | None, base: Path = Path()) -> str | None:
    """``value`` as an absolute path if it names a file (relative to ``base``), else as it is (a
    built-in rig's name, or None)."""
    if value is None or not (base / value).is_file():
        return value
    return str((base / value).resolve())


def _manifest_jobs(path: Path, out_dir: Path, target, subject, steps, opts, taken) -> list[ClipJob]:

    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise FormatError(path, None, f"cannot read manifest: {exc}") from None
    jobs = []
    for i, clip in enumerate(data.get("clip", [])):
        if "capture" not in clip:
            raise FormatError(path, f"[[clip]] #{i + 1}", "missing 'capture'")
        cap = (path.parent / clip["capture"]).resolve()
        name = clip.get("name") or _clip_name(cap, taken)
        taken.add(name)
        subj = _absolute_if_file(clip["subject"], path.parent) if "subject" in clip else subject
        tgt = (_absolute_if_file(clip["target"], path.parent) or clip["target"]) if "target" in clip else target
        extra = {k: v for k, v in clip.items() if k not in ("capture", "name", "subject", "target")}
        jobs.append(ClipJob(name, str(cap), str(out_dir / name), tgt, subj,
                            tuple(clip.get("steps", steps)), tuple(sorted({**opts, **extra}.items()))))
    return jobs


# --- completeness and hashing ---------------------------------------------------------------------
def _file_digest(path: str | None, h) -> None:
    if path is None:
        h.update(b"<none>")
        return
    p = Path(path)
    if p.is_file():
        with p.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    else:
        h.update(str(path).encode())  # a built-in rig name


def clip_hash(job: ClipJob) -> str:
    """Content hash of everything that decides a clip's outputs (inputs' bytes, target, steps, options)."""
    h = hashlib.sha256()
    h.update(PIPELINE_VERSION.encode())
    _file_digest(job.capture, h)
    _file_digest(job.subject, h)
    _file_digest(job.target, h)
    h.update(json.dumps([list(job.steps), list(job.options)], default=str).encode())
    return h.hexdigest()[:20]


def _status_path(job: ClipJob) -> Path:
    return Path(job.out_dir) / "status.json"


def is_complete(job: ClipJob, digest: str | None = None) -> bool:
    """True when the clip's status says done for the same inputs and every listed output exists."""
    p = _status_path(job)
    try:
        st = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return False
    if st.get("state") not in ("done", "suspect") or st.get("input_hash") != (digest or clip_hash(job)):
        return False
    return all((Path(job.out_dir) / rel).is_file() for rel in st.get("outputs", {}).values())


def _remove_leftovers(out_dir: Path) -> int:
    n = 0
    if out_dir.exists():
        for p in out_dir.rglob(f"{TEMP_PREFIX}*"):
            p.unlink(missing_ok=True)
            n += 1
    return n


# --- running ---------------------------------------------------------------------------------------
def run_clip(job: ClipJob) -> ClipStatus:
    """Process one clip; never raises. Writes ``status.json`` last (done or failed); if even that
    fails, the returned status says so (``recorded`` False) and the clip counts as failed.

    A clip runs on one core with one BLAS thread: a batch gets its parallelism from clips, and
    OpenBLAS's extra threads gave a clip no speed (0.91 s a clip either way) while spinning for
    ~20 % more CPU, taken from the other workers. glibc's malloc keeps large freed blocks for reuse
    (:mod:`retarget.pipeline.malloc_thresholds`; Dask's nanny starts its workers with thresholds
    that hand every one back to the kernel).
    """
    reuse_large_blocks()
    with threadpool_limits(limits=1, user_api="blas"):
        return _run_clip(job)


def _run_clip(job: ClipJob) -> ClipStatus:
    t0 = time.perf_counter()
    digest = clip_hash(job)
    out = Path(job.out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        outputs, metrics = process_clip(job)
        state = "suspect" if metrics.get("suspect") else "done"
        status = ClipStatus(job.name, state, time.perf_counter() - t0, None, outputs, metrics, digest)
    except MocapError as exc:
        status = ClipStatus(job.name, "failed", time.perf_counter() - t0, str(exc), {}, {}, digest)
    except OSError as exc:  # writing an output: a full disk, a directory in the way, no permission
        status = ClipStatus(job.name, "failed", time.perf_counter() - t0, write_failure_text(exc), {}, {}, digest)
    except Exception as exc:  # noqa: BLE001 - a bug must not stop the batch either; its traceback is kept
        tb = traceback.format_exc(limit=8)
        status = ClipStatus(job.name, "failed", time.perf_counter() - t0,
                            f"internal error: {type(exc).__name__}: {exc}", {}, {"traceback": tb}, digest)
    return record_status(job, status)


def record_status(job: ClipJob, status: ClipStatus) -> ClipStatus:
    """Write ``status`` as the clip's ``status.json``; if that fails, a *failed*, unrecorded status
    naming the reason (a clip whose completion is not on disk is not complete)."""
    try:
        _write_status(job, status)
        return status if status.recorded else replace(status, recorded=True)
    except OSError as exc:
        reason = f"its status could not be recorded: {write_failure_text(exc)}"
        error = reason if status.error is None else f"{status.error}; {reason}"
        return ClipStatus(job.name, "failed", status.seconds, error, {}, status.metrics, status.input_hash,
                          recorded=False)


def _write_status(job: ClipJob, status: ClipStatus) -> None:
    data = asdict(status)
    data.pop("recorded")
    atomic_write_text(_status_path(job), json.dumps(data, indent=1, default=float))


def _pool_result(fut: Future, job: ClipJob) -> ClipStatus:
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - a worker that died (killed, out of memory): that clip fails
        return record_status(job, ClipStatus(job.name, "failed", 0.0,
                                             f"its worker process died: {type(exc).__name__}: {exc}",
                                             input_hash=clip_hash(job)))


def _map_local(jobs: list[ClipJob], n_workers: int) -> Iterable[ClipStatus]:
    """Run ``jobs`` on ``n_workers``: this process is one of them, the others are spawned processes.

    This process has the pipeline imported and its kernels loaded already, so it starts on the first
    clip at once while the spawned workers start up (~2 s each before their first clip: Python,
    imports, first-call set-up; a fifth of a 16-clip batch on 2 cores). The spawned workers are kept
    one clip ahead (each has a clip running and one queued), and this process takes the next clip
    whenever it is free, at the end one still queued for a spawned worker. (A clip that crashes the
    process outright, a native library's segfault, takes the batch down with it when it runs here;
    the re-run resumes. A Python error never does: :func:`run_clip` catches it.)
    """
    pending = deque(jobs)
    if n_workers <= 1 or len(pending) <= 1:
        while pending:
            yield run_clip(pending.popleft())
        return
    # 'spawn' keeps workers free of the parent's threads and GL/CasADi state
    ctx = multiprocessing.get_context("spawn")
    spawned = n_workers - 1
    with ProcessPoolExecutor(max_workers=spawned, mp_context=ctx) as pool:
        futures: dict[Future, ClipJob] = {}

        def top_up() -> None:
            while pending and len(futures) < 2 * spawned:
                job = pending.popleft()
                futures[pool.submit(run_clip, job)] = job

        top_up()
        while pending or futures:
            for fut in [f for f in futures if f.done()]:
                yield _pool_result(fut, futures.pop(fut))
            top_up()
            if pending:
                yield run_clip(pending.popleft())
                continue
            queued = next((f for f in futures if f.cancel()), None)  # not started yet: run it here
            if queued is not None:
                yield run_clip(futures.pop(queued))
            elif futures:
                finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in finished:
                    yield _pool_result(fut, futures.pop(fut))


def _map_dask(jobs: list[ClipJob], address: str) -> Iterable[ClipStatus]:
    # distributed is imported on use: it costs a second of start-up and only --scheduler needs it
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise SpecificationError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    try:
        # pure=False: a clip is an action with side effects (files), never deduplicated by Dask
        futures = client.map(run_clip, jobs, pure=False)
        for fut in dask_completed(futures):
            yield fut.result()
    finally:
        client.close()


def run_batch(jobs: Sequence[ClipJob], out_dir: str | Path, *, n_workers: int | None = None,
              scheduler: str | None = None, force: bool = False,
              on_result: Callable[[ClipStatus, int, int], None] | None = None) -> BatchSummary:
    """Run every job not already complete; write ``summary.json``, ``summary.csv`` and ``index.html``."""
    t0 = time.perf_counter()
    if n_workers is not None and n_workers < 1:
        raise SpecificationError(f"n_workers must be at least 1, got {n_workers}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(out_dir)
    remove_stale_segments()  # frame buffers of a killed earlier run (its video encoders' shared memory)
    results: dict[str, ClipStatus] = {}
    todo: list[ClipJob] = []
    for job in jobs:
        digest = clip_hash(job)
        if not force and is_complete(job, digest):
            st = json.loads(_status_path(job).read_text())
            results[job.name] = ClipStatus(job.name, "skipped", st.get("seconds", 0.0), None,
                                           st.get("outputs", {}), st.get("metrics", {}), digest)
        else:
            todo.append(job)
    done = len(results)
    for job in jobs:
        if job.name in results and on_result:
            on_result(results[job.name], done, len(jobs))
    n_workers = n_workers or os.cpu_count() or 1
    stream = _map_dask(todo, scheduler) if scheduler else _map_local(todo, min(n_workers, max(1, len(todo))))
    for status in stream:
        results[status.name] = status
        done += 1
        if on_result:
            on_result(status, done, len(jobs))
    by_name = {j.name: j for j in jobs}
    for name, status in results.items():
        if not status.recorded:  # the disk may have room again now that the other clips are done
            results[name] = record_status(by_name[name], status)
    ordered = [results[j.name] for j in jobs]
    summary = BatchSummary(ordered, time.perf_counter() - t0)
    try:
        write_summary(summary, out_dir)
    except OSError as exc:
        summary.write_errors.append(write_failure_text(exc))
    return summary
