"""Mutated files for fuzzing the readers, and the test every refusal must pass.

Used by ``tests/test_io_fuzz.py`` (a few hundred inputs per format in the default suite) and
``bench/fuzz.py`` (tens of thousands, each in a worker process with a time and memory limit).

:func:`mutate` draws one mutation from :data:`MUTATION_KINDS`; the glTF-specific kinds are in
:mod:`mocap.io.fuzzing_gltf`. Every draw depends only on the generator passed in, so an input is
reproduced from its seed. :func:`names_place` is the check a :class:`~mocap.errors.FormatError` must
pass: the message starts with the file's name and a place a user can go to.
"""

from __future__ import annotations

import base64
import json
import re

import numpy as np

from mocap.errors import FormatError
from mocap.io import bvh, c3d, fuzzing_gltf, gltf, mot, trajectories_from_motion, trc
from mocap.keyframes import Keyframes
from mocap.synth import MotionSpec, make_motion

__all__ = ["EXTREME_NUMBERS", "MUTATION_KINDS", "PLACE", "mutate", "names_place", "written_samples"]

#: Mutation kind -> what it does. glTF/GLB draw from all of them, the other formats from the first nine.
MUTATION_KINDS = {
    "bitflip": "flip 1-8 bits (half of the draws inside the structure: header, hierarchy, parameters, JSON)",
    "byte": "replace 1-4 bytes by random values",
    "truncate": "cut the file at a random byte (1 in 20: to nothing)",
    "insert": "insert 1-8 random bytes",
    "duplicate": "copy a chunk of the file (1-200 bytes, or up to a quarter of it) to another place",
    "delete": "delete 1-64 bytes",
    "digit": "replace a digit by another digit, '-', '.' or 'e'",
    "inflate": "make a declared count larger than the file holds (TRC NumFrames/NumMarkers, BVH Frames/"
               "CHANNELS, MOT nRows/nColumns, C3D header words and parameter counts, glTF counts/lengths)",
    "extreme": "replace a number by an extreme one (±1e308, 1e309, nan, inf, 2^31, 2^63, -1, 0, 1e-320); "
               "in binary files a 2- or 4-byte word by 0xFFFF.., 0x7FFF.., 0x8000.. or a float32 inf/nan/3e38",
    **fuzzing_gltf.KINDS,
}

#: Numbers put in place of a number by the ``extreme`` kind.
EXTREME_NUMBERS = (b"1e308", b"-1e308", b"1e309", b"nan", b"inf", b"-inf", b"NaN", b"0", b"-0", b"-1",
                   b"1e9", b"-1e9", b"4294967296", b"2147483647", b"9223372036854775808", b"1e-320",
                   b"99999999999999999999999999999999999", b"")

#: A place a user can go to: a line, a byte offset, a block, a C3D section or parameter, a JSON pointer.
PLACE = re.compile(
    r"^(?:lines? \d+|bytes? \d+|file|/[A-Za-z]"
    r"|(?:header|parameter section|data section|parameters?\b)"  # C3D: block 1, the parameter / data blocks
    r"|.*\b(?:block|byte) \d+|.*\b[A-Z][A-Z0-9_]*:[A-Z][A-Z0-9_]*)"  # a block, a byte, a C3D GROUP:PARAMETER
)

_NUMBER = re.compile(rb"(?<![A-Za-z_])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_COUNTS = {
    ".bvh": re.compile(rb"(Frames:\s*)(\d+)|(CHANNELS\s+)(\d+)"),
    ".trc": re.compile(rb"^()(\S+)\t\S+\t\s*(\d+)\t(\d+)", re.MULTILINE),
    ".mot": re.compile(rb"(nRows=)(\d+)|(nColumns=)(\d+)"),
    ".sto": re.compile(rb"(nRows=)(\d+)|(nColumns=)(\d+)"),
}


def names_place(exc: FormatError, name: str) -> bool:
    """Whether ``exc`` names the file ``name`` and a place in it (:data:`PLACE`) before its problem."""
    return (exc.path is not None and exc.path.name == name and bool(exc.place)
            and str(exc).startswith(f"{name}, {exc.place}: ") and PLACE.match(str(exc.place)) is not None)


