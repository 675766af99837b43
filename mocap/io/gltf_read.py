"""Reading a glTF 2.0 animation back as a :class:`~mocap.motion.Motion` (for previews and checks).

Every node that is not a mesh holder becomes a joint: its rest translation and rotation are the
node's own, an animated rotation becomes three rotation DOFs (ZXY, relative to the rest rotation)
and an animated translation three translation DOFs that replace the rest translation. Samplers are
played back as the specification says (STEP, LINEAR with slerp for rotations, CUBICSPLINE Hermite)
at ``rate`` frames per second (default: the file's ``asset.extras.rate``, else 30). glTF is metres and
Y up: the scene's root nodes are turned into the Z-up world. Node scales are ignored.

The reader is strict (see :mod:`mocap.io.gltf_container`, :mod:`mocap.io.gltf_validate`,
:mod:`mocap.io.gltf_buffers`): every problem is one :class:`~mocap.errors.FormatError` naming the file
and the place as a JSON pointer (``walk.gltf, /accessors/3/count: ...``) or a byte offset, found before
anything is allocated. Key times must be finite, start at or after 0, increase strictly and end within
:data:`MAX_DURATION` seconds; the motion may have at most :data:`MAX_FRAMES` frames and
:data:`MAX_SAMPLES` numbers (frames × DOFs).
"""

from __future__ import annotations

import numbers
import os
import stat
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mocap.errors import FormatError, SpecificationError
from mocap.io.gltf_buffers import Buffers
from mocap.io.gltf_container import split
from mocap.io.gltf_validate import (
    FLOAT,
    MAX_BUFFER_BYTES,
    MAX_COORDINATE,
    Document,
    validate,
)
from mocap.io.textfile import Source
from mocap.motion import Motion
from mocap.rotations import euler_from_matrix
from mocap.skeleton import ROTATION, TRANSLATION, Dof, Skeleton
from mocap.units import ZUP_FROM_YUP

__all__ = ["MAX_DURATION", "MAX_FRAMES", "MAX_RATE", "MAX_SAMPLES", "parse", "read"]

#: Longest animation read (seconds).
MAX_DURATION = 3600.0
#: Most frames a motion read from glTF may have.
MAX_FRAMES = 1_000_000
#: Most numbers (frames × DOFs) in the motion: 160 MB of float64.
MAX_SAMPLES = 20_000_000
#: Highest playback rate (frames per second).
MAX_RATE = 10_000.0
#: Largest glTF/GLB file read (bytes): its buffers plus their base64 text.
MAX_FILE_BYTES = 2 * MAX_BUFFER_BYTES


_NORMALIZED = (5120, 5121, 5122, 5123)


class _Track(NamedTuple):
    times: np.ndarray  # (K,) seconds
    values: np.ndarray  # (K, n), or (3K, n) for CUBICSPLINE
    mode: str
    where: str  # JSON pointer of the sampler


