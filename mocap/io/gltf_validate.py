"""Checking a glTF document before anything is read from its buffers.

:func:`validate` turns the JSON object into a :class:`Document` of small named tuples, checking on
the way everything the reader relies on, each failure a :class:`~mocap.errors.FormatError` whose place
is a JSON pointer (``/accessors/3/count``, ``/nodes/5/children/0``):

* types (an index is an integer, not ``true`` or ``1.5``), ranges and required members;
* every reference (buffer view → buffer, accessor → buffer view, node → children/mesh/skin,
  channel → sampler/node, sampler → accessors, scene → nodes) is an index into its array;
* sizes: a buffer view lies inside its buffer, an accessor's elements (count × stride) inside its
  buffer view, a buffer at most :data:`MAX_BUFFER_BYTES` — so no later step allocates more than the
  file really holds;
* the node graph is a forest: no node is its own child, none has two parents, none lists an
  ancestor (a cycle), checked without recursion;
* node rotations are finite and not zero (they are normalised), translations finite and within
  :data:`MAX_COORDINATE` metres, matrices finite and rigid;
* animation channels target existing nodes, a node's rotation or translation at most once, and not a
  node given by a matrix.

Only the parts the reader uses are checked in depth (meshes and skins only as targets of indices).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from mocap.errors import FormatError
from mocap.io.textfile import Source

__all__ = [
    "COMPONENT_BYTES",
    "FLOAT",
    "MAX_BUFFER_BYTES",
    "MAX_COORDINATE",
    "TYPE_WIDTH",
    "Accessor",
    "Animation",
    "Buffer",
    "BufferView",
    "Channel",
    "Document",
    "Node",
    "Sampler",
    "validate",
]

#: Largest buffer read (bytes); key-frame animations are kilobytes to megabytes.
MAX_BUFFER_BYTES = 256 * 2**20
#: Largest coordinate accepted (metres); keeps every later product finite.
MAX_COORDINATE = 1e6
FLOAT = 5126
COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_PATHS = ("translation", "rotation", "scale", "weights")
_INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")


class Buffer(NamedTuple):
    uri: str | None
    byte_length: int


class BufferView(NamedTuple):
    buffer: int
    byte_offset: int
    byte_length: int
    byte_stride: int | None


class Accessor(NamedTuple):
    buffer_view: int | None
    byte_offset: int
    component_type: int
    elements: int  # the accessor's count (a tuple has a count() method)
    type: str
    sparse: bool
    normalized: bool


class Node(NamedTuple):
    name: str | None
    children: tuple[int, ...]
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]  # unit, (x, y, z, w)
    has_matrix: bool
    mesh: int | None


class Sampler(NamedTuple):
    input: int
    output: int
    interpolation: str


class Channel(NamedTuple):
    sampler: int
    node: int | None
    path: str


class Animation(NamedTuple):
    channels: tuple[Channel, ...]
    samplers: tuple[Sampler, ...]


class Document(NamedTuple):
    """The checked document; ``parents[i]`` is node ``i``'s parent (−1 for a root), ``order`` puts parents first."""

    extras: dict[str, Any]
    buffers: tuple[Buffer, ...]
    views: tuple[BufferView, ...]
    accessors: tuple[Accessor, ...]
    nodes: tuple[Node, ...]
    parents: tuple[int, ...]
    order: tuple[int, ...]
    animations: tuple[Animation, ...]


def _describe(value: Any) -> str:
    kind = {dict: "an object", list: "an array", str: "a string", bool: "a boolean", type(None): "null"}
    if type(value) in kind:
        return kind[type(value)]
    return f"the number {value!r}"[:60]