def structure_end(data: bytes, ext: str) -> int:
    """Bytes holding the structure: C3D header + parameters, a text format's header, GLB's JSON chunk."""
    if ext == ".c3d":
        if len(data) < 2 or data[0] == 0 or (data[0] - 1) * 512 + 2 >= len(data):
            return min(len(data), 512)
        return min(len(data), max(512, (data[0] - 1 + data[(data[0] - 1) * 512 + 2]) * 512))
    if ext == ".glb" and len(data) >= 20:
        return min(len(data), 20 + int.from_bytes(data[12:16], "little"))
    for marker in (b"MOTION", b"endheader"):
        k = data.find(marker)
        if k >= 0:
            return k + 200
    return min(len(data), 4000)


def _position(rng: np.random.Generator, head: int, size: int) -> int:
    return int(rng.integers(max(head, 1))) if rng.random() < 0.5 else int(rng.integers(max(size, 1)))


def _extreme_binary(b: bytearray, rng: np.random.Generator, head: int) -> bytes:
    width = 2 if rng.random() < 0.5 else 4
    if len(b) < width:
        return bytes(b)
    pos = min(_position(rng, head, len(b)) & ~1, len(b) - width)
    if width == 2:
        word = int(rng.choice([0xFFFF, 0x7FFF, 0x8000, 0, 1]))
        b[pos:pos + 2] = word.to_bytes(2, "little")
    else:
        b[pos:pos + 4] = fuzzing_gltf.extreme_word(rng)
    return bytes(b)