def _matrix_from_quat(q: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` of unit quaternions ``(N, 4)`` (x, y, z, w); numpy, no per-call overhead."""
    x, y, z, w = np.asarray(q, float).reshape(-1, 4).T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
                     2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                     2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)


def _sample(times: np.ndarray, values: np.ndarray, mode: str, t: np.ndarray, rotation: bool) -> np.ndarray:
    """Play a sampler at times ``t``; values ``(K, n)`` (``(3K, n)`` for CUBICSPLINE)."""
    n = values.shape[1]
    if mode == "CUBICSPLINE":
        v = values.reshape(-1, 3, n)
        a_in, p, b_out = v[:, 0], v[:, 1], v[:, 2]
    else:
        p = values
    K = times.size
    if K == 1:
        return np.repeat(p[:1], t.size, axis=0)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, K - 2)
    t0, t1 = times[i], times[i + 1]
    dt = t1 - t0  # > 0: key times increase strictly
    s = np.clip((t - t0) / dt, 0.0, 1.0)[:, None]
    if mode == "STEP":
        out = np.where(s < 1.0, p[i], p[i + 1])
    elif mode == "CUBICSPLINE":
        s2, s3 = s * s, s * s * s
        out = ((2 * s3 - 3 * s2 + 1) * p[i] + (s3 - 2 * s2 + s) * dt[:, None] * b_out[i]
               + (-2 * s3 + 3 * s2) * p[i + 1] + (s3 - s2) * dt[:, None] * a_in[i + 1])
    elif rotation:
        q0, q1 = p[i], p[i + 1].copy()
        dot = np.sum(q0 * q1, axis=1)
        q1[dot < 0] *= -1
        omega = np.arccos(np.clip(np.abs(dot), -1.0, 1.0))
        sin = np.sin(omega)
        small = sin < 1e-9
        w0 = np.where(small, 1 - s[:, 0], np.sin((1 - s[:, 0]) * omega) / np.where(small, 1, sin))
        w1 = np.where(small, s[:, 0], np.sin(s[:, 0] * omega) / np.where(small, 1, sin))
        out = w0[:, None] * q0 + w1[:, None] * q1
    else:
        out = (1 - s) * p[i] + s * p[i + 1]
    return out


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _track(doc: Document, buffers: Buffers, ai: int, ch_index: int, source: Source) -> _Track:
    """The checked key times and values of channel ``ch_index`` of animation ``ai``."""
    anim = doc.animations[ai]
    ch = anim.channels[ch_index]
    smp = anim.samplers[ch.sampler]
    where = f"/animations/{ai}/samplers/{ch.sampler}"
    width = 4 if ch.path == "rotation" else 3
    for role, index, kind in (("input", smp.input, "SCALAR"), ("output", smp.output, "VEC4" if width == 4 else "VEC3")):
        acc = doc.accessors[index]
        # rotations may also be normalised (u)int8/16, as the specification allows
        quantized = role == "output" and width == 4 and acc.normalized and acc.component_type in _NORMALIZED
        if acc.component_type != FLOAT and not quantized:
            allowed = "float (5126), or normalized 5120-5123" if role == "output" and width == 4 else "float (5126)"
            raise FormatError(source, f"/accessors/{index}/componentType",
                              f"the {role} of sampler {where} must be {allowed}, found {acc.component_type}")
        if acc.type != kind:
            raise FormatError(source, f"/accessors/{index}/type", f"the {role} of sampler {where} animating "
                                                                 f"{ch.path} must be {kind}, found {acc.type}")
    K = doc.accessors[smp.input].elements
    expected = 3 * K if smp.interpolation == "CUBICSPLINE" else K
    if doc.accessors[smp.output].elements != expected:
        raise FormatError(source, f"{where}/output", f"{smp.interpolation} with {K} key times needs {expected} "
                                                     f"values; accessor {smp.output} has "
                                                     f"{doc.accessors[smp.output].elements}")
    times = buffers.accessor(smp.input)[:, 0]
    at = f"/accessors/{smp.input}"
    bad = ~np.isfinite(times) | (times < 0) | (times > MAX_DURATION)
    if bad.any():
        k = _first_bad(bad)
        raise FormatError(source, f"{at}, element {k}", f"key time {times[k]!r} s is not between 0 and "
                                                        f"{MAX_DURATION:g} s")
    if K > 1 and np.any(np.diff(times) <= 0):
        k = _first_bad(np.diff(times) <= 0) + 1
        raise FormatError(source, f"{at}, element {k}", f"key times must increase ({times[k - 1]!r} then {times[k]!r})")
    values = buffers.accessor(smp.output)
    at = f"/accessors/{smp.output}"
    bad = ~np.isfinite(values).all(axis=1) | (np.abs(values).max(axis=1) > MAX_COORDINATE)
    if bad.any():
        raise FormatError(source, f"{at}, element {_first_bad(bad)}", f"{ch.path} values must be finite and "
                                                                      f"within {MAX_COORDINATE:g}")
    if width == 4:
        keys = values.reshape(K, 3, 4)[:, 1] if smp.interpolation == "CUBICSPLINE" else values
        zero = np.linalg.norm(keys, axis=1) < 1e-6
        if zero.any():
            k = _first_bad(zero) * (3 if smp.interpolation == "CUBICSPLINE" else 1) + (smp.interpolation == "CUBICSPLINE")
            raise FormatError(source, f"{at}, element {k}", "a zero quaternion is not a rotation")
    return _Track(times, values, smp.interpolation, where)


def _rate(rate: float | None, extras: dict, source: Source) -> float:
    if rate is not None:
        if isinstance(rate, bool) or not isinstance(rate, numbers.Real) or not 0 < rate <= MAX_RATE:
            raise SpecificationError(f"rate must be a number of frames per second in (0, {MAX_RATE:g}], got {rate!r}")
        return float(rate)
    value = extras.get("rate", 30.0)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_RATE:
        raise FormatError(source, "/asset/extras/rate", f"expected frames per second in (0, {MAX_RATE:g}], "
                                                        f"found {value!r}"[:120])
    return float(value)


def _tracks(doc: Document, buffers: Buffers, animation: int, source: Source) -> dict[tuple[int, str], _Track]:
    if isinstance(animation, bool) or not isinstance(animation, int) or animation < 0:
        raise SpecificationError(f"animation must be an index, got {animation!r}")
    if not doc.animations:
        return {}
    if animation >= len(doc.animations):
        raise SpecificationError(f"animation {animation} does not exist; the file has {len(doc.animations)}")
    out = {}
    for k, ch in enumerate(doc.animations[animation].channels):
        if ch.node is not None and ch.path in ("rotation", "translation"):
            out[(ch.node, ch.path)] = _track(doc, buffers, animation, k, source)
    return out


def _read_file(path: Path) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES`."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise FormatError(path, "file", "not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise FormatError(path, "file", f"{info.st_size} bytes; at most {MAX_FILE_BYTES} are read")
        return path.read_bytes()
    except FileNotFoundError:
        raise FormatError(path, "file", "no such file") from None
    except OSError as exc:
        raise FormatError(path, "file", f"cannot read: {exc.strerror or exc}") from None


def read(path: str | Path, *, rate: float | None = None, animation: int = 0) -> Motion:
    """Load a ``.gltf``/``.glb`` animation as a :class:`Motion` (metres, Z up); see :func:`parse`."""
    path = Path(path)
    return parse(_read_file(path), source=path, rate=rate, animation=animation, folder=path.parent)


def parse(data: bytes, *, source: Source = None, rate: float | None = None, animation: int = 0,
          folder: str | Path | None = None) -> Motion:
    """Parse glTF or GLB bytes (told apart by the GLB magic) as a :class:`Motion` (metres, Z up).

    Parameters
    ----------
    data : the file's bytes
    source : the file (or a display name), for error messages
    rate : frames per second of the result (default: ``asset.extras.rate``, else 30)
    animation : which animation of the file to play
    folder : where external buffer files are looked for (None: only embedded buffers)
    """
    container = split(data, source)
    doc = validate(container.document, source)
    buffers = Buffers(doc, container.binary, None if folder is None else Path(folder), source)
    fps = _rate(rate, doc.extras, source)
    if not doc.nodes:
        raise FormatError(source, "/nodes", "the file has no nodes")
    anim = _tracks(doc, buffers, animation, source)
    t_end = max((float(tr.times[-1]) for tr in anim.values()), default=0.0)
    F = int(np.floor(t_end * fps + 1e-3)) + 1  # key times are float32 in the file
    D = 3 * sum(1 for (n, _) in anim if doc.nodes[n].mesh is None)
    if F > MAX_FRAMES or F * D > MAX_SAMPLES:
        raise FormatError(source, f"/animations/{animation}", f"{t_end:g} s at {fps:g} Hz is {F} frames of {D} "
                                                             f"DOFs; at most {MAX_FRAMES} frames and {MAX_SAMPLES} "
                                                             "numbers are read")
    skeleton, q = _skeleton(doc, anim, np.arange(F) / fps, source)
    name = Path(source).name if source is not None else "<bytes>"
    return Motion(skeleton, q, fps, {"source_units": "m", "source_up": "Y", "source": name})


def _skeleton(doc: Document, anim: dict, t: np.ndarray, source: Source) -> tuple[Skeleton, np.ndarray]:
    """The joints (nodes without a mesh, parents first) and their DOF values ``(F, D)`` at times ``t``."""
    nodes, parents = doc.nodes, doc.parents
    keep = [i for i in doc.order if nodes[i].mesh is None]
    # A static scene root that only carries children (an axis-change wrapper such as our exporter's
    # "Z_up_to_Y_up") is a frame, not a joint: fold it into its children.
    fold = {i for i in keep if parents[i] < 0 and nodes[i].children and (i, "rotation") not in anim
            and (i, "translation") not in anim}
    keep = [i for i in keep if i not in fold]
    kept = set(keep)
    names: dict[int, str] = {}
    taken: set[str] = set()
    for i in keep:
        name = nodes[i].name or f"node{i}"
        while name in taken:
            name += "_"
        taken.add(name)
        names[i] = name
    rows: list = []  # (name, parent name, offset, rest rotation, DOFs), parents first
    columns: dict[str, list[np.ndarray]] = {}
    for i in keep:
        nd = nodes[i]
        R = _matrix_from_quat(nd.rotation)[0]
        off = np.asarray(nd.translation, float)
        p = parents[i]
        pre_R, pre_t = ZUP_FROM_YUP, np.zeros(3)
        while p >= 0 and p not in kept:  # terminates: validate() refused cycles
            if p in fold:
                pre_R = ZUP_FROM_YUP @ _matrix_from_quat(nodes[p].rotation)[0]
                pre_t = ZUP_FROM_YUP @ np.asarray(nodes[p].translation, float)
            p = parents[p]
        root = p < 0
        if root:  # a scene root: into the Z-up world (through any folded wrapper)
            R, off = pre_R @ R, pre_R @ off + pre_t
        dofs, cols = [], []
        if (i, "translation") in anim:
            tr = anim[(i, "translation")]
            pos = _sample(tr.times, tr.values, tr.mode, t, rotation=False)
            if root:
                pos = pos @ pre_R.T + pre_t
            dofs += [Dof(f"{names[i]}_{ax}position", TRANSLATION, tuple(np.eye(3)[k])) for k, ax in enumerate("XYZ")]
            cols.append(pos - off)
        if (i, "rotation") in anim:
            tr = anim[(i, "rotation")]
            quat = _sample(tr.times, tr.values, tr.mode, t, rotation=True)
            norm = np.linalg.norm(quat, axis=1, keepdims=True)
            if not np.all(norm > 1e-9):  # a cubic spline can pass through zero between sound keys
                raise FormatError(source, tr.where, f"the rotation of node {i} passes through a zero quaternion "
                                                    f"at {t[_first_bad(~(norm[:, 0] > 1e-9))]:g} s")
            Rt = _matrix_from_quat(quat / norm)
            if root:
                Rt = pre_R @ Rt
            rel = np.einsum("ba,fbc->fac", R, Rt)  # rest⁻¹ · animated
            dofs += [Dof(f"{names[i]}_{ax}rotation", ROTATION, tuple(np.eye(3)["XYZ".index(ax)])) for ax in "ZXY"]
            with warnings.catch_warnings():  # at gimbal lock the angles are still a valid triple
                warnings.filterwarnings("ignore", "Gimbal lock detected", UserWarning)
                euler = euler_from_matrix("ZXY", rel)
            cols.append(np.unwrap(euler, axis=0))
        columns[names[i]] = cols
        rows.append((names[i], None if root else names[p], off, R, dofs))
    try:
        sk = Skeleton.from_parent_names(rows, name=Path(source).stem if source is not None else "gltf")
    except SpecificationError as exc:
        raise FormatError(source, "/nodes", f"the node hierarchy is not a skeleton: {exc}") from None
    blocks = [c for nm in sk.joint_names for c in columns[nm]]
    return sk, np.concatenate(blocks, axis=1) if blocks else np.zeros((t.size, 0))
