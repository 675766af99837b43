"""Mutated files load or raise one FormatError naming the file and a place — nothing else.

Default suite: :data:`N_PER_FORMAT` mutations per format (C3D, BVH, TRC, MOT, glTF, GLB) of small files
the project writes (and the real MOT), each call under a :data:`MAX_SECONDS_PER_CALL` alarm. Slow suite:
every real file in tests/data, :data:`N_MUTATIONS` times. The mutation kinds are
:data:`mocap.io.fuzzing.MUTATION_KINDS` (bit flips, byte changes, truncation, insertion, chunk
duplication, deletion, digit changes, count inflation, extreme numbers, and for glTF/GLB structural
JSON mutations, buffer values and GLB chunk headers). ``bench/fuzz.py`` runs ten thousand per format
in worker processes with time and memory limits.
"""

from __future__ import annotations

import signal
import time
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatError
from mocap.io import CoordinateTable, parse_bytes
from mocap.io.fuzzing import MUTATION_KINDS, mutate, names_place
from mocap.markers import Trajectories
from mocap.motion import Motion

DATA = Path(__file__).parent / "data"
FILES = sorted(
    [str(p.relative_to(DATA)) for sub in ("real/c3d", "real/trc", "real/bvh") for p in (DATA / sub).iterdir()]
    + ["opensim/subject01_static.trc", "opensim/subject01_walk1_ik_reference.mot"]
)  # opensim/subject01_walk1.trc is byte-identical to real/trc/opensim_subject01_walk1.trc
N_MUTATIONS = 500
MAX_SECONDS_PER_CALL = 5.0
MAX_SECONDS_PER_FILE = 120.0  # ~15 s on a loaded 2-core machine for the largest file
KINDS = {".c3d": Trajectories, ".trc": Trajectories, ".bvh": Motion, ".mot": CoordinateTable, ".gltf": Motion,
         ".glb": Motion}
#: Mutations per format in the default suite (~1-10 ms each).
N_PER_FORMAT = {".c3d": 300, ".bvh": 300, ".trc": 300, ".mot": 300, ".gltf": 300, ".glb": 300}
REAL_SMALL = {".mot": ["opensim/subject01_walk1_ik_reference.mot"]}


def _alarm(signum, frame):
    raise TimeoutError(f"a reader call took over {MAX_SECONDS_PER_CALL} s")


def fuzz(data: bytes, ext: str, name: str, rng: np.random.Generator, n: int) -> tuple[Counter, float]:
    """``n`` mutations of ``data`` read back: outcome counts by kind, and the slowest call (s)."""
    outcome: Counter = Counter()
    slowest = 0.0
    previous = signal.signal(signal.SIGALRM, _alarm)
    try:
        for k in range(n):
            kind, mutated = mutate(data, rng, ext)
            t0 = time.perf_counter()
            signal.setitimer(signal.ITIMER_REAL, MAX_SECONDS_PER_CALL)
            try:
                obj = parse_bytes(mutated, ext, source=name)
            except FormatError as exc:
                assert names_place(exc, name), (k, kind, str(exc))
                outcome[f"{kind}:error"] += 1
            except Exception as exc:  # noqa: BLE001 - any other exception is the failure reported
                pytest.fail(f"{name}: mutation {k} ({kind}) raised {type(exc).__name__}: {exc}")
            else:
                assert isinstance(obj, KINDS[ext])
                outcome[f"{kind}:ok"] += 1
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
            slowest = max(slowest, time.perf_counter() - t0)
    finally:
        signal.signal(signal.SIGALRM, previous)
    return outcome, slowest


@pytest.mark.parametrize("ext", list(N_PER_FORMAT))
# a file read although its counts disagree, or whose data contradict its up axis, warns: a legitimate outcome
@pytest.mark.filterwarnings("ignore::mocap.errors.MocapWarning")
def test_every_reader_refuses_mutations_with_a_placed_format_error(ext, written_samples):
    seeds = [(n, d) for n, d in written_samples.items() if n.endswith(ext)]
    seeds += [(Path(r).name, (DATA / r).read_bytes()) for r in REAL_SMALL.get(ext, [])]
    rng = np.random.default_rng(zlib.crc32(ext.encode()))
    total: Counter = Counter()
    n = N_PER_FORMAT[ext]
    for i, (name, data) in enumerate(seeds):
        share = n // len(seeds) + (i < n % len(seeds))
        outcome, slowest = fuzz(data, ext, name, rng, share)
        assert slowest < MAX_SECONDS_PER_CALL
        total += outcome
    assert sum(total.values()) == n
    errors = sum(v for key, v in total.items() if key.endswith(":error"))
    assert errors > n // 5, dict(total)  # the mutations do reach the checks
    kinds = {key.split(":")[0] for key in total}
    expected = set(MUTATION_KINDS) if ext in (".gltf", ".glb") else set(list(MUTATION_KINDS)[:9])
    assert len(kinds) >= len(expected) - 2, sorted(expected - kinds)  # (a kind may fall back to another)


@pytest.mark.slow
@pytest.mark.parametrize("rel", FILES)
@pytest.mark.filterwarnings("ignore::mocap.errors.MocapWarning")  # see above
def test_mutations_raise_only_format_error(rel):
    path = DATA / rel
    ext = path.suffix.lower()
    data = path.read_bytes()
    rng = np.random.default_rng(zlib.crc32(rel.encode()))
    start = time.perf_counter()
    outcome, slowest = fuzz(data, ext, path.name, rng, N_MUTATIONS)
    total = time.perf_counter() - start
    assert sum(outcome.values()) == N_MUTATIONS
    assert slowest < MAX_SECONDS_PER_CALL, f"{rel}: one call took {slowest:.2f} s"
    assert total < MAX_SECONDS_PER_FILE, f"{rel}: {N_MUTATIONS} mutations took {total:.0f} s"
    errors = sum(v for key, v in outcome.items() if key.endswith(":error"))
    assert errors > N_MUTATIONS // 10, f"{rel}: only {errors} mutations were refused: {dict(outcome)}"
    print(f"{rel}: {N_MUTATIONS} mutations in {total:.1f} s (slowest {slowest * 1e3:.0f} ms): "
          f"{errors} FormatError, {N_MUTATIONS - errors} loaded")


def test_mutator_is_deterministic(written_samples):
    for data, ext in [((DATA / "real/bvh/bvhpython_test_mocapbank.bvh").read_bytes(), ".bvh"),
                      (written_samples["written_mesh.glb"], ".glb")]:
        a = [mutate(data, np.random.default_rng([1, k]), ext) for k in range(40)]
        b = [mutate(data, np.random.default_rng([1, k]), ext) for k in range(40)]
        assert a == b
        assert sum(m != data for _, m in a) >= 35  # nearly every draw changes the file


@pytest.mark.parametrize("place, ok", [("line 7", True), ("byte 12", True), ("/accessors/3/count", True),
                                       ("/nodes/5/children/0", True), ("parameter POINT:RATE", True),
                                       ("header (block 1), byte 2", True), ("group X (byte 778)", True),
                                       ("nodes", False), ("HIERARCHY", False), ("Frame Time", False),
                                       ("", False), (None, False)])
def test_the_place_check_can_fail(place, ok):
    assert names_place(FormatError("walk.gltf", place, "a problem"), "walk.gltf") is ok
    assert not names_place(FormatError("other.gltf", "line 7", "a problem"), "walk.gltf")
