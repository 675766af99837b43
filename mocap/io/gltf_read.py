"""Reading a glTF 2.0 animation back as a :class:`~mocap.motion.Motion` (for previews and checks).

Every node that is not a mesh holder becomes a joint: its rest translation and rotation are the
node's own, an animated rotation becomes three rotation DOFs (ZXY, relative to the rest rotation)
and an animated translation three translation DOFs that replace the rest translation. Samplers are
played back as the specification says (STEP, LINEAR with slerp for rotations, CUBICSPLINE Hermite)
at ``rate`` frames per second (default: the file's ``asset.extras.rate``, else 30). glTF is metres and
Y up: the scene's root nodes are turned into the Z-up world.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from mocap.errors import FormatError
from mocap.motion import Motion
from mocap.rotations import euler_from_matrix
from mocap.skeleton import ROTATION, TRANSLATION, Dof, Skeleton
from mocap.units import ZUP_FROM_YUP

__all__ = ["read"]

_TYPES = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_FLOAT = 5126


def _matrix_from_quat(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(np.asarray(q, float).reshape(-1, 4)).as_matrix()


def _accessor(doc, data: bytes, index: int, path: Path) -> np.ndarray:
    try:
        acc = doc.accessors[index]
        view = doc.bufferViews[acc.bufferView]
    except (IndexError, TypeError):
        raise FormatError(path, f"accessor {index}", "missing accessor or buffer view") from None
    if acc.componentType != _FLOAT:
        raise FormatError(path, f"accessor {index}", "only float animation data is supported")
    width = _TYPES.get(acc.type)
    if width is None:
        raise FormatError(path, f"accessor {index}", f"unsupported accessor type {acc.type!r}")
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or 4 * width
    end = start + stride * (acc.count - 1) + 4 * width
    if acc.count < 0 or end > len(data) or end > (view.byteOffset or 0) + view.byteLength:
        raise FormatError(path, f"accessor {index}", "accessor runs past its buffer")
    raw = np.frombuffer(data, dtype="<f4", count=(end - start) // 4, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, (acc.count, width), (stride, 4))
    return np.array(rows, dtype=float)


def _buffer(doc, path: Path) -> bytes:
    if not doc.buffers:
        return b""
    uri = doc.buffers[0].uri
    if uri is None:
        return bytes(doc.binary_blob() or b"")
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    try:
        return (path.parent / uri).read_bytes()
    except OSError as exc:
        raise FormatError(path, "buffers[0]", f"cannot read buffer {uri!r}: {exc}") from None


def _sample(times: np.ndarray, values: np.ndarray, mode: str, t: np.ndarray, rotation: bool) -> np.ndarray:
    """Play a sampler at times ``t``; values ``(K, n)`` (``(3K, n)`` for CUBICSPLINE)."""
    n = values.shape[1]
    if mode == "CUBICSPLINE":
        v = values.reshape(-1, 3, n)
        a_in, p, b_out = v[:, 0], v[:, 1], v[:, 2]
    else:
        p = values
    K = times.size
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, max(K - 2, 0))
    if K == 1:
        return np.repeat(p[:1], t.size, axis=0)
    t0, t1 = times[i], times[i + 1]
    dt = np.where(t1 > t0, t1 - t0, 1.0)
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
        dot = np.abs(dot)
        omega = np.arccos(np.clip(dot, -1.0, 1.0))
        sin = np.sin(omega)
        small = sin < 1e-9
        w0 = np.where(small, 1 - s[:, 0], np.sin((1 - s[:, 0]) * omega) / np.where(small, 1, sin))
        w1 = np.where(small, s[:, 0], np.sin(s[:, 0] * omega) / np.where(small, 1, sin))
        out = w0[:, None] * q0 + w1[:, None] * q1
    else:
        out = (1 - s) * p[i] + s * p[i + 1]
    if rotation:
        out = out / np.linalg.norm(out, axis=1, keepdims=True)
    return out


def read(path: str | Path, *, rate: float | None = None, animation: int = 0) -> Motion:
    """Load a ``.gltf``/``.glb`` animation as a :class:`Motion` (metres, Z up)."""
    import pygltflib

    path = Path(path)
    try:
        doc = pygltflib.GLTF2().load(str(path))
    except Exception as exc:  # pygltflib raises many types on garbage
        raise FormatError(path, None, f"not a readable glTF file ({type(exc).__name__}: {exc})") from None
    if doc is None or not doc.nodes:
        raise FormatError(path, "nodes", "the file has no nodes")
    data = _buffer(doc, path)
    extras = (doc.asset.extras or {}) if doc.asset else {}
    rate = float(rate or extras.get("rate") or 30.0)
    nodes = doc.nodes
    parent = {c: i for i, nd in enumerate(nodes) for c in (nd.children or [])}
    keep = [i for i, nd in enumerate(nodes) if nd.mesh is None]
    anim = {}
    t_end = 0.0
    if doc.animations and animation < len(doc.animations):
        a = doc.animations[animation]
        for ch in a.channels:
            if ch.target.path not in ("rotation", "translation") or ch.target.node is None:
                continue
            smp = a.samplers[ch.sampler]
            times = _accessor(doc, data, smp.input, path)[:, 0]
            anim[(ch.target.node, ch.target.path)] = (times, _accessor(doc, data, smp.output, path),
                                                      smp.interpolation or "LINEAR")
            t_end = max(t_end, float(times.max(initial=0.0)))
    F = int(np.floor(t_end * rate + 1e-3)) + 1  # key times are float32 in the file
    # A static scene root that only carries children (an axis-change wrapper such as our exporter's
    # "Z_up_to_Y_up") is a frame, not a joint: fold it into its children.
    fold: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for i in keep:
        nd = nodes[i]
        if i not in parent and nd.children and (i, "rotation") not in anim and (i, "translation") not in anim:
            fold[i] = (_matrix_from_quat(nd.rotation or [0, 0, 0, 1])[0], np.asarray(nd.translation or [0, 0, 0], float))
    keep = [i for i in keep if i not in fold]
    t = np.arange(F) / rate
    rows, q_cols = [], []
    node_name: dict[int, str] = {}
    for i in keep:
        name = nodes[i].name or f"node{i}"
        while name in node_name.values():
            name += "_"
        node_name[i] = name
    for i in keep:
        nd = nodes[i]
        name = node_name[i]
        R = _matrix_from_quat(nd.rotation or [0, 0, 0, 1])[0]
        off = np.asarray(nd.translation or [0, 0, 0], float)
        p = parent.get(i)
        pre_R, pre_t = ZUP_FROM_YUP, np.zeros(3)
        while p is not None and p not in keep:
            if p in fold:
                fR, ft = fold[p]
                pre_R, pre_t = ZUP_FROM_YUP @ fR, ZUP_FROM_YUP @ ft
            p = parent.get(p)
        if p is None:  # a scene root: into the Z-up world (through any folded wrapper)
            R, off = pre_R @ R, pre_R @ off + pre_t
        dofs = []
        if (i, "translation") in anim:
            times, vals, mode = anim[(i, "translation")]
            tr = _sample(times, vals, mode, t, rotation=False)
            if p is None:
                tr = tr @ pre_R.T + pre_t
            basis = np.eye(3)
            for k, ax in enumerate("XYZ"):
                dofs.append(Dof(f"{name}_{ax}position", TRANSLATION, tuple(basis[k])))
            q_cols.append(tr - off)
        if (i, "rotation") in anim:
            times, vals, mode = anim[(i, "rotation")]
            Rt = _matrix_from_quat(_sample(times, vals, mode, t, rotation=True))
            if p is None:
                Rt = pre_R @ Rt
            rel = np.einsum("ba,fbc->fac", R, Rt)  # rest⁻¹ · animated
            eul = euler_from_matrix("ZXY", rel)
            for k, ax in enumerate("ZXY"):
                dofs.append(Dof(f"{name}_{ax}rotation", ROTATION, tuple(np.eye(3)["XYZ".index(ax)])))
            q_cols.append(np.unwrap(eul, axis=0))
        rows.append((name, None if p is None else node_name[p], off, R, dofs))
    try:
        sk = Skeleton.from_parent_names(rows, name=path.stem)
    except Exception as exc:
        raise FormatError(path, "nodes", f"the node hierarchy is not a skeleton: {exc}") from None
    # columns were appended in node order; reorder to the skeleton's topological order
    by_name = {}
    k = 0
    for (name, _, _, _, dofs) in rows:
        n = len(dofs)
        by_name[name] = [] if n == 0 else list(q_cols[k:k + (1 if n == 3 else 2)])
        k += 0 if n == 0 else (1 if n == 3 else 2)
    q = np.concatenate([np.concatenate(by_name[nm], axis=1) for nm in sk.joint_names if by_name[nm]]
                       or [np.zeros((F, 0))], axis=1)
    return Motion(sk, q, rate, {"source_units": "m", "source_up": "Y", "source": path.name})