class _Checker:
    """Typed access to JSON values, each failure naming its JSON pointer."""

    def __init__(self, source: Source):
        self.source = source

    def fail(self, ptr: str, problem: str) -> FormatError:
        return FormatError(self.source, ptr, problem)

    def member(self, obj: dict, key: str, ptr: str, kind: type | tuple, *, required: bool = False) -> Any:
        if key not in obj:
            if required:
                raise self.fail(f"{ptr}/{key}", "missing (required)")
            return None
        value = obj[key]
        bad = isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,))
        if bad or not isinstance(value, kind):
            want = {dict: "an object", list: "an array", str: "a string", int: "an integer", bool: "a boolean"}
            wanted = want.get(kind, "a number") if isinstance(kind, type) else "a number"
            raise self.fail(f"{ptr}/{key}", f"expected {wanted}, found {_describe(value)}")
        return value

    def integer(self, obj: dict, key: str, ptr: str, *, lo: int = 0, hi: int | None = None,
                required: bool = False, default: int | None = None) -> int | None:
        value = self.member(obj, key, ptr, int, required=required)
        if value is None:
            return default
        if value < lo or (hi is not None and value > hi):
            span = f"at least {lo}" if hi is None else f"between {lo} and {hi}"
            raise self.fail(f"{ptr}/{key}", f"must be {span}, found {value}")
        return value

    def index(self, obj: dict, key: str, ptr: str, n: int, what: str, *, required: bool = True) -> int | None:
        value = self.member(obj, key, ptr, int, required=required)
        if value is not None and not 0 <= value < n:
            raise self.fail(f"{ptr}/{key}", f"{what} {value} does not exist (the file has {n})")
        return value

    def array(self, obj: dict, key: str, ptr: str, *, required: bool = False) -> list:
        value = self.member(obj, key, ptr, list, required=required)
        return [] if value is None else value

    def objects(self, obj: dict, key: str, ptr: str, *, required: bool = False) -> list[dict]:
        items = self.array(obj, key, ptr, required=required)
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise self.fail(f"{ptr}/{key}/{i}", f"expected an object, found {_describe(item)}")
        return items

    def numbers(self, obj: dict, key: str, ptr: str, n: int) -> tuple[float, ...] | None:
        value = self.member(obj, key, ptr, list)
        if value is None:
            return None
        if len(value) != n:
            raise self.fail(f"{ptr}/{key}", f"expected {n} numbers, found {len(value)} items")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise self.fail(f"{ptr}/{key}/{i}", f"expected a finite number, found {_describe(v)}")
        return tuple(float(v) for v in value)


def _buffers(c: _Checker, doc: dict) -> tuple[Buffer, ...]:
    out = []
    for i, b in enumerate(c.objects(doc, "buffers", "")):
        ptr = f"/buffers/{i}"
        length = c.integer(b, "byteLength", ptr, lo=1, hi=MAX_BUFFER_BYTES, required=True)
        out.append(Buffer(c.member(b, "uri", ptr, str), int(length or 0)))
    return tuple(out)


def _views(c: _Checker, doc: dict, buffers: tuple[Buffer, ...]) -> tuple[BufferView, ...]:
    out = []
    for i, v in enumerate(c.objects(doc, "bufferViews", "")):
        ptr = f"/bufferViews/{i}"
        b = int(c.index(v, "buffer", ptr, len(buffers), "buffer") or 0)
        offset = int(c.integer(v, "byteOffset", ptr, default=0) or 0)
        length = int(c.integer(v, "byteLength", ptr, lo=1, required=True) or 0)
        stride = c.integer(v, "byteStride", ptr, lo=4, hi=252)
        if stride is not None and stride % 4:
            raise c.fail(f"{ptr}/byteStride", f"must be a multiple of 4, found {stride}")
        if offset + length > buffers[b].byte_length:
            raise c.fail(f"{ptr}/byteLength", f"bytes {offset}..{offset + length} run past the end of buffer {b} "
                                              f"({buffers[b].byte_length} bytes)")
        out.append(BufferView(b, offset, length, stride))
    return tuple(out)


def _accessors(c: _Checker, doc: dict, views: tuple[BufferView, ...]) -> tuple[Accessor, ...]:
    out = []
    for i, a in enumerate(c.objects(doc, "accessors", "")):
        ptr = f"/accessors/{i}"
        comp = c.integer(a, "componentType", ptr, required=True)
        if comp not in COMPONENT_BYTES:
            raise c.fail(f"{ptr}/componentType", f"unknown component type {comp}; known: "
                                                 f"{', '.join(map(str, COMPONENT_BYTES))}")
        kind = c.member(a, "type", ptr, str, required=True)
        if kind not in TYPE_WIDTH:
            raise c.fail(f"{ptr}/type", f"unknown accessor type {kind[:20]!r}; known: {', '.join(TYPE_WIDTH)}")
        count = int(c.integer(a, "count", ptr, lo=1, required=True) or 0)
        offset = int(c.integer(a, "byteOffset", ptr, default=0) or 0)
        view = c.index(a, "bufferView", ptr, len(views), "buffer view", required=False)
        size = COMPONENT_BYTES[comp]
        if offset % size:
            raise c.fail(f"{ptr}/byteOffset", f"{offset} is not a multiple of the component size {size}")
        if view is not None:
            bv = views[view]
            element = size * TYPE_WIDTH[kind]
            stride = bv.byte_stride or element
            if stride < element:
                raise c.fail(f"/bufferViews/{view}/byteStride", f"stride {stride} is shorter than the {element}-byte "
                                                               f"elements of accessor {i}")
            end = offset + stride * (count - 1) + element
            if end > bv.byte_length:
                raise c.fail(f"{ptr}/count", f"{count} elements of {element} bytes (stride {stride}) from byte "
                                             f"{offset} need {end} bytes; buffer view {view} has {bv.byte_length}")
            if (bv.byte_offset + offset) % size:
                raise c.fail(f"{ptr}/byteOffset", "the data is not aligned to its component size")
        normalized = bool(c.member(a, "normalized", ptr, bool))
        if normalized and comp in (FLOAT, 5125):
            raise c.fail(f"{ptr}/normalized", "float and unsigned int accessors cannot be normalized")
        out.append(Accessor(view, offset, comp, count, kind, "sparse" in a, normalized))
    return tuple(out)


