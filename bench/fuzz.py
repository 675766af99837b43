"""Fuzz every reader: mutated real and written files, each read in a worker with a time and memory limit.

For each format (C3D, BVH, TRC, MOT, glTF, GLB) ``--count`` inputs are drawn, each one mutation
(:data:`mocap.io.fuzzing.MUTATION_KINDS`) of a seed: small real files copied in ``tests/data`` and files
this project writes (:func:`mocap.io.fuzzing.written_samples`). Input ``i`` of a format depends only
on ``(--seed, format, i)``, so ``--replay glb:123`` reproduces it. Each input is written to a file in a
worker's folder (beside it: the external buffer of a seed, and hostile names a buffer ``uri`` may
point at — a symlink to ``/dev/zero``, one out of the folder, a FIFO, a directory) and read with
:func:`mocap.io.load`. A worker runs with ``RLIMIT_AS`` = its size after start-up + ``--memory-mib``
and is killed when one input takes longer than ``--timeout`` seconds.

Outcomes: ``loaded``; ``FormatError`` whose message names the file and a place
(:func:`mocap.io.fuzzing.names_place`); failures: ``unplaced`` (a FormatError without a place),
``exception`` (anything else), ``memory`` (MemoryError: the reader asked for more than the limit),
``hang`` (over the timeout), ``crash`` (the worker died). Prints a table per format, the distinct
failures, and as the last line JSON. Exit status 1 if anything failed.

Usage: python bench/fuzz.py [--count 10000] [--formats c3d,bvh,trc,mot,gltf,glb] [--jobs 2]
                            [--timeout 5] [--memory-mib 1024] [--seed 0] [--save DIR] [--replay FMT:I]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one thread per worker: no extra cores, no thread arenas
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import multiprocessing as mp
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
import warnings
from collections import Counter, defaultdict
from multiprocessing.connection import wait
from pathlib import Path

import numpy as np

from mocap.errors import FormatError, MocapWarning
from mocap.io import fuzzing, load

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
REAL_SEEDS = {
    "c3d": ["real/c3d/c3dorg_sample01_Eb015pi.c3d", "real/c3d/c3dorg_sample00_Codamotion_gaitwands_19970212.c3d"],
    "bvh": ["real/bvh/bvhpython_test_freebvh_mixamorig.bvh", "real/bvh/bvhpython_test_mocapbank.bvh"],
    "trc": ["real/trc/opensim_std_walking5_markers.trc", "real/trc/opensim_dataWithBlanksForMissingMarkers.trc"],
    "mot": ["opensim/subject01_walk1_ik_reference.mot"],
    "gltf": [],  # no third-party glTF in tests/data: the written ones below
    "glb": [],
}
FORMATS = tuple(REAL_SEEDS)
OUTCOMES = ("loaded", "format_error", "unplaced", "exception", "memory", "hang", "crash")
FAILURES = OUTCOMES[2:]


def seeds() -> dict[str, list[tuple[str, bytes]]]:
    """Per format, the (name, bytes) seeds: real files, then files this project writes."""
    out = {f: [(Path(r).name, (DATA / r).read_bytes()) for r in rels] for f, rels in REAL_SEEDS.items()}
    for name, data in fuzzing.written_samples().items():
        ext = name.rsplit(".", 1)[1]
        if ext in out:
            out[ext].append((name, data))
    return out


def draw(seed_files: dict, fmt: str, index: int, seed: int) -> tuple[str, str, bytes]:
    """Input ``index`` of ``fmt``: (seed name, mutation kind, bytes)."""
    files = seed_files[fmt]
    name, data = files[index % len(files)]
    rng = np.random.default_rng([seed, FORMATS.index(fmt), index])
    kind, mutated = fuzzing.mutate(data, rng, f".{fmt}")
    return name, kind, mutated


def plant(folder: Path, written: dict[str, bytes]) -> None:
    """The files a mutated ``uri`` may name: external buffers, and hostile entries."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in written.items():
        if name.endswith(".bin"):
            (folder / name).write_bytes(data)
    (folder / "zero.bin").symlink_to("/dev/zero")
    (folder / "escape.bin").symlink_to(Path("..") / "outside.bin")
    (folder.parent / "outside.bin").write_bytes(b"\0" * 4096)
    os.mkfifo(folder / "fifo.bin")
    (folder / "dir.bin").mkdir()


