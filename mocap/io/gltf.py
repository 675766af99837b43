"""glTF 2.0 export of keyframes (or of a dense motion): a node per joint, animation samplers with the keys.

Layout of the file
    * a root node ``"Z_up_to_Y_up"`` whose rotation is :data:`mocap.units.YUP_FROM_ZUP`: glTF is Y up
      and metres, the project is Z up and metres, so the skeleton below it keeps its own numbers;
    * one node per joint, named after it, its translation the joint's offset (plus its translation DOFs)
      and its rotation the rest rotation times the joint's first rotation channel
      (:mod:`mocap.interpolation`). A joint whose rotation DOFs are not one free (three orthogonal axes)
      rotation gets one extra child node per further rotation DOF (``"knee_l.knee_l_flex"``…), so every
      node rotates about at most one channel and the file plays back the interpolation exactly; the
      joint's children hang below its last node;
    * one animation: per animated node a sampler with that joint's key times (seconds, ``frame / rate``)
      and the node's rotation quaternions (x, y, z, w) or translations, ``LINEAR`` (slerp) or
      ``CUBICSPLINE`` (in-tangent, value, out-tangent per key), consecutive quaternions in one
      hemisphere;
    * optionally (``mesh=True``) a skinned mesh: one octahedral bone from each joint to each child (and to
      each leaf tip), rigidly bound to the parent's node, with inverse bind matrices of the rest pose
      (all DOFs zero), so that viewers show the skeleton moving.

``.gltf`` files embed the buffer as a base64 data URI (one self-contained file); ``.glb`` files carry it
in their binary chunk. Floats are stored as float32, so a viewer reproduces the reconstruction to about
1e-7 of the figure's size.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.channels import channel_layout, channels_from_q
from mocap.errors import FormatError, SpecificationError
from mocap.io.gltf_curves import (
    READER_TOLERANCE,
    ReaderCurves,
    reader_curves,
    spline_slopes,
)
from mocap.keyframes import Keyframes
from mocap.motion import Motion
from mocap.quaternions import quaternion_from_matrix, quaternion_multiply
from mocap.skeleton import ROTATION
from mocap.units import YUP_FROM_ZUP

__all__ = ["CURVES", "GLTF_INTERPOLATION", "ROOT_NODE_NAME", "gltf_document", "node_layout", "save_gltf", "to_bytes",
           "write"]

ROOT_NODE_NAME = "Z_up_to_Y_up"
#: ``curves=`` of :func:`gltf_document`: samplers every reader plays alike, or the keys as they are.
CURVES = ("readers", "keys")
#: glTF sampler interpolation of each :data:`mocap.interpolation.INTERPOLATIONS` mode.
GLTF_INTERPOLATION = {"slerp": "LINEAR", "cubic": "CUBICSPLINE"}

_FLOAT = 5126
_USHORT = 5123
_UINT = 5125
_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963


def node_layout(skeleton) -> list[dict]:
    """The nodes written for ``skeleton``, in file order after the root node.

    Each entry: ``name``, ``joint`` (index), ``channel`` (rotation channel index or None), ``first``
    (the joint's first node, which carries its translation and rest rotation), ``parent`` (entry index,
    −1 for the root node).
    """
    lay = channel_layout(skeleton)
    nodes: list[dict] = []
    last_of_joint: dict[int, int] = {}
    for j, name in enumerate(skeleton.joint_names):
        chans = lay.joint_rot[j]
        p = int(skeleton.parents[j])
        parent = -1 if p < 0 else last_of_joint[p]
        first = len(nodes)
        nodes.append({"name": name, "joint": j, "channel": chans[0] if chans else None, "first": True,
                      "parent": parent})
        for c in chans[1:]:
            dof = skeleton.dofs[int(lay.rot_dofs[c, 0])]
            nodes.append({"name": f"{name}.{dof.name}", "joint": j, "channel": c, "first": False,
                          "parent": len(nodes) - 1})
        last_of_joint[j] = len(nodes) - 1
        nodes[first]["last"] = len(nodes) - 1
    return nodes


class _Blob:
    """The binary buffer under construction: 4-byte aligned views, one accessor each."""

    def __init__(self):
        self.data = bytearray()
        self.views: list = []
        self.accessors: list = []

    def add(self, array: np.ndarray, *, kind: str, component: int = _FLOAT, target: int | None = None,
            minmax: bool = False, normalized: bool = False) -> int:
        import pygltflib as g

        dtype = {_FLOAT: "<f4", _USHORT: "<u2", _UINT: "<u4"}[component]
        a = np.ascontiguousarray(array, dtype=dtype)
        ncomp = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[kind]
        count = a.size // ncomp
        while len(self.data) % 4:
            self.data.append(0)
        offset = len(self.data)
        self.data.extend(a.tobytes())
        self.views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=a.nbytes, target=target))
        acc = g.Accessor(bufferView=len(self.views) - 1, byteOffset=0, componentType=component, count=count,
                         type=kind, normalized=True if normalized else None)
        if minmax:
            flat = a.reshape(count, ncomp).astype(float)
            acc.min = [float(v) for v in flat.min(axis=0)]
            acc.max = [float(v) for v in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _aligned(quats: np.ndarray) -> np.ndarray:
    """Signs ``(K,)`` putting consecutive quaternions ``(K, 4)`` in one hemisphere."""
    s = np.ones(quats.shape[0])
    for k in range(1, quats.shape[0]):
        s[k] = s[k - 1] * (-1.0 if np.dot(quats[k - 1], quats[k]) < 0 else 1.0)
    return s


def _keyframes(obj) -> Keyframes:
    if isinstance(obj, Keyframes):
        return obj
    if isinstance(obj, Motion):
        return Keyframes.from_motion(obj, np.arange(obj.n_frames), interpolation="slerp")
    raise SpecificationError(f"glTF export takes Keyframes or a Motion, got {type(obj).__name__}")


def _rest_globals(skeleton, nodes: list[dict], root_R: np.ndarray) -> np.ndarray:
    """Global 4×4 transforms (Y-up world) of the nodes in the rest pose (all DOFs zero)."""
    out = np.zeros((len(nodes), 4, 4))
    W = np.eye(4)
    W[:3, :3] = root_R
    for n, nd in enumerate(nodes):
        L = np.eye(4)
        if nd["first"]:
            L[:3, :3] = skeleton.rest_rotations[nd["joint"]]
            L[:3, 3] = skeleton.offsets[nd["joint"]]
        out[n] = (W if nd["parent"] < 0 else out[nd["parent"]]) @ L
    return out


def _tips(skeleton) -> list[tuple[int, np.ndarray]]:
    J = skeleton.n_joints
    has_child = np.zeros(J, dtype=bool)
    has_child[skeleton.parents[skeleton.parents >= 0]] = True
    out = []
    for j in range(J):
        bone = skeleton.offsets[j]
        if (not has_child[j] and skeleton.parents[j] >= 0 and np.linalg.norm(bone) > 1e-3
                and any(d.kind == ROTATION for d in skeleton.joint_dofs[j])):
            out.append((j, skeleton.rest_rotations[j].T @ bone))
    return out


def _bone_mesh(skeleton, nodes, globals_: np.ndarray):
    """Octahedral bones in the rest pose: positions (V, 3), joints (V, 4), weights (V, 4), indices (I,)."""
    first_node = {nd["joint"]: n for n, nd in enumerate(nodes) if nd["first"]}
    last_node = {j: nodes[n]["last"] for j, n in first_node.items()}
    segs = []
    for j in range(skeleton.n_joints):
        p = int(skeleton.parents[j])
        if p >= 0:
            segs.append((globals_[last_node[p], :3, 3], globals_[first_node[j], :3, 3], last_node[p]))
    for j, off in _tips(skeleton):
        G = globals_[last_node[j]]
        segs.append((G[:3, 3], G[:3, :3] @ off + G[:3, 3], last_node[j]))
    pos: list[np.ndarray] = []
    jnt: list[int] = []
    idx: list[int] = []
    for x0, x1, node in segs:
        d = x1 - x0
        L = float(np.linalg.norm(d))
        if L < 1e-6:
            continue
        e = d / L
        helper = np.array([1.0, 0, 0]) if abs(e[0]) < 0.9 else np.array([0, 1.0, 0])
        u = np.cross(e, helper)
        u /= np.linalg.norm(u)
        v = np.cross(e, u)
        r = min(0.12 * L, 0.03)
        c = x0 + 0.2 * d
        ring = [c + r * (np.cos(a) * u + np.sin(a) * v) for a in np.arange(4) * np.pi / 2]
        base = len(pos)
        pos.extend([x0, *ring, x1])
        jnt.extend([node] * 6)
        for m in range(4):
            a, b = base + 1 + m, base + 1 + (m + 1) % 4
            idx.extend([base, b, a, base + 5, a, b])
    P = np.array(pos, dtype=float).reshape(-1, 3)
    Jn = np.zeros((P.shape[0], 4), dtype=np.int64)
    Jn[:, 0] = jnt
    Wt = np.zeros((P.shape[0], 4))
    Wt[:, 0] = 1.0
    return P, Jn, Wt, np.array(idx, dtype=np.int64)


def _check_curves(curves: str) -> None:
    if curves not in CURVES:
        raise SpecificationError(f"curves must be one of {', '.join(CURVES)}, got {curves!r}")


def _scene_nodes(sk, nodes: list[dict], rest_quat: np.ndarray, root_R: np.ndarray) -> list:
    """The glTF nodes: a Y-up root node, then one node per :func:`node_layout` entry with its rest TRS.

    Only a joint's first node carries the joint's offset and rest rotation; the extra nodes of a joint
    with several rotation channels start at identity."""
    import pygltflib as g

    gnodes = [g.Node(name=ROOT_NODE_NAME, rotation=[float(v) for v in quaternion_from_matrix(root_R)], children=[])]
    for n, nd in enumerate(nodes):
        j = nd["joint"]
        node = g.Node(name=nd["name"], children=[])
        if nd["first"]:
            node.translation = [float(v) for v in sk.offsets[j]]
            node.rotation = [float(v) for v in rest_quat[j]]
        gnodes.append(node)
        parent = 0 if nd["parent"] < 0 else nd["parent"] + 1
        gnodes[parent].children.append(n + 1)
    for node in gnodes:
        if not node.children:
            node.children = None
    return gnodes


def _skinned_bone_mesh(sk, nodes: list[dict], root_R: np.ndarray, blob: _Blob, gnodes: list):
    """``(meshes, skins, materials, scene_nodes)`` of the bone mesh skinned to the nodes.

    Appends the mesh's buffers to ``blob`` and its node to ``gnodes``; a one-joint skeleton or one
    without bones to draw gets no mesh (the scene is then the root node alone)."""
    import pygltflib as g

    meshes: list = []
    skins: list = []
    materials: list = []
    scene_nodes = [0]
    if sk.n_joints <= 1:
        return meshes, skins, materials, scene_nodes
    G = _rest_globals(sk, nodes, root_R)
    P, Jn, Wt, idx = _bone_mesh(sk, nodes, G)
    if not idx.size:
        return meshes, skins, materials, scene_nodes
    pos_acc = blob.add(P, kind="VEC3", target=_ARRAY_BUFFER, minmax=True)
    jnt_acc = blob.add(Jn, kind="VEC4", component=_USHORT, target=_ARRAY_BUFFER)
    wgt_acc = blob.add(Wt, kind="VEC4", target=_ARRAY_BUFFER)
    idx_acc = blob.add(idx, kind="SCALAR", component=_USHORT if P.shape[0] < 65535 else _UINT,
                       target=_ELEMENT_ARRAY_BUFFER)
    ibm = np.linalg.inv(G)  # (N, 4, 4), column-major in the file
    ibm_acc = blob.add(np.transpose(ibm, (0, 2, 1)), kind="MAT4")
    meshes.append(g.Mesh(name="bones", primitives=[g.Primitive(
        attributes=g.Attributes(POSITION=pos_acc, JOINTS_0=jnt_acc, WEIGHTS_0=wgt_acc), indices=idx_acc,
        material=0)]))
    materials.append(_bone_material())
    skins.append(g.Skin(name=sk.name, inverseBindMatrices=ibm_acc, skeleton=0,
                        joints=[n + 1 for n in range(len(nodes))]))
    gnodes.append(g.Node(name="bones", mesh=0, skin=0))
    scene_nodes.append(len(gnodes) - 1)
    return meshes, skins, materials, scene_nodes


def gltf_document(obj: Keyframes | Motion, *, mesh: bool = True, name: str | None = None, curves: str = "readers",
                  reader_tolerance: float = READER_TOLERANCE):
    """The glTF of ``obj``: ``(pygltflib.GLTF2, buffer bytes)``; the buffer is not attached yet.

    ``curves="readers"`` (default) writes samplers that Blender and three.js both play within
    ``reader_tolerance`` metres of the keys' reconstruction (:mod:`mocap.io.gltf_curves`: cubic keys as
    the C² spline Blender's automatic handles make, with its slopes as the file's tangents, and keys
    added where that spline or Blender's nlerp would stray); ``curves="keys"`` writes the keys and
    their own tangents as they are (exact in readers that use the file's tangents, such as three.js;
    Blender drops them).
    """
    import pygltflib as g

    _check_curves(curves)
    keys = _keyframes(obj)
    sk = keys.skeleton
    lay = channel_layout(sk)
    nodes = node_layout(sk)
    blob = _Blob()
    root_R = YUP_FROM_ZUP
    ch = channels_from_q(lay, keys.q)  # (K, …) at the key rows
    tangents = keys.tangents
    cubic = keys.interpolation == "cubic"
    if cubic and tangents is None:
        raise SpecificationError("cubic keys without tangents cannot be written as CUBICSPLINE")
    rest_quat = quaternion_from_matrix(np.array(sk.rest_rotations))  # (J, 4)

    gnodes = _scene_nodes(sk, nodes, rest_quat, root_R)

    # --- animation -----------------------------------------------------------------------------
    samplers, channels = [], []
    time_acc: dict[bytes, int] = {}

    def times_accessor(frames: np.ndarray) -> int:
        key = frames.tobytes()
        if key not in time_acc:
            time_acc[key] = blob.add((frames / keys.rate).astype(np.float32), kind="SCALAR", minmax=True)
        return time_acc[key]

    written: list[np.ndarray] = []

    def add_sampler(node_index: int, path: str, frames: np.ndarray, values: np.ndarray,
                    t_in: np.ndarray | None, t_out: np.ndarray | None) -> None:
        kind = "VEC4" if path == "rotation" else "VEC3"
        written.append(frames)
        if cubic and t_in is None:  # the readers' spline: its slopes, in = out
            t_in = t_out = spline_slopes(frames, values, keys.rate)
        if cubic:
            assert t_in is not None and t_out is not None
            t_in = t_in.copy()
            t_out = t_out.copy()
            t_in[0] = 0.0
            t_out[-1] = 0.0
            out = np.stack([t_in, values, t_out], axis=1).reshape(-1, values.shape[1])
        else:
            out = values
        samplers.append(g.AnimationSampler(input=times_accessor(frames), output=blob.add(out, kind=kind),
                                           interpolation=GLTF_INTERPOLATION[keys.interpolation]))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                           target=g.AnimationChannelTarget(node=node_index, path=path)))

    rc = reader_curves(keys, tolerance=reader_tolerance) if curves == "readers" else None
    for n, nd in enumerate(nodes):
        j = nd["joint"]
        c = nd["channel"]
        if rc is not None:
            _reader_samplers(n + 1, nd, rc, sk, lay, rest_quat, add_sampler)
            continue
        frames = keys.joint_key_frames(j)
        rows = np.searchsorted(keys.frames, frames)
        if c is not None:
            pre = rest_quat[j] if nd["first"] else np.array([0.0, 0.0, 0.0, 1.0])
            vals = quaternion_multiply(pre, ch.rot[rows, c])
            s = _aligned(vals)[:, None]
            t_in = t_out = None
            if cubic:
                assert tangents is not None
                t_in = s * quaternion_multiply(pre, tangents.into.rot[rows, c])
                t_out = s * quaternion_multiply(pre, tangents.out.rot[rows, c])
            add_sampler(n + 1, "rotation", frames, s * vals, t_in, t_out)
        tcols = np.flatnonzero(lay.trans_joint == j)
        if nd["first"] and tcols.size:
            axes = lay.trans_axis[tcols]
            vals = sk.offsets[j] + ch.trans[np.ix_(rows, tcols)] @ axes
            t_in = t_out = None
            if cubic:
                assert tangents is not None
                t_in = tangents.into.trans[np.ix_(rows, tcols)] @ axes
                t_out = tangents.out.trans[np.ix_(rows, tcols)] @ axes
            add_sampler(n + 1, "translation", frames, vals, t_in, t_out)

    key_frames = np.unique(np.concatenate(written)) if written else keys.frames
    extras = {"units": "m", "up": "Y (the skeleton below the root node is Z up)", "source_up": "Z",
              "interpolation": keys.interpolation, "rate": keys.rate, "n_frames": keys.n_frames,
              "n_keys": keys.n_keys, "curves": curves, "written_key_frames": int(key_frames.size)}
    if rc is not None:
        extras["reader_tolerance_m"] = float(reader_tolerance)
        extras["reader_max_error_m"] = float(rc.max_error)
    animations = []
    if samplers:
        animations.append(g.Animation(name=name or sk.name, samplers=samplers, channels=channels,
                                      extras={"key_frames": [int(f) for f in key_frames]}))

    meshes, skins, materials, scene_nodes = _skinned_bone_mesh(sk, nodes, root_R, blob, gnodes) if mesh \
        else ([], [], [], [0])

    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="mocap-retarget mocap.io.gltf", extras=extras),
        scene=0,
        scenes=[g.Scene(name=name or sk.name, nodes=scene_nodes)],
        nodes=gnodes,
        meshes=meshes or None,
        materials=materials or None,
        skins=skins or None,
        animations=animations or None,
        accessors=blob.accessors,
        bufferViews=blob.views,
        buffers=[g.Buffer(byteLength=len(blob.data))],
    )
    return doc, bytes(blob.data)


def _bone_material():
    """A plain light-grey dielectric: without a material glTF's default is fully metallic, which
    renders as dark metal in three.js when the scene has no environment map."""
    import pygltflib as g

    return g.Material(name="bones", doubleSided=True, pbrMetallicRoughness=g.PbrMetallicRoughness(
        baseColorFactor=[0.8, 0.8, 0.78, 1.0], metallicFactor=0.0, roughnessFactor=0.7))


def _reader_samplers(node_index: int, nd: dict, rc: ReaderCurves, sk, lay, rest_quat: np.ndarray,
                     add_sampler) -> None:
    """The node's samplers from :func:`mocap.io.gltf_curves.reader_curves`: frames and reference values."""
    j, c = nd["joint"], nd["channel"]
    if c is not None:
        frames = rc.rot_frames[c]
        pre = rest_quat[j] if nd["first"] else np.array([0.0, 0.0, 0.0, 1.0])
        vals = quaternion_multiply(pre, rc.reference.rot[frames, c])
        add_sampler(node_index, "rotation", frames, _aligned(vals)[:, None] * vals, None, None)
    tcols = np.flatnonzero(lay.trans_joint == j)
    if nd["first"] and tcols.size:
        frames = rc.trans_frames[j]
        vals = sk.offsets[j] + rc.reference.trans[np.ix_(frames, tcols)] @ lay.trans_axis[tcols]
        add_sampler(node_index, "translation", frames, vals, None, None)