def _rigid(c: _Checker, matrix: tuple[float, ...], ptr: str) -> tuple[np.ndarray, np.ndarray]:
    """Translation and unit quaternion of a column-major 4×4 ``matrix`` without shear."""
    from scipy.spatial.transform import Rotation

    M = np.array(matrix).reshape(4, 4).T
    A = M[:3, :3]
    scale = np.linalg.norm(A, axis=0)
    if not np.allclose(M[3], [0, 0, 0, 1]) or np.any(scale < 1e-9) or np.linalg.det(A) <= 0:
        raise c.fail(ptr, "the matrix is not a rotation, scale and translation")
    R = A / scale
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4):
        raise c.fail(ptr, "the matrix has shear")
    return M[:3, 3], Rotation.from_matrix(R).as_quat()


def _node(c: _Checker, nd: dict, i: int, n_nodes: int, n_meshes: int, n_skins: int) -> Node:
    ptr = f"/nodes/{i}"
    children = c.array(nd, "children", ptr)
    for k, ch in enumerate(children):
        if isinstance(ch, bool) or not isinstance(ch, int) or not 0 <= ch < n_nodes:
            raise c.fail(f"{ptr}/children/{k}", f"expected a node index below {n_nodes}, found {_describe(ch)}")
        if ch == i:
            raise c.fail(f"{ptr}/children/{k}", f"node {i} lists itself among its children")
    if len(set(children)) != len(children):
        raise c.fail(f"{ptr}/children", "a child is listed twice")
    translation = c.numbers(nd, "translation", ptr, 3) or (0.0, 0.0, 0.0)
    quat = c.numbers(nd, "rotation", ptr, 4)
    matrix = c.numbers(nd, "matrix", ptr, 16)
    c.numbers(nd, "scale", ptr, 3)  # scale is not a joint property: checked, then ignored
    rotation = np.array(quat or (0.0, 0.0, 0.0, 1.0))
    if matrix is not None:
        if quat is not None or "translation" in nd:
            raise c.fail(f"{ptr}/matrix", "a node has either a matrix or translation/rotation/scale, not both")
        t, rotation = _rigid(c, matrix, f"{ptr}/matrix")
        translation = tuple(float(v) for v in t)
    if max(abs(v) for v in translation) > MAX_COORDINATE:
        raise c.fail(f"{ptr}/translation", f"a coordinate beyond {MAX_COORDINATE:g} m")
    biggest = float(np.max(np.abs(rotation)))
    norm = biggest * float(np.linalg.norm(rotation / biggest)) if biggest > 0 else 0.0  # no overflow
    if not 1e-6 < norm < 1e6:
        raise c.fail(f"{ptr}/rotation", "a zero quaternion is not a rotation" if norm == 0 else
                     f"not a unit quaternion (norm {norm:.3g})")
    q = rotation / biggest / (norm / biggest)
    name = c.member(nd, "name", ptr, str)
    mesh = c.index(nd, "mesh", ptr, n_meshes, "mesh", required=False)
    c.index(nd, "skin", ptr, n_skins, "skin", required=False)
    return Node(name, tuple(children), (translation[0], translation[1], translation[2]),
                (float(q[0]), float(q[1]), float(q[2]), float(q[3])), matrix is not None, mesh)


