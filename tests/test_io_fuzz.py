"""Every real file, mutated 500 times with a fixed seed, loads or raises FormatError — nothing else.

Mutations: byte flips (half of them in the header / hierarchy / parameter section, where structure
lives), truncations, insertions (random bytes or a copied chunk of the file), deletions, digit changes
and header count inflation (TRC NumFrames/NumMarkers, BVH Frames/CHANNELS, MOT nRows, C3D header words,
parameter-block counts and parameter values). Readers are bounded by construction (no recursion, no
allocation before a count is checked against the file size); the test also bounds each call's time.
"""

from __future__ import annotations

import re
import time
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatError
from mocap.io import CoordinateTable, parse_bytes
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
KINDS = {".c3d": Trajectories, ".trc": Trajectories, ".bvh": Motion, ".mot": CoordinateTable}

_COUNTS = {
    ".bvh": re.compile(rb"(Frames:\s*)(\d+)|(CHANNELS\s+)(\d+)"),
    ".trc": re.compile(rb"^()(\S+)\t\S+\t\s*(\d+)\t(\d+)", re.M),
    ".mot": re.compile(rb"(nRows=)(\d+)|(nColumns=)(\d+)"),
}


def _structure_end(data: bytes, ext: str) -> int:
    """Bytes holding the structure: C3D header + parameters, the text formats' header."""
    if ext == ".c3d":
        return min(len(data), max(512, (data[0] - 1 + data[(data[0] - 1) * 512 + 2]) * 512))
    for marker in (b"MOTION", b"endheader"):
        k = data.find(marker)
        if k >= 0:
            return k + 200
    return min(len(data), 4000)


def _inflate_number(old: bytes, rng: np.random.Generator) -> bytes:
    n = int(old)
    choice = rng.integers(5)
    return str([n + 1, n * 10 + 7, 10**12, max(n - 1, 0), 2**31][choice]).encode()


def mutate(data: bytes, rng: np.random.Generator, ext: str) -> tuple[str, bytes]:
    """One random mutation of ``data``: ``(kind, mutated bytes)``."""
    b = bytearray(data)
    size = len(b)
    head = _structure_end(data, ext)
    kind = ["flip", "flip", "truncate", "insert", "delete", "digit", "inflate"][rng.integers(7)]
    if kind == "flip":
        for _ in range(int(rng.integers(1, 5))):
            pos = int(rng.integers(head)) if rng.random() < 0.5 else int(rng.integers(size))
            b[pos] ^= int(rng.integers(1, 256))
        return kind, bytes(b)
    if kind == "truncate":
        cut = int(rng.integers(head)) if rng.random() < 0.5 else int(rng.integers(size))
        if rng.random() < 0.05:
            cut = 0
        return kind, bytes(b[:cut])
    if kind == "insert":
        pos = int(rng.integers(size + 1))
        if rng.random() < 0.5:
            ins = rng.integers(0, 256, size=int(rng.integers(1, 9)), dtype=np.uint8).tobytes()
        else:
            start = int(rng.integers(size))
            ins = data[start:start + int(rng.integers(1, 200))]
        return kind, bytes(b[:pos]) + ins + bytes(b[pos:])
    if kind == "delete":
        pos = int(rng.integers(size))
        return kind, bytes(b[:pos] + b[pos + int(rng.integers(1, 64)):])
    if kind == "digit":
        region = head if rng.random() < 0.5 else size
        digits = np.flatnonzero(np.isin(np.frombuffer(data[:region], dtype=np.uint8),
                                        np.frombuffer(b"0123456789", np.uint8)))
        if digits.size == 0:
            return "flip", bytes(b[:-1])
        pos = int(rng.choice(digits))
        b[pos] = int(rng.choice(np.frombuffer(b"0123456789-.e", dtype=np.uint8)))
        return kind, bytes(b)
    # inflate: declare more than the file holds
    if ext == ".c3d":
        pb = data[0]
        targets = [2, 4, 6, 8, 16, 18] + [(pb - 1) * 512 + 2] * 2
        params = [m.end() for m in re.finditer(rb"USED|FRAMES|LABELS|ACTUAL_END_FIELD|RATE|SCALE", data[:head])]
        pos = int(rng.choice(targets + [p + int(rng.integers(2, 8)) for p in params]))
        if pos == (pb - 1) * 512 + 2:
            b[pos] = int(rng.choice([255, b[pos] + 1, 0]))
        else:
            word = int.from_bytes(b[pos:pos + 2], "little")
            new = int(rng.choice([0xFFFF, 0x7FFF, min(word * 16 + 1, 0xFFFF), word + 1]))
            b[pos:pos + 2] = new.to_bytes(2, "little")
        return kind, bytes(b)
    matches = list(_COUNTS[ext].finditer(data[:head]))
    if not matches:
        return "truncate", bytes(b[: size // 2])
    m = matches[int(rng.integers(len(matches)))]
    groups = [g for g in range(1, (m.re.groups or 0) + 1) if m.group(g) is not None and m.group(g).isdigit()]
    g = int(rng.choice(groups))
    s, e = m.span(g)
    return kind, bytes(b[:s]) + _inflate_number(m.group(g), rng) + bytes(b[e:])


@pytest.mark.slow
@pytest.mark.parametrize("rel", FILES)
def test_mutations_raise_only_format_error(rel):
    path = DATA / rel
    ext = path.suffix.lower()
    data = path.read_bytes()
    rng = np.random.default_rng(zlib.crc32(rel.encode()))
    outcome: Counter = Counter()
    slowest = 0.0
    start = time.perf_counter()
    for k in range(N_MUTATIONS):
        kind, mutated = mutate(data, rng, ext)
        t0 = time.perf_counter()
        try:
            obj = parse_bytes(mutated, ext, source=path.name)
        except FormatError as exc:
            assert exc.path is not None and exc.path.name == path.name, (k, kind, str(exc))
            assert exc.place, (k, kind, str(exc))
            assert str(exc).startswith(f"{path.name}, "), str(exc)
            outcome[f"{kind}:error"] += 1
        except Exception as exc:  # noqa: BLE001 - any other exception is the failure this test looks for
            pytest.fail(f"{rel}: mutation {k} ({kind}) raised {type(exc).__name__}: {exc}")
        else:
            assert isinstance(obj, KINDS[ext])
            outcome[f"{kind}:ok"] += 1
        slowest = max(slowest, time.perf_counter() - t0)
    total = time.perf_counter() - start
    assert sum(outcome.values()) == N_MUTATIONS
    assert slowest < MAX_SECONDS_PER_CALL, f"{rel}: one call took {slowest:.2f} s"
    assert total < MAX_SECONDS_PER_FILE, f"{rel}: {N_MUTATIONS} mutations took {total:.0f} s"
    errors = sum(v for key, v in outcome.items() if key.endswith(":error"))
    assert errors > N_MUTATIONS // 10, f"{rel}: only {errors} mutations were refused: {dict(outcome)}"
    print(f"{rel}: {N_MUTATIONS} mutations in {total:.1f} s (slowest {slowest * 1e3:.0f} ms): "
          f"{errors} FormatError, {N_MUTATIONS - errors} loaded")


def test_mutator_is_deterministic():
    data = (DATA / "real/bvh/bvhpython_test_mocapbank.bvh").read_bytes()
    a = [mutate(data, np.random.default_rng(1), ".bvh") for _ in range(3)]
    b = [mutate(data, np.random.default_rng(1), ".bvh") for _ in range(3)]
    assert a == b