def _json_bytes(doc) -> bytes:
    return json.dumps(json.loads(doc.gltf_to_json()), separators=(",", ":")).encode("utf-8")


def to_bytes(obj: Keyframes | Motion, *, binary: bool, mesh: bool = True, name: str | None = None,
             curves: str = "readers", reader_tolerance: float = READER_TOLERANCE) -> bytes:
    """The file contents: ``.glb`` when ``binary`` else ``.gltf`` with an embedded buffer."""
    doc, data = gltf_document(obj, mesh=mesh, name=name, curves=curves, reader_tolerance=reader_tolerance)
    if not binary:
        doc.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        return json.dumps(json.loads(doc.gltf_to_json()), indent=1).encode("utf-8")
    js = _json_bytes(doc)
    js += b" " * (-len(js) % 4)
    bin_ = data + b"\0" * (-len(data) % 4)
    total = 12 + 8 + len(js) + 8 + len(bin_)
    return (b"glTF" + struct.pack("<II", 2, total) + struct.pack("<I", len(js)) + b"JSON" + js
            + struct.pack("<I", len(bin_)) + b"BIN\0" + bin_)


def save_gltf(obj: Keyframes | Motion, path: str | Path, *, mesh: bool = True, name: str | None = None,
              curves: str = "readers", reader_tolerance: float = READER_TOLERANCE) -> None:
    """Write ``obj`` as ``.gltf`` (embedded buffer) or ``.glb`` by the extension, atomically.

    ``curves`` and ``reader_tolerance``: see :func:`gltf_document`.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".gltf", ".glb"):
        raise FormatError(path, "file name", f"glTF files end in .gltf or .glb, not {path.suffix or '(none)'!r}")
    atomic_write_bytes(path, to_bytes(obj, binary=ext == ".glb", mesh=mesh, name=name, curves=curves,
                                      reader_tolerance=reader_tolerance))


_OPTIONS = ("curves", "mesh", "name", "reader_tolerance")


def write(obj: Keyframes | Motion, path: str | Path, **options) -> None:
    """The :func:`mocap.io.save` entry point: :func:`save_gltf` with its keyword options."""
    unknown = set(options) - set(_OPTIONS)
    if unknown:
        raise SpecificationError(f"unknown glTF option(s) {', '.join(sorted(unknown))}; known: {', '.join(_OPTIONS)}")
    save_gltf(obj, path, **options)