def _forest(c: _Checker, nodes: list[Node]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Parents (−1 for roots) and an order with parents first; refuses second parents and cycles."""
    parents = [-1] * len(nodes)
    for i, nd in enumerate(nodes):
        for k, ch in enumerate(nd.children):
            if parents[ch] >= 0:
                raise c.fail(f"/nodes/{i}/children/{k}", f"node {ch} already has parent {parents[ch]}")
            parents[ch] = i
    order = [i for i in range(len(nodes)) if parents[i] < 0]
    k = 0
    while k < len(order):  # breadth first from the roots; what it never reaches lies on a cycle
        order.extend(nodes[order[k]].children)
        k += 1
    if len(order) < len(nodes):
        reached = set(order)
        start = next(i for i in range(len(nodes)) if i not in reached)
        seen = {start}
        node = start
        while parents[node] not in seen:
            node = parents[node]
            seen.add(node)
        parent = parents[node]  # node's parent is already on the walk: parent -> node closes the cycle
        raise c.fail(f"/nodes/{parent}/children/{nodes[parent].children.index(node)}",
                     f"node {parent} lists its ancestor {node} among its children (a cycle)")
    return tuple(parents), tuple(order)


def _animation(c: _Checker, a: dict, ai: int, n_accessors: int, nodes: list[Node]) -> Animation:
    ptr = f"/animations/{ai}"
    samplers = []
    for s, smp in enumerate(c.objects(a, "samplers", ptr, required=True)):
        sp = f"{ptr}/samplers/{s}"
        mode = c.member(smp, "interpolation", sp, str) or "LINEAR"
        if mode not in _INTERPOLATIONS:
            raise c.fail(f"{sp}/interpolation", f"unknown interpolation {mode[:20]!r}; known: {', '.join(_INTERPOLATIONS)}")
        samplers.append(Sampler(int(c.index(smp, "input", sp, n_accessors, "accessor") or 0),
                                int(c.index(smp, "output", sp, n_accessors, "accessor") or 0), mode))
    channels = []
    targeted: dict[tuple[int, str], int] = {}
    for k, ch in enumerate(c.objects(a, "channels", ptr, required=True)):
        cp = f"{ptr}/channels/{k}"
        sampler = int(c.index(ch, "sampler", cp, len(samplers), "sampler") or 0)
        target = c.member(ch, "target", cp, dict, required=True)
        node = c.index(target, "node", f"{cp}/target", len(nodes), "node", required=False)
        path = c.member(target, "path", f"{cp}/target", str, required=True)
        if path not in _PATHS:
            raise c.fail(f"{cp}/target/path", f"unknown path {path[:20]!r}; known: {', '.join(_PATHS)}")
        if node is not None:
            if (node, path) in targeted:
                raise c.fail(f"{cp}/target", f"node {node}'s {path} is already animated by channel "
                                             f"{targeted[(node, path)]}")
            targeted[(node, path)] = k
            if nodes[node].has_matrix:
                raise c.fail(f"{cp}/target/node", f"node {node} is given by a matrix, which cannot be animated")
        channels.append(Channel(sampler, node, path))
    return Animation(tuple(channels), tuple(samplers))


def validate(doc: dict[str, Any], source: Source) -> Document:
    """Check ``doc`` (the parsed JSON object) and return its :class:`Document`."""
    c = _Checker(source)
    asset = c.member(doc, "asset", "", dict, required=True)
    version = c.member(asset, "version", "/asset", str, required=True)
    if not version.startswith("2."):
        raise c.fail("/asset/version", f"glTF version {version[:20]!r}; only 2.x is read")
    extras = c.member(asset, "extras", "/asset", dict) or {}
    buffers = _buffers(c, doc)
    views = _views(c, doc, buffers)
    accessors = _accessors(c, doc, views)
    n_meshes = len(c.array(doc, "meshes", ""))
    n_skins = len(c.array(doc, "skins", ""))
    raw_nodes = c.objects(doc, "nodes", "")
    nodes = [_node(c, nd, i, len(raw_nodes), n_meshes, n_skins) for i, nd in enumerate(raw_nodes)]
    parents, order = _forest(c, nodes)
    for s, scene in enumerate(c.objects(doc, "scenes", "")):
        for k, n in enumerate(c.array(scene, "nodes", f"/scenes/{s}")):
            if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n < len(nodes):
                raise c.fail(f"/scenes/{s}/nodes/{k}", f"expected a node index below {len(nodes)}, found {_describe(n)}")
    c.index(doc, "scene", "", len(c.array(doc, "scenes", "")), "scene", required=False)
    animations = tuple(_animation(c, a, i, len(accessors), nodes)
                       for i, a in enumerate(c.objects(doc, "animations", "")))
    return Document(extras, buffers, views, accessors, tuple(nodes), parents, order, animations)
