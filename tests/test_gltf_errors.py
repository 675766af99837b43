"""Hand-made bad glTF/GLB files: each is one FormatError naming the file and the place, found fast and small.

The files are built here from a minimal document (two nodes, one rotation channel, a 1 kB data URI),
so each test changes exactly one thing; the place is checked as a JSON pointer or a byte offset.
"""

from __future__ import annotations

import base64
import copy
import json
import os
import struct
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatError, SpecificationError
from mocap.io import load, parse_bytes
from mocap.io.fuzzing import names_place
from mocap.io.gltf_read import MAX_DURATION, MAX_FRAMES

QUATS = np.array([[0, 0, 0, 1], [0, 0, np.sin(0.5), np.cos(0.5)]], dtype=np.float32)  # 0 and 1 rad about z


def blob(times=(0.0, 1.0), quats=QUATS) -> bytes:
    return np.asarray(times, "<f4").tobytes() + np.asarray(quats, "<f4").tobytes()


def document(data: bytes | None = None, *, uri: str | None = "data") -> dict:
    """Node 0 (root) → node 1 (``hip``), node 1's rotation keyed at the times of ``data``."""
    data = blob() if data is None else data
    k = (len(data) // 4) // 5  # K times + 4K quaternion numbers
    doc = {
        "asset": {"version": "2.0", "extras": {"rate": 10}},
        "nodes": [{"name": "root", "children": [1], "translation": [0, 1, 0]}, {"name": "hip", "translation": [0, 0.1, 0]}],
        "scenes": [{"nodes": [0]}], "scene": 0,
        "buffers": [{"byteLength": len(data)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 4 * k},
                        {"buffer": 0, "byteOffset": 4 * k, "byteLength": 16 * k}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": k, "type": "SCALAR"},
                      {"bufferView": 1, "componentType": 5126, "count": k, "type": "VEC4"}],
        "animations": [{"samplers": [{"input": 0, "output": 1, "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}]}],
    }
    if uri == "data":
        doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    elif uri is not None:
        doc["buffers"][0]["uri"] = uri
    return doc


def glb(doc: dict, data: bytes | None) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    out = struct.pack("<I", len(js)) + b"JSON" + js
    if data is not None:
        data += b"\0" * (-len(data) % 4)
        out += struct.pack("<I", len(data)) + b"BIN\0" + data
    return b"glTF" + struct.pack("<II", 2, 12 + len(out)) + out


def refused(data: bytes | dict, place: str, match: str | None = None, *, ext: str = ".gltf") -> FormatError:
    """Parse ``data`` and check the one FormatError: the file, ``place`` exactly (or as prefix with '*')."""
    raw = json.dumps(data).encode() if isinstance(data, dict) else data
    with pytest.raises(FormatError) as info:
        parse_bytes(raw, ext, source=f"bad{ext}")
    err = info.value
    assert names_place(err, f"bad{ext}"), str(err)
    if place.endswith("*"):
        assert err.place.startswith(place[:-1]), str(err)
    else:
        assert err.place == place, str(err)
    if match is not None:
        assert match in err.problem, str(err)
    return err


def changed(path: str, value, doc: dict | None = None) -> dict:
    """``doc`` with the member at JSON pointer ``path`` set to ``value`` (``...`` deletes it)."""
    doc = copy.deepcopy(document() if doc is None else doc)
    *parents, last = path.strip("/").split("/")
    node = doc
    for part in parents:
        node = node[int(part)] if isinstance(node, list) else node[part]
    key = int(last) if isinstance(node, list) else last
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return doc


# --------------------------------------------------------------------------------------- sound files
def test_the_minimal_file_loads_as_gltf_and_glb():
    for raw, ext in [(json.dumps(document()).encode(), ".gltf"), (glb(document(uri=None), blob()), ".glb")]:
        motion = parse_bytes(raw, ext, source=f"ok{ext}")
        assert motion.rate == 10 and motion.n_frames == 11  # 1 s at the file's 10 Hz
        assert motion.skeleton.joint_names == ("hip",)  # the static root folds into the world frame
        np.testing.assert_allclose(motion.q[:, 0], np.linspace(0, 1, 11), atol=1e-6)  # Z rotation, slerp


def test_unknown_chunks_are_skipped():
    raw = glb(document(uri=None), blob())
    extra = struct.pack("<I", 4) + b"XTRA" + b"abcd"
    raw = raw[:12] + raw[12:] + extra
    raw = raw[:8] + struct.pack("<I", len(raw)) + raw[12:]
    assert parse_bytes(raw, ".glb", source="x.glb").n_frames == 11


# --------------------------------------------------------------------------------------- node graph
def test_a_node_listing_itself_is_refused_at_once():
    t0 = time.perf_counter()
    refused(changed("/nodes/1/children", [1]), "/nodes/1/children/0", "lists itself")
    assert time.perf_counter() - t0 < 1.0


def test_a_cycle_without_a_root_and_a_second_parent_are_refused():
    doc = changed("/nodes/1/children", [0])  # 0 → 1 → 0: no root at all
    err = refused(doc, "/nodes/*", "ancestor")
    assert err.place in ("/nodes/0/children/0", "/nodes/1/children/0")
    doc = changed("/nodes", [{"children": [1]}, {"children": [2]}, {"children": [1]}])  # 2 gives 1 a second parent
    refused(doc, "/nodes/2/children/0", "already has parent 0")
    refused(changed("/nodes/0/children", [1, 1]), "/nodes/0/children", "twice")
    refused(changed("/nodes/0/children", [7]), "/nodes/0/children/0", "below 2")


def test_a_deep_chain_of_nodes_loads_without_recursion():
    n = 3000
    doc = changed("/nodes", [{"children": [i + 1], "translation": [0, 0.01, 0]} for i in range(n - 1)] + [{}])
    motion = parse_bytes(json.dumps(changed("/animations/0/channels/0/target/node", n - 1, doc)).encode(),
                         ".gltf", source="chain.gltf")
    assert motion.skeleton.n_joints == n - 1  # node 0, a static root, is folded


# --------------------------------------------------------------------------------------- sizes and times
def test_a_key_time_of_1e9_s_in_a_1kB_file_is_refused_without_allocating():
    raw = json.dumps(document(blob(times=(0.0, 1e9)))).encode()
    assert len(raw) < 1024
    tracemalloc.start()
    try:
        refused(raw, "/accessors/0, element 1", f"between 0 and {MAX_DURATION:g} s")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2**20, peak


@pytest.mark.parametrize("times, element, match", [((0.0, float("nan")), 1, "between"), ((-1.0, 1.0), 0, "between"),
                                                    ((1.0, 0.5), 1, "increase"), ((1.0, 1.0), 1, "increase"),
                                                    ((0.0, float("inf")), 1, "between")])
def test_bad_key_times(times, element, match):
    refused(document(blob(times=times)), f"/accessors/0, element {element}", match)


def test_too_many_frames_are_refused_before_sampling():
    doc = changed("/asset/extras/rate", 1000, document(blob(times=(0.0, 3000.0))))
    refused(doc, "/animations/0", f"at most {MAX_FRAMES} frames")
    refused(changed("/asset/extras/rate", 0), "/asset/extras/rate", "frames per second")
    refused(changed("/asset/extras/rate", "fast"), "/asset/extras/rate")
    with pytest.raises(SpecificationError, match="rate"):
        parse_bytes(json.dumps(document()).encode(), ".gltf", rate=float("inf"))
    with pytest.raises(SpecificationError, match="animation 3 does not exist"):
        parse_bytes(json.dumps(document()).encode(), ".gltf", animation=3)


@pytest.mark.parametrize("path, value, place, match", [
    ("/accessors/0/count", 1000, "/accessors/0/count", "need 4000 bytes; buffer view 0 has 8"),
    ("/accessors/0/count", -1, "/accessors/0/count", "at least 1"),
    ("/accessors/0/count", 2**53, "/accessors/0/count", "need"),
    ("/accessors/0/count", 10**400, "/accessors/0/count", "expected an integer"),
    ("/accessors/0/count", 2.0, "/accessors/0/count", "expected an integer"),
    ("/accessors/1/byteOffset", 2, "/accessors/1/byteOffset", "multiple of the component size"),
    ("/bufferViews/1/byteLength", 2**31, "/bufferViews/1/byteLength", "run past the end of buffer 0"),
    ("/bufferViews/0/byteStride", 2, "/bufferViews/0/byteStride", "between 4 and 252"),
    ("/buffers/0/byteLength", 2**40, "/buffers/0/byteLength", "between 1 and"),
    ("/buffers/0/byteLength", 10_000, "/buffers/0/byteLength", "the data URI holds 40"),
    ("/accessors/1/componentType", 5123, "/accessors/1/componentType", "must be float"),
    ("/accessors/1/componentType", 7, "/accessors/1/componentType", "unknown component type"),
    ("/accessors/1/type", "VEC3", "/accessors/1/type", "must be VEC4"),
    ("/accessors/1/type", "VEC9", "/accessors/1/type", "unknown accessor type"),
    ("/animations/0/samplers/0/interpolation", "CUBICSPLINE", "/animations/0/samplers/0/output", "needs 6 values"),
    ("/animations/0/samplers/0/input", "0", "/animations/0/samplers/0/input", "expected an integer, found a string"),
    ("/animations/0/samplers/0/input", True, "/animations/0/samplers/0/input", "found a boolean"),
    ("/animations/0/samplers/0/output", 9, "/animations/0/samplers/0/output", "accessor 9 does not exist"),
    ("/animations/0/channels/0/sampler", -1, "/animations/0/channels/0/sampler", "does not exist"),
    ("/animations/0/channels/0/target/node", 5, "/animations/0/channels/0/target/node", "node 5 does not exist"),
    ("/animations/0/channels/0/target/path", "position", "/animations/0/channels/0/target/path", "unknown path"),
    ("/animations/0/channels/0/target", ..., "/animations/0/channels/0/target", "missing"),
    ("/accessors/1/bufferView", 2, "/accessors/1/bufferView", "buffer view 2 does not exist"),
    ("/nodes/1/mesh", 0, "/nodes/1/mesh", "mesh 0 does not exist"),
    ("/scenes/0/nodes", [4], "/scenes/0/nodes/0", "below 2"),
    ("/scene", 1, "/scene", "scene 1 does not exist"),
    ("/asset", ..., "/asset", "missing"),
    ("/asset/version", "1.0", "/asset/version", "only 2.x"),
    ("/nodes", {}, "/nodes", "expected an array"),
    ("/nodes/0", [], "/nodes/0", "expected an object"),
    ("/nodes/1/name", 3, "/nodes/1/name", "expected a string"),
])
def test_references_types_and_sizes(path, value, place, match):
    refused(changed(path, value), place, match)


def test_duplicate_targets_and_matrix_nodes():
    doc = copy.deepcopy(document())
    doc["animations"][0]["channels"].append(copy.deepcopy(doc["animations"][0]["channels"][0]))
    refused(doc, "/animations/0/channels/1/target", "already animated by channel 0")
    matrix = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0.1, 0, 1]
    bare = changed("/nodes/1/translation", ...)
    refused(changed("/nodes/1/matrix", matrix, bare), "/animations/0/channels/0/target/node", "matrix")
    refused(changed("/nodes/1/matrix", [0] * 16, bare), "/nodes/1/matrix", "not a rotation")
    shear = [1, 0, 0, 0, 0.5, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    refused(changed("/nodes/1/matrix", shear, bare), "/nodes/1/matrix", "shear")
    refused(changed("/nodes/0/matrix", matrix), "/nodes/0/matrix", "not both")  # node 0 has a translation


# --------------------------------------------------------------------------------------- quaternions
def test_zero_and_non_finite_quaternions_are_refused():
    refused(changed("/nodes/1/rotation", [0, 0, 0, 0]), "/nodes/1/rotation", "zero quaternion")
    refused(changed("/nodes/1/rotation", [1e308, 1e308, 0, 0]), "/nodes/1/rotation", "not a unit quaternion")
    refused(json.dumps(changed("/nodes/1/rotation", [float("nan"), 0, 0, 1])).encode(), "/nodes/1/rotation/0", "finite")
    refused(changed("/nodes/1/translation", [0, 1e300, 0]), "/nodes/1/translation", "beyond")
    refused(document(blob(quats=[[0, 0, 0, 1], [0, 0, 0, 0]])), "/accessors/1, element 1", "zero quaternion")
    refused(document(blob(quats=[[0, 0, 0, 1], [np.inf, 0, 0, 1]])), "/accessors/1, element 1", "finite")


def test_a_cubic_spline_through_the_zero_quaternion_is_refused():
    # keys q and -q with zero tangents: the Hermite curve passes through 0 halfway
    values = np.zeros((2, 3, 4), np.float32)
    values[0, 1] = [0, 0, 0, 1]
    values[1, 1] = [0, 0, 0, -1]
    data = np.asarray([0.0, 1.0], "<f4").tobytes() + values.tobytes()
    doc = changed("/animations/0/samplers/0/interpolation", "CUBICSPLINE", document(data))
    doc["buffers"][0]["byteLength"] = len(data)
    doc["bufferViews"] = [{"buffer": 0, "byteOffset": 0, "byteLength": 8}, {"buffer": 0, "byteOffset": 8, "byteLength": 96}]
    doc["accessors"][0]["count"], doc["accessors"][1]["count"] = 2, 6
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    refused(doc, "/animations/0/samplers/0", "passes through a zero quaternion at 0.5 s")


# --------------------------------------------------------------------------------------- buffer URIs
def write_beside(tmp_path: Path, uri: str) -> Path:
    path = tmp_path / "in" / "walk.gltf"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(document(uri=uri)))
    return path


def load_refused(path: Path, match: str) -> None:
    t0 = time.perf_counter()
    with pytest.raises(FormatError) as info:
        load(path)
    assert names_place(info.value, path.name) and info.value.place == "/buffers/0/uri", str(info.value)
    assert match in info.value.problem, str(info.value)
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize("uri, match", [
    ("/dev/zero", "absolute paths are not read"), ("../../etc/passwd", "'..' is not allowed"),
    ("sub/../../x.bin", "'..' is not allowed"), ("%2e%2e/%2e%2e/etc/passwd", "'..' is not allowed"),
    ("file:///etc/passwd", "only data: URIs"), ("http://example.com/x.bin", "only data: URIs"),
    ("C:/x.bin", "only data: URIs"), ("a\\b.bin", "not a usable file name"), ("", "not a usable file name"),
    ("missing.bin", "cannot open"), ("data:application/octet-stream;base64,!!!!", "damaged"),
    ("data:text/plain,abc", "only base64 data URIs"),
])
def test_hostile_and_broken_uris_are_refused(tmp_path, uri, match):
    load_refused(write_beside(tmp_path, uri), match)


def test_links_fifos_and_directories_beside_the_file_are_refused(tmp_path):
    folder = write_beside(tmp_path, "x").parent
    (folder / "zero.bin").symlink_to("/dev/zero")
    (tmp_path / "secret.bin").write_bytes(blob())
    (folder / "escape.bin").symlink_to(tmp_path / "secret.bin")
    os.mkfifo(folder / "fifo.bin")
    (folder / "dir.bin").mkdir()
    (folder / "short.bin").write_bytes(blob()[:10])
    for name, match in [("zero.bin", "leads out of the glTF's folder"), ("escape.bin", "leads out"),
                        ("fifo.bin", "not a regular file"), ("dir.bin", "not a regular file")]:
        load_refused(write_beside(tmp_path, name), match)
    with pytest.raises(FormatError) as info:
        load(write_beside(tmp_path, "short.bin"))
    assert info.value.place == "/buffers/0/byteLength" and "holds 10" in info.value.problem


def test_a_buffer_file_beside_the_gltf_is_read_but_not_from_bytes(tmp_path):
    path = write_beside(tmp_path, "walk%20keys.bin")  # percent-encoded space
    (path.parent / "walk keys.bin").write_bytes(blob())
    (path.parent / "link.bin").symlink_to("walk keys.bin")  # a link inside the folder is fine
    assert load(path).n_frames == 11
    assert load(write_beside(tmp_path, "link.bin")).n_frames == 11
    refused(document(uri="walk.bin"), "/buffers/0/uri", "bytes in memory")


def test_a_device_given_as_the_file_itself_is_refused(tmp_path):
    os.mkfifo(tmp_path / "pipe.gltf")
    with pytest.raises(FormatError, match="not a regular file"):
        load(tmp_path / "pipe.gltf")


# --------------------------------------------------------------------------------------- GLB container
def test_glb_headers_and_chunks():
    good = glb(document(uri=None), blob())
    refused(good[:10], "byte 0", "12-byte header", ext=".glb")
    refused(good[:4] + struct.pack("<I", 1) + good[8:], "byte 4", "version 1", ext=".glb")
    refused(good[:8] + struct.pack("<I", len(good) + 4) + good[12:], "byte 8", "the header says", ext=".glb")
    refused(good[:12] + struct.pack("<I", 2**31) + good[16:], "byte 12", "runs past the end", ext=".glb")
    refused(good[:12] + struct.pack("<I", 6) + good[16:], "byte 12", "not a multiple of 4", ext=".glb")
    refused(good[:16] + b"BIN\0" + good[20:], "byte 16", "must be JSON", ext=".glb")
    refused(good + b"\0\0\0\0", "byte 8", ext=".glb")
    fixed = good + b"\0\0\0\0"
    refused(fixed[:8] + struct.pack("<I", len(fixed)) + fixed[12:], f"byte {len(good)}", "too few", ext=".glb")
    refused(glb(document(uri=None), blob()[:20]), "/buffers/0/byteLength", "the BIN chunk holds 20", ext=".glb")
    refused(glb(document(uri=None), None), "/buffers/0/uri", "missing", ext=".glb")
    two = glb(document(uri=None), blob())
    second = struct.pack("<I", 4) + b"BIN\0" + b"abcd"
    two = two[:8] + struct.pack("<I", len(two) + len(second)) + two[12:] + second
    refused(two, f"byte {len(good) + 4}", "a second BIN chunk", ext=".glb")


def test_json_text_errors_name_the_byte():
    refused(b'{"asset": {"version": "2.0"},, }', "byte 29", "not JSON")
    refused(b"[]", "byte 0", "a list, not an object")
    refused(b"", "byte 0", "no JSON text")
    refused(b"[" * 10_000 + b"]" * 10_000, "byte 64", "nested deeper")
    refused(b'{"asset": "\xff"}', "byte 11", "not UTF-8")
    js = b'{"asset": 1,}   '  # in a GLB the offset counts from the file's start: 20 + 12
    raw = b"glTF" + struct.pack("<II", 2, 20 + len(js)) + struct.pack("<I", len(js)) + b"JSON" + js
    refused(raw, "byte 32", "not JSON", ext=".glb")


def test_normalized_integer_rotations_are_decoded():
    """The specification lets rotation outputs be normalised shorts: c / 32767."""
    q16 = np.round(QUATS.astype(float) * 32767).astype("<i2")
    data = np.asarray([0.0, 1.0], "<f4").tobytes() + q16.tobytes()
    doc = document(data)
    doc["bufferViews"] = [{"buffer": 0, "byteOffset": 0, "byteLength": 8}, {"buffer": 0, "byteOffset": 8, "byteLength": 16}]
    doc["accessors"][0]["count"] = 2
    doc["accessors"][1].update(count=2, componentType=5122, normalized=True)
    motion = parse_bytes(json.dumps(doc).encode(), ".gltf", source="q16.gltf")
    np.testing.assert_allclose(motion.q[:, 0], np.linspace(0, 1, 11), atol=1e-4)
    doc["accessors"][1]["normalized"] = False
    refused(doc, "/accessors/1/componentType", "normalized 5120-5123")
    refused(changed("/accessors/1/normalized", True), "/accessors/1/normalized", "cannot be normalized")
    refused(changed("/accessors/1/normalized", 1), "/accessors/1/normalized", "expected a boolean")
