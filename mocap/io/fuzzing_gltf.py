"""Structural mutations of glTF/GLB files for :mod:`mocap.io.fuzzing`.

Bytes-level mutations mostly break the JSON or the GLB container and are refused at the first check;
these decode the document, change one thing in it the way a buggy exporter or an attacker would
(:data:`KINDS`), and encode it again (a GLB with correct chunk lengths), so that the mutation reaches
the validator, the buffer loader and the sampler.
"""

from __future__ import annotations

import base64
import json
import struct
from typing import Any

import numpy as np

__all__ = ["KINDS", "extreme_word", "mutate"]

KINDS = {
    "json_index": "an index (buffer, bufferView, input, output, sampler, node, mesh, skin, scene, children, "
                  "scene nodes, joints) set out of range, negative or huge",
    "json_type": "a member replaced by a value of another type (string, array, object, null, boolean, 1.5)",
    "json_count": "a count, length, offset, stride or component type made negative, zero, off by one or huge "
                  "(2^31, 2^53, 1e30)",
    "json_cycle": "a node made its own child, the child of its descendant, or the child of a second parent",
    "json_delete": "a member or array item deleted, or an array item duplicated",
    "json_uri": "a buffer uri made hostile: /dev/zero, ../../etc/passwd, file:///etc/passwd, an absolute path, "
                "a missing file, a damaged or non-base64 data URI, a symlink to /dev/zero or out of the folder, "
                "a FIFO, a directory (the names bench/fuzz.py plants beside the file)",
    "json_number": "a number (rotation, translation, matrix, scale, rate) made 0, huge, NaN or infinite",
    "buffer": "float32 values in the buffer (key times, quaternions, translations) made 1e9, 1e30, -1, inf, nan, "
              "3e38, 0 or random",
    "container": "a GLB header or chunk header word (magic, version, length, chunk length, chunk type) changed "
                 "(a .gltf has no container: it is cut in half instead)",
}

_INDEX_KEYS = {"buffer", "bufferView", "input", "output", "sampler", "node", "mesh", "skin", "scene",
               "inverseBindMatrices", "skeleton", "indices", "POSITION", "JOINTS_0", "WEIGHTS_0"}
_INDEX_ARRAYS = {"children", "nodes", "joints"}
_COUNT_KEYS = {"count", "byteLength", "byteOffset", "byteStride", "componentType"}
_NUMBER_KEYS = {"rotation", "translation", "matrix", "scale", "rate"}
_URIS = ("/dev/zero", "../../etc/passwd", "file:///etc/passwd", "/etc/passwd", "missing.bin", ".", "",
         "data:application/octet-stream;base64,!!!!", "data:application/octet-stream,abc", "data:,",
         "data:application/octet-stream;base64,AAAA", "%2e%2e/%2e%2e/etc/passwd", "C:\\\\x.bin",
         "http://example.com/x.bin", "sub/../../x.bin", "\u0000", "zero.bin", "fifo.bin", "dir.bin",
         "escape.bin", "written_external.bin", "written_external.bin/x")
_ODD: tuple[Any, ...] = ("x", [], {}, None, True, 1.5, -1, [0, "a"], {"a": 1})


def extreme_word(rng: np.random.Generator) -> bytes:
    """Four bytes: an extreme integer or float32."""
    if rng.random() < 0.5:
        return int(rng.choice([0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0, 1, 0x10000])).to_bytes(4, "little")
    return struct.pack("<f", float(rng.choice([np.inf, -np.inf, np.nan, 3e38, -3e38, 1e9, 1e-45, 0.0, -1.0])))


def _decode(data: bytes, ext: str) -> tuple[dict, bytes | None] | None:
    try:
        if data[:4] == b"glTF":
            n = struct.unpack_from("<I", data, 12)[0]
            doc = json.loads(data[20:20 + n])
            rest = data[20 + n:]
            binary = rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if len(rest) >= 8 else None
            return doc, binary
        return json.loads(data), None
    except (ValueError, struct.error, UnicodeDecodeError, RecursionError):
        return None


def _encode(doc: dict, binary: bytes | None, glb: bool) -> bytes:
    js = json.dumps(doc, separators=(",", ":")).encode("utf-8")
    if not glb:
        return js
    js += b" " * (-len(js) % 4)
    chunks = struct.pack("<I", len(js)) + b"JSON" + js
    if binary is not None:
        binary += b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<I", len(binary)) + b"BIN\0" + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(chunks)) + chunks


def _members(doc: Any) -> list[tuple[Any, Any]]:
    """Every (container, key) in the document, depth first without recursion."""
    out, stack = [], [doc]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            out.append((node, key))
            if isinstance(value, (dict, list)) and not (isinstance(key, str) and key == "uri"):
                stack.append(value)
    return out


def _pick(rng: np.random.Generator, items: list) -> Any:
    return items[int(rng.integers(len(items)))] if items else None


def _parent_key(members: list, parent_is: set[str]) -> list:
    """Members that are items of an array stored under one of the keys ``parent_is``."""
    arrays = {id(c[k]) for c, k in members if isinstance(k, str) and k in parent_is and isinstance(c[k], list)}
    return [(c, k) for c, k in members if isinstance(c, list) and id(c) in arrays]