def _inflate(data: bytes, rng: np.random.Generator, ext: str, head: int) -> tuple[str, bytes]:
    """Declare more than the file holds."""
    b = bytearray(data)
    if ext == ".c3d":
        pb = data[0] if data else 1
        block = (pb - 1) * 512 + 2
        targets = [2, 4, 6, 8, 16, 18] + ([block] * 2 if 0 <= block < len(b) else [])
        params = [m.end() for m in re.finditer(rb"USED|FRAMES|LABELS|ACTUAL_END_FIELD|RATE|SCALE", data[:head])]
        pos = int(rng.choice(targets + [p + int(rng.integers(2, 8)) for p in params]))
        if pos + 2 > len(b):
            return "truncate", bytes(b[: len(b) // 2])
        if pos == block:
            b[pos] = int(rng.choice([255, (b[pos] + 1) % 256, 0]))
        else:
            word = int.from_bytes(b[pos:pos + 2], "little")
            new = int(rng.choice([0xFFFF, 0x7FFF, min(word * 16 + 1, 0xFFFF), min(word + 1, 0xFFFF)]))
            b[pos:pos + 2] = new.to_bytes(2, "little")
        return "inflate", bytes(b)
    matches = list(_COUNTS[ext].finditer(data[:head]))
    if not matches:
        return "truncate", bytes(b[: len(b) // 2])
    m = matches[int(rng.integers(len(matches)))]
    groups = [g for g in range(1, (m.re.groups or 0) + 1) if m.group(g) is not None and m.group(g).isdigit()]
    g = int(rng.choice(groups))
    s, e = m.span(g)
    n = int(m.group(g))
    text = str([n + 1, n * 10 + 7, 10**12, max(n - 1, 0), 2**31][int(rng.integers(5))]).encode()
    return "inflate", bytes(b[:s]) + text + bytes(b[e:])


def mutate(data: bytes, rng: np.random.Generator, ext: str) -> tuple[str, bytes]:
    """One random mutation of ``data``, a file of format ``ext`` (``".c3d"``): ``(kind, mutated bytes)``."""
    ext = ext.lower()
    gltf = ext in (".gltf", ".glb")
    kinds = list(MUTATION_KINDS) if gltf else list(MUTATION_KINDS)[:9]
    if gltf:  # the structural kinds reach past the container checks; give them half of the draws
        kinds += list(fuzzing_gltf.KINDS) * 2
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind in fuzzing_gltf.KINDS:
        return kind, fuzzing_gltf.mutate(kind, data, rng, ext)
    b = bytearray(data)
    size = len(b)
    head = structure_end(data, ext)
    if size == 0:
        return "insert", rng.integers(0, 256, size=8, dtype=np.uint8).tobytes()
    if kind == "bitflip":
        for _ in range(int(rng.integers(1, 9))):
            b[_position(rng, head, size)] ^= 1 << int(rng.integers(8))
        return kind, bytes(b)
    if kind == "byte":
        for _ in range(int(rng.integers(1, 5))):
            b[_position(rng, head, size)] = int(rng.integers(256))
        return kind, bytes(b)
    if kind == "truncate":
        return kind, bytes(b[:0 if rng.random() < 0.05 else _position(rng, head, size)])
    if kind == "insert":
        pos = _position(rng, head, size + 1)
        noise = rng.integers(0, 256, size=int(rng.integers(1, 9)), dtype=np.uint8).tobytes()
        return kind, bytes(b[:pos]) + noise + bytes(b[pos:])
    if kind == "duplicate":
        start = int(rng.integers(size))
        length = int(rng.integers(1, 200)) if rng.random() < 0.7 else int(rng.integers(1, max(size // 4, 2)))
        pos = _position(rng, head, size + 1)
        return kind, bytes(b[:pos]) + data[start:start + length] + bytes(b[pos:])
    if kind == "delete":
        pos = _position(rng, head, size)
        return kind, bytes(b[:pos] + b[pos + int(rng.integers(1, 65)):])
    if kind == "digit":
        region = head if rng.random() < 0.5 else size
        digits = np.flatnonzero((np.frombuffer(data[:region], np.uint8) >= 48) & (np.frombuffer(data[:region], np.uint8) <= 57))
        if digits.size == 0:
            return "truncate", bytes(b[:-1])
        b[int(rng.choice(digits))] = int(rng.choice(np.frombuffer(b"0123456789-.e", dtype=np.uint8)))
        return kind, bytes(b)
    if kind == "inflate":
        if gltf:
            return kind, fuzzing_gltf.mutate("json_count", data, rng, ext)
        return _inflate(data, rng, ext, head)
    # extreme
    if ext in (".c3d", ".glb") and (ext == ".c3d" or rng.random() < 0.5):
        return kind, _extreme_binary(b, rng, head)
    numbers = [m.span() for m in _NUMBER.finditer(data, 0, head if rng.random() < 0.5 else size)]
    if not numbers:
        return kind, _extreme_binary(b, rng, head)
    s, e = numbers[int(rng.integers(len(numbers)))]
    return kind, bytes(b[:s]) + EXTREME_NUMBERS[int(rng.integers(len(EXTREME_NUMBERS)))] + bytes(b[e:])


def written_samples(*, seconds: float = 0.5, rate: float = 30.0) -> dict[str, bytes]:
    """Small files as this project writes them, by name: ``written.{c3d,trc,bvh,mot}``, glTF/GLB keys.

    A procedural walk of the standard human; the glTF files hold LINEAR and CUBICSPLINE keys (the GLB
    with its skinned bone mesh), so both sampler kinds and the mesh nodes are fuzzed;
    ``written_external.gltf`` keeps its buffer in ``written_external.bin`` (returned too), to be
    written beside it.
    """
    motion = make_motion(MotionSpec("walk", seconds=seconds, rate=rate), rng=0)
    traj = trajectories_from_motion(motion)
    names = motion.skeleton.dof_names if hasattr(motion.skeleton, "dof_names") else tuple(
        d.name for d in motion.skeleton.dofs)
    table = mot.CoordinateTable(tuple(names), motion.q, motion.times, motion.rate,
                                np.array([d.kind == "translation" for d in motion.skeleton.dofs]))
    frames = np.unique(np.linspace(0, motion.n_frames - 1, 6).astype(int))
    slerp = Keyframes.from_motion(motion, frames, interpolation="slerp")
    cubic = Keyframes.from_motion(motion, frames, interpolation="cubic")
    embedded = json.loads(gltf.to_bytes(slerp, binary=False, mesh=False))
    external = base64.b64decode(embedded["buffers"][0]["uri"].split(",", 1)[1])
    embedded["buffers"][0]["uri"] = "written_external.bin"
    return {
        "written_external.gltf": json.dumps(embedded).encode(),
        "written_external.bin": external,
        "written.c3d": c3d.to_bytes(traj),
        "written.trc": trc.to_text(traj).encode(),
        "written.bvh": bvh.to_text(motion).encode(),
        "written.mot": mot.to_text(table).encode(),
        "written_linear.gltf": gltf.to_bytes(slerp, binary=False, mesh=False),
        "written_cubic.gltf": gltf.to_bytes(cubic, binary=False, mesh=False),
        "written_mesh.glb": gltf.to_bytes(cubic, binary=True, mesh=True),
        "written_linear.glb": gltf.to_bytes(slerp, binary=True, mesh=False),
    }