def _where(exc: BaseException) -> str:
    """The innermost frame of the project's code in the traceback: ``mocap/io/x.py:123``."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "/mocap/" in f.filename or "/retarget/" in f.filename]
    frames = frames or list(traceback.extract_tb(exc.__traceback__))
    if not frames:
        return "?"
    return f"{'/'.join(Path(frames[-1].filename).parts[-3:])}:{frames[-1].lineno}"


def _classify(exc: BaseException, name: str) -> tuple[str, str]:
    if isinstance(exc, MemoryError) or isinstance(exc.__context__, MemoryError):
        return "memory", f"{type(exc).__name__} at {_where(exc)}"
    if isinstance(exc, FormatError):
        return ("format_error", "") if fuzzing.names_place(exc, name) else ("unplaced", str(exc)[:160])
    return "exception", f"{type(exc).__name__} at {_where(exc)}: {str(exc)[:120]}"


def worker(conn, seed_files: dict, folder: Path, memory: int, seed: int) -> None:
    """Read inputs named by ``(fmt, index)`` from ``conn`` until ``None``; answer one result each."""
    with open("/proc/self/statm") as f:
        size = int(f.read().split()[0]) * resource.getpagesize()
    resource.setrlimit(resource.RLIMIT_AS, (size + memory, size + memory))
    warnings.simplefilter("error")  # as in the test suite: a RuntimeWarning from a reader is a failure
    # but the project's own warnings (counts that disagree, data against the stated up axis) are outcomes
    warnings.simplefilter("ignore", MocapWarning)
    while (task := conn.recv()) is not None:
        fmt, index = task
        name, kind, data = draw(seed_files, fmt, index, seed)
        path = folder / f"input.{fmt}"
        path.write_bytes(data)
        t0 = time.perf_counter()
        try:
            load(path)
            outcome, detail = "loaded", ""
        except BaseException as exc:  # noqa: BLE001 - classifying every escape is the point
            outcome, detail = _classify(exc, path.name)
        conn.send((fmt, index, name, kind, outcome, detail, time.perf_counter() - t0))


class Pool:
    """``jobs`` forked workers, each replaced when it hangs or dies."""

    def __init__(self, jobs: int, seed_files: dict, root: Path, written: dict, memory: int, seed: int):
        self.args = (seed_files, memory, seed)
        self.root, self.written = root, written
        self.slots: list[list] = [self._start(k) for k in range(jobs)]  # [process, conn, task, deadline]

    def _start(self, k: int) -> list:
        folder = self.root / f"w{k}-{time.monotonic_ns()}" / "in"
        plant(folder, self.written)
        parent, child = mp.get_context("fork").Pipe()
        seed_files, memory, seed = self.args
        proc = mp.get_context("fork").Process(target=worker, args=(child, seed_files, folder, memory, seed), daemon=True)
        proc.start()
        child.close()
        return [proc, parent, None, 0.0]

    def _restart(self, k: int) -> None:
        proc = self.slots[k][0]
        proc.kill()
        proc.join()
        self.slots[k] = self._start(k)

    def run(self, tasks: list, timeout: float, report) -> None:
        pending = list(reversed(tasks))
        while pending or any(s[2] is not None for s in self.slots):
            for k, s in enumerate(self.slots):  # noqa: B007 - k names the slot below
                if s[2] is None and pending:
                    s[2] = pending.pop()
                    s[3] = time.monotonic() + timeout
                    s[1].send(s[2])
            busy = [s for s in self.slots if s[2] is not None]
            ready = wait([s[1] for s in busy], timeout=max(0.0, min(s[3] for s in busy) - time.monotonic()))
            for k, s in enumerate(self.slots):
                if s[2] is None:
                    continue
                if s[1] in ready:
                    try:
                        report(s[1].recv())
                        s[2] = None
                        continue
                    except (EOFError, OSError):
                        report((*s[2], "?", "?", "crash", f"worker exit code {s[0].exitcode}", 0.0))
                elif time.monotonic() < s[3]:
                    continue
                else:
                    report((*s[2], "?", "?", "hang", f"over {timeout:g} s", timeout))
                s[2] = None
                self._restart(k)

    def close(self) -> None:
        for s in self.slots:
            try:
                s[1].send(None)
            except OSError:
                pass
            s[0].join(timeout=5)
            if s[0].is_alive():
                s[0].kill()


def table(stats: dict) -> str:
    head = f"{'format':7} {'inputs':>7} {'loaded':>7} {'FormatErr':>9} " + " ".join(f"{o:>9}" for o in FAILURES)
    head += f" {'ms/input':>8} {'slowest ms':>10}"
    rows = [head, "-" * len(head)]
    for fmt, st in stats.items():
        c = st["outcomes"]
        rows.append(f"{fmt:7} {st['inputs']:7d} {c['loaded']:7d} {c['format_error']:9d} "
                    + " ".join(f"{c[o]:9d}" for o in FAILURES)
                    + f" {st['mean_ms']:8.1f} {st['slowest_ms']:10.0f}")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=10_000, help="inputs per format")
    ap.add_argument("--formats", default=",".join(FORMATS))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds per input")
    ap.add_argument("--memory-mib", type=int, default=1024, help="address space a worker may add")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--save", type=Path, help="write failing inputs here")
    ap.add_argument("--replay", help="FMT:INDEX: read one input in this process and show the outcome")
    args = ap.parse_args(argv)
    formats = [f.strip() for f in args.formats.split(",") if f.strip()]
    unknown = set(formats) - set(FORMATS)
    if unknown or args.count < 1 or not 1 <= args.jobs <= 2 or not args.timeout > 0:
        ap.error(f"formats from {', '.join(FORMATS)}; --count >= 1; --jobs 1 or 2; --timeout > 0")
    seed_files = seeds()
    written = fuzzing.written_samples()
    if args.replay:
        fmt, index = args.replay.split(":")
        name, kind, data = draw(seed_files, fmt, int(index), args.seed)
        with tempfile.TemporaryDirectory() as tmp:
            plant(Path(tmp) / "in", written)
            path = Path(tmp) / "in" / f"input.{fmt}"
            path.write_bytes(data)
            print(f"{fmt}:{index} = {kind} of {name} ({len(data)} bytes)")
            load(path)
            print("loaded")
        return 0
    stats: dict = {f: {"inputs": 0, "outcomes": Counter(), "kinds": defaultdict(Counter), "seconds": [],
                       "failures": Counter()} for f in formats}
    saved: list = []

    def report(result) -> None:
        fmt, index, name, kind, outcome, detail, seconds = result
        st = stats[fmt]
        st["inputs"] += 1
        st["outcomes"][outcome] += 1
        st["seconds"].append(seconds)
        if name == "?":  # the worker died: draw again here to name the input
            name, kind, _ = draw(seed_files, fmt, index, args.seed)
        st["kinds"][kind][outcome] += 1
        if outcome in FAILURES:
            st["failures"][(outcome, detail)] += 1
            saved.append((fmt, index, kind, name, outcome, detail))

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # a killed run still stops its workers and cleans up
    root = Path(tempfile.mkdtemp(prefix="fuzz-"))
    start = time.perf_counter()
    try:
        pool = Pool(args.jobs, seed_files, root, written, args.memory_mib * 2**20, args.seed)
        try:
            for fmt in formats:
                t0 = time.perf_counter()
                pool.run([(fmt, i) for i in range(args.count)], args.timeout, report)
                print(f"{fmt}: {args.count} inputs in {time.perf_counter() - t0:.0f} s", flush=True)
        finally:
            pool.close()
    finally:
        shutil.rmtree(root, ignore_errors=True)
    for st in stats.values():
        secs = np.array(st["seconds"]) * 1e3
        st["mean_ms"] = float(secs.mean()) if secs.size else 0.0
        st["slowest_ms"] = float(secs.max()) if secs.size else 0.0
    print(table(stats))
    for fmt, st in stats.items():
        for (outcome, detail), n in st["failures"].most_common(20):
            print(f"  {fmt} {outcome} x{n}: {detail}")
    if args.save and saved:
        args.save.mkdir(parents=True, exist_ok=True)
        for fmt, index, _kind, _name, outcome, _detail in saved[:200]:
            _, _, data = draw(seed_files, fmt, index, args.seed)
            (args.save / f"{fmt}_{index}_{outcome}.{fmt}").write_bytes(data)
    summary = {
        "seconds": round(time.perf_counter() - start, 1), "seed": args.seed, "timeout_s": args.timeout,
        "memory_limit_mib": args.memory_mib, "jobs": args.jobs,
        "mutation_kinds": list(fuzzing.MUTATION_KINDS),
        "seeds": {f: [n for n, _ in seed_files[f]] for f in formats},
        "formats": {f: {"inputs": st["inputs"], **{o: st["outcomes"][o] for o in OUTCOMES},
                        "mean_ms": round(st["mean_ms"], 2), "slowest_ms": round(st["slowest_ms"], 1),
                        "kinds": {k: dict(v) for k, v in sorted(st["kinds"].items())}}
                    for f, st in stats.items()},
    }
    summary["failures"] = sum(summary["formats"][f][o] for f in formats for o in FAILURES)
    print(json.dumps(summary))
    return 1 if summary["failures"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