def _set_buffer(doc: dict, binary: bytes | None, rng: np.random.Generator) -> tuple[bytes | None, bool]:
    """Overwrite float32 values of buffer 0; returns the new GLB chunk (or None) and whether it changed."""
    buffers = doc.get("buffers") or [{}]
    uri = buffers[0].get("uri") if isinstance(buffers[0], dict) else None
    if isinstance(uri, str) and uri.startswith("data:") and "," in uri:
        blob = bytearray(base64.b64decode(uri.split(",", 1)[1]))
    elif binary is not None:
        blob = bytearray(binary)
    else:
        return binary, False
    if len(blob) < 4:
        return binary, False
    samplers = [s for a in doc.get("animations", []) for s in a.get("samplers", [])]
    accessors, views = doc.get("accessors", []), doc.get("bufferViews", [])
    for _ in range(int(rng.integers(1, 4))):
        pos = int(rng.integers(len(blob) - 3)) & ~3
        smp = _pick(rng, samplers)
        if smp is not None and rng.random() < 0.7:
            acc = accessors[smp["input" if rng.random() < 0.5 else "output"]]
            view = views[acc["bufferView"]]
            width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}.get(acc["type"], 1)
            pos = (view.get("byteOffset", 0) + acc.get("byteOffset", 0)
                   + 4 * int(rng.integers(acc["count"] * width)))
        value = float(rng.choice([1e9, 1e30, -1.0, np.inf, -np.inf, np.nan, 3e38, 0.0, 3601.0, -1e-3]))
        blob[pos:pos + 4] = struct.pack("<f", value) if rng.random() < 0.85 else rng.bytes(4)
    if isinstance(uri, str) and uri.startswith("data:"):
        buffers[0]["uri"] = uri.split(",", 1)[0] + "," + base64.b64encode(bytes(blob)).decode()
        return binary, True
    return bytes(blob), True


def _container(data: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(data)
    if len(b) < 20:
        return bytes(b)
    slots = [0, 4, 8, 12, 16]
    n = int.from_bytes(b[12:16], "little")
    if 20 + n + 8 <= len(b):
        slots += [20 + n, 24 + n]
    pos = _pick(rng, slots)
    choice = rng.random()
    if choice < 0.4:
        b[pos:pos + 4] = extreme_word(rng)
    elif choice < 0.8:
        word = int.from_bytes(b[pos:pos + 4], "little")
        b[pos:pos + 4] = ((word + int(rng.choice([1, -1, 4, -4, 8, 1 << 20]))) % 2**32).to_bytes(4, "little")
    else:
        b[pos:pos + 4] = _pick(rng, [b"JSON", b"BIN\0", b"glTF", b"\0\0\0\0", b"XYZW"])
    return bytes(b)


def mutate(kind: str, data: bytes, rng: np.random.Generator, ext: str) -> bytes:
    """Apply the structural mutation ``kind`` (a key of :data:`KINDS`) to glTF/GLB ``data``."""
    glb = data[:4] == b"glTF"
    if kind == "container":
        return _container(data, rng) if glb else data[: len(data) // 2]
    decoded = _decode(data, ext)
    if decoded is None:
        return data[: len(data) // 2]
    doc, binary = decoded
    members = _members(doc)
    if kind == "buffer":
        binary, changed = _set_buffer(doc, binary, rng)
        if not changed:
            kind = "json_number"
    if kind == "json_index":
        cands = [(c, k) for c, k in members if isinstance(k, str) and k in _INDEX_KEYS] + _parent_key(members, _INDEX_ARRAYS)
        spot = _pick(rng, cands)
        if spot is not None:
            c, k = spot
            n = len(doc.get({"input": "accessors", "output": "accessors", "node": "nodes", "sampler": "samplers"}
                            .get(k, "nodes") if isinstance(k, str) else "nodes", []))
            c[k] = int(rng.choice([n, n + 1, -1, 2**31, 2**64, 10**400]))
    elif kind == "json_type":
        spot = _pick(rng, members)
        if spot is not None:
            spot[0][spot[1]] = _pick(rng, list(_ODD))
    elif kind == "json_count":
        spot = _pick(rng, [(c, k) for c, k in members if isinstance(k, str) and k in _COUNT_KEYS])
        if spot is not None:
            c, k = spot
            old = c[k] if isinstance(c[k], int) else 1
            c[k] = int(rng.choice([-1, 0, old + 1, old - 1, old * 1000 + 7, 2**31, 2**53, 10**30, -(2**63)]))
    elif kind == "json_cycle":
        nodes = doc.get("nodes") or []
        if nodes:
            i = int(rng.integers(len(nodes)))
            j = int(rng.integers(len(nodes))) if rng.random() < 0.6 else i
            nodes[j].setdefault("children", []).append(i)  # i under j: a self-child, a cycle or a second parent
    elif kind == "json_delete":
        spot = _pick(rng, members)
        if spot is not None:
            c, k = spot
            if isinstance(c, list) and rng.random() < 0.4:
                c.insert(k, json.loads(json.dumps(c[k])))
            else:
                del c[k]
    elif kind == "json_uri":
        buffers = doc.setdefault("buffers", [{"byteLength": 4}])
        if buffers and isinstance(buffers[0], dict):
            buffers[int(rng.integers(len(buffers)))]["uri"] = _pick(rng, list(_URIS))
    elif kind == "json_number":
        spots = [(c, k) for c, k in members if isinstance(k, str) and k in _NUMBER_KEYS]
        spot = _pick(rng, spots)
        if spot is not None:
            c, k = spot
            value = float(rng.choice([0.0, 1e308, -1e308, np.inf, np.nan, 1e-300, 1e7]))
            if isinstance(c[k], list) and c[k] and rng.random() < 0.5:
                c[k] = [value] * len(c[k])
            elif isinstance(c[k], list) and c[k]:
                c[k][int(rng.integers(len(c[k])))] = value
            else:
                c[k] = value
    return _encode(doc, binary, glb)
