"""mocap.io.gltf: the file is valid glTF 2.0 and plays back the keyframe reconstruction.

The playback check uses a small glTF sampler written here, independent of the exporter and of
mocap.interpolation: it reads the accessors, interpolates each channel as the glTF specification
says (lerp, slerp on the short arc, cubic Hermite with in/out tangents), composes the node hierarchy
and compares joint positions with forward kinematics of ``Keyframes.reconstruct()``.
"""

import base64
import json
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from support.keyframe_motions import bvh_files, load_bvh, make_motion

from mocap import SpecificationError
from mocap.errors import FormatError
from mocap.io.gltf import ROOT_NODE_NAME, node_layout, save_gltf, write
from mocap.keyframes import Keyframes
from mocap.kinematics import forward_kinematics
from mocap.units import ZUP_FROM_YUP
from retarget.keyframes import extract_keyframes

REPO = Path(__file__).resolve().parents[1]
PLAYBACK_TOL = 2e-5  # metres: float32 storage in the file


# --- a tiny independent glTF reader and sampler ------------------------------------------------------
def read_gltf(path: Path) -> tuple[dict, bytes]:
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        version, total = struct.unpack("<II", data[4:12])
        assert version == 2 and total == len(data)
        n, kind = struct.unpack("<I4s", data[12:20])
        assert kind == b"JSON"
        doc = json.loads(data[20:20 + n])
        rest = data[20 + n:]
        m, kind = struct.unpack("<I4s", rest[:8])
        assert kind == b"BIN\0"
        return doc, rest[8:8 + m]
    doc = json.loads(data)
    uri = doc["buffers"][0]["uri"]
    assert uri.startswith("data:application/octet-stream;base64,")
    return doc, base64.b64decode(uri.split(",", 1)[1])


def accessor(doc: dict, blob: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = {5126: "<f4", 5123: "<u2", 5125: "<u4", 5121: "u1"}[acc["componentType"]]
    ncomp = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    a = np.frombuffer(blob, dtype=dtype, count=acc["count"] * ncomp, offset=start).astype(float)
    return a.reshape(acc["count"], ncomp) if ncomp > 1 else a


def gltf_slerp(a, b, t):
    d = float(np.dot(a, b))
    ang = np.arccos(min(abs(d), 1.0))
    if ang < 1e-9:
        out = (1 - t) * a + t * b
    else:
        out = np.sin(ang * (1 - t)) / np.sin(ang) * a + np.sign(d) * np.sin(ang * t) / np.sin(ang) * b
    return out / np.linalg.norm(out)


def sample_channel(doc, blob, sampler, path, t):
    times = accessor(doc, blob, sampler["input"])
    values = accessor(doc, blob, sampler["output"])
    cubic = sampler.get("interpolation", "LINEAR") == "CUBICSPLINE"
    n = times.size
    if cubic:
        values = values.reshape(n, 3, -1)  # in-tangent, value, out-tangent
        v = values[:, 1]
    else:
        v = values
    if t <= times[0]:
        return v[0]
    if t >= times[-1]:
        return v[-1]
    k = int(np.searchsorted(times, t, side="right") - 1)
    if times[k] == t:
        return v[k]
    td = times[k + 1] - times[k]
    s = (t - times[k]) / td
    if cubic:
        out = ((2 * s ** 3 - 3 * s ** 2 + 1) * v[k] + td * (s ** 3 - 2 * s ** 2 + s) * values[k, 2]
               + (-2 * s ** 3 + 3 * s ** 2) * v[k + 1] + td * (s ** 3 - s ** 2) * values[k + 1, 0])
        return out / np.linalg.norm(out) if path == "rotation" else out
    if path == "rotation":
        return gltf_slerp(v[k], v[k + 1], s)
    return (1 - s) * v[k] + s * v[k + 1]


def node_globals(doc, blob, t) -> np.ndarray:
    nodes = doc["nodes"]
    trs = [{"translation": np.array(nd.get("translation", [0, 0, 0]), float),
            "rotation": np.array(nd.get("rotation", [0, 0, 0, 1]), float)} for nd in nodes]
    for anim in doc.get("animations", []):
        for ch in anim["channels"]:
            tgt = ch["target"]
            trs[tgt["node"]][tgt["path"]] = sample_channel(doc, blob, anim["samplers"][ch["sampler"]], tgt["path"], t)
    G = np.zeros((len(nodes), 4, 4))

    def visit(n, parent):
        L = np.eye(4)
        L[:3, :3] = Rotation.from_quat(trs[n]["rotation"]).as_matrix()
        L[:3, 3] = trs[n]["translation"]
        G[n] = parent @ L
        for c in nodes[n].get("children", []):
            visit(c, G[n])

    for r in doc["scenes"][doc.get("scene", 0)]["nodes"]:
        visit(r, np.eye(4))
    return G


def played_joint_positions(path: Path, skeleton, rate: float, n_frames: int) -> np.ndarray:
    """(F, J, 3) Z-up metres of the joints as a glTF viewer plays the file at the original frames."""
    doc, blob = read_gltf(path)
    index = {nd.get("name"): n for n, nd in enumerate(doc["nodes"])}
    cols = [index[name] for name in skeleton.joint_names]
    out = np.zeros((n_frames, skeleton.n_joints, 3))
    for f in range(n_frames):
        out[f] = node_globals(doc, blob, np.float32(f / rate))[cols, :3, 3]
    return out @ ZUP_FROM_YUP.T


def structural_problems(doc: dict, blob: bytes) -> list[str]:
    """Our own checks of the things a validator checks and a few it does not."""
    problems = []
    if doc.get("asset", {}).get("version") != "2.0":
        problems.append("asset.version is not 2.0")
    if doc["buffers"][0]["byteLength"] > len(blob):
        problems.append("buffer shorter than its byteLength")
    for v, view in enumerate(doc["bufferViews"]):
        if view.get("byteOffset", 0) % 4 or view.get("byteOffset", 0) + view["byteLength"] > len(blob):
            problems.append(f"bufferView {v} misaligned or out of the buffer")
    for a, acc in enumerate(doc["accessors"]):
        size = {5126: 4, 5123: 2, 5125: 4}[acc["componentType"]] * \
            {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc["type"]]
        if acc["count"] * size > doc["bufferViews"][acc["bufferView"]]["byteLength"]:
            problems.append(f"accessor {a} overruns its view")
    parents = {}
    for n, nd in enumerate(doc["nodes"]):
        for c in nd.get("children", []):
            if c in parents:
                problems.append(f"node {c} has two parents")
            parents[c] = n
    for anim in doc.get("animations", []):
        for ch in anim["channels"]:
            s = anim["samplers"][ch["sampler"]]
            times = accessor(doc, blob, s["input"])
            acc = doc["accessors"][s["input"]]
            if "min" not in acc or "max" not in acc or np.any(np.diff(times) <= 0):
                problems.append("sampler input without min/max or not increasing")
            vals = accessor(doc, blob, s["output"])
            factor = 3 if s["interpolation"] == "CUBICSPLINE" else 1
            if vals.shape[0] != factor * times.size:
                problems.append("sampler output count does not match its input")
            if ch["target"]["path"] == "rotation":
                q = vals.reshape(times.size, factor, 4)[:, factor // 2]
                if np.abs(np.linalg.norm(q, axis=1) - 1).max() > 1e-5:
                    problems.append("rotation keys are not unit quaternions")
                if np.any(np.sum(q[1:] * q[:-1], axis=1) < 0):
                    problems.append("consecutive rotation keys in opposite hemispheres")
            if factor == 3:
                tang = vals.reshape(times.size, 3, -1)
                if np.any(tang[0, 0] != 0) or np.any(tang[-1, 2] != 0):
                    problems.append("first in-tangent or last out-tangent is not zero")
            if ch["target"]["node"] >= len(doc["nodes"]):
                problems.append("channel targets a missing node")
    for skin in doc.get("skins", []):
        ibm = accessor(doc, blob, skin["inverseBindMatrices"])
        if ibm.shape[0] != len(skin["joints"]):
            problems.append("inverse bind matrices do not match the joints")
        for prim in doc["meshes"][0]["primitives"]:
            j = accessor(doc, blob, prim["attributes"]["JOINTS_0"])
            w = accessor(doc, blob, prim["attributes"]["WEIGHTS_0"])
            if j.max() >= len(skin["joints"]) or np.abs(w.sum(axis=1) - 1).max() > 1e-6:
                problems.append("bad joint indices or weights")
    return problems


# --- fixtures -----------------------------------------------------------------------------------
def human_keys(interp: str, per_joint: bool = False):
    m, contacts = make_motion("walk", duration=0.8 if per_joint else 1.5)
    r = extract_keyframes(m, 0.01, method="greedy", interpolation=interp, contacts=contacts, per_joint=per_joint)
    return m, r.keys


def check_playback(path: Path, keys: Keyframes) -> float:
    sk = keys.skeleton
    played = played_joint_positions(path, sk, keys.rate, keys.n_frames)
    expected = forward_kinematics(sk, keys.reconstruct())[..., :3, 3]
    err = float(np.abs(played - expected).max())
    assert err < PLAYBACK_TOL, err
    return err


@pytest.mark.parametrize("ext", [".gltf", ".glb"])
@pytest.mark.parametrize("interp", ["slerp", "cubic", "spline"])
def test_playback_matches_the_reconstruction_on_the_human_rig(tmp_path, interp, ext):
    _, keys = human_keys(interp)
    path = tmp_path / f"walk{ext}"
    save_gltf(keys, path)
    doc, blob = read_gltf(path)
    assert structural_problems(doc, blob) == []
    check_playback(path, keys)
    # two-DOF joints (ankles, wrists, …) got a node per further rotation DOF
    names = [nd["name"] for nd in doc["nodes"]]
    assert names[0] == ROOT_NODE_NAME and "ankle_l.ankle_l_inv" in names
    samplers = doc["animations"][0]["samplers"]
    assert {s["interpolation"] for s in samplers} == {"LINEAR" if interp == "slerp" else "CUBICSPLINE"}
    times = accessor(doc, blob, samplers[0]["input"])
    np.testing.assert_allclose(times, keys.times, atol=1e-6)


def test_spline_keys_hold_the_bound_as_the_specification_plays_them(tmp_path):
    """The spline's keys, written as found, played by this sampler: within the bound of the dense motion."""
    m, contacts = make_motion("walk", duration=1.5)
    r = extract_keyframes(m, 0.01, interpolation="spline", contacts=contacts)
    path = tmp_path / "walk_spline.glb"
    save_gltf(r.keys, path, curves="keys")
    doc, blob = read_gltf(path)
    assert {s["interpolation"] for s in doc["animations"][0]["samplers"]} == {"CUBICSPLINE"}
    played = played_joint_positions(path, m.skeleton, m.rate, m.n_frames)
    err = float(np.linalg.norm(played - m.joint_positions(), axis=-1).max())
    print(f"spline: {r.n_keys} keys of {m.n_frames} frames, spec sampler {err * 1e3:.4f} mm from the dense motion")
    assert r.n_keys < m.n_frames / 4
    assert err <= 0.01 + PLAYBACK_TOL


@pytest.mark.parametrize("interp", ["slerp", "cubic"])
def test_per_joint_keys_get_their_own_sampler_times(tmp_path, interp):
    _, keys = human_keys(interp, per_joint=True)
    path = tmp_path / "walk.glb"
    save_gltf(keys, path, mesh=False)
    doc, blob = read_gltf(path)
    assert structural_problems(doc, blob) == [] and "skins" not in doc
    inputs = {s["input"] for s in doc["animations"][0]["samplers"]}
    assert len(inputs) > 1
    check_playback(path, keys)


def test_real_bvh_keys_play_back(tmp_path):
    path = next(p for p in bvh_files() if "mocapbank" in p.name)
    m = load_bvh(path)
    r = extract_keyframes(m, 0.01, method="greedy", interpolation="cubic")
    out = tmp_path / "bank.glb"
    save_gltf(r.keys, out)
    doc, blob = read_gltf(out)
    assert structural_problems(doc, blob) == []
    check_playback(out, r.keys)


def test_a_dense_motion_exports_every_frame(tmp_path):
    m, _ = make_motion("jump", duration=0.3)
    out = tmp_path / "dense.gltf"
    write(m, out)
    doc, blob = read_gltf(out)
    assert accessor(doc, blob, doc["animations"][0]["samplers"][0]["input"]).size == m.n_frames
    played = played_joint_positions(out, m.skeleton, m.rate, m.n_frames)
    np.testing.assert_allclose(played, m.joint_positions(), atol=PLAYBACK_TOL)


def test_bind_pose_and_up_axis(tmp_path):
    _, keys = human_keys("slerp")
    out = tmp_path / "walk.glb"
    save_gltf(keys, out)
    doc, blob = read_gltf(out)
    # Y up: the head is above the pelvis along +Y in the file's world
    G = node_globals(doc, blob, 0.0)
    index = {nd["name"]: n for n, nd in enumerate(doc["nodes"])}
    assert G[index["head"], 1, 3] - G[index["pelvis"], 1, 3] > 0.4
    # inverse bind matrices undo the rest-pose globals of the joints
    skin = doc["skins"][0]
    ibm = accessor(doc, blob, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    Gr = node_globals(dict(doc, animations=[]), blob, 0.0)  # the rest pose: the nodes' stored TRS
    for k, n in enumerate(skin["joints"]):
        np.testing.assert_allclose(Gr[n] @ ibm[k], np.eye(4), atol=1e-5)
    assert len(node_layout(keys.skeleton)) == len(skin["joints"])


def test_errors(tmp_path):
    _, keys = human_keys("slerp")
    with pytest.raises(FormatError, match="end in .gltf or .glb"):
        save_gltf(keys, tmp_path / "walk.fbx")
    with pytest.raises(SpecificationError, match="Keyframes or a Motion"):
        save_gltf("nope", tmp_path / "x.gltf")
    with pytest.raises(SpecificationError, match="unknown glTF option"):
        write(keys, tmp_path / "x.gltf", meshes=False)


# --- the Khronos validator ------------------------------------------------------------------------
def _validator_dir() -> Path | None:
    for cand in (os.environ.get("GLTF_VALIDATOR_DIR"),
                 REPO / ".cache" / "gltf-validator" / "node_modules" / "gltf-validator"):
        if cand and (Path(cand) / "package.json").exists():
            return Path(cand)
    return None


VALIDATOR = _validator_dir()
NODE = shutil.which("node")


@pytest.mark.skipif(NODE is None or VALIDATOR is None,
                    reason="needs node and the Khronos validator: npm install --prefix .cache/gltf-validator "
                           "gltf-validator (or set GLTF_VALIDATOR_DIR to its node_modules/gltf-validator)")
@pytest.mark.parametrize("interp, ext, per_joint", [("slerp", ".gltf", False), ("cubic", ".glb", False),
                                                    ("cubic", ".gltf", True)])
def test_khronos_validator_finds_no_issue(tmp_path, interp, ext, per_joint):
    _, keys = human_keys(interp, per_joint=per_joint)
    out = tmp_path / f"walk{ext}"
    save_gltf(keys, out)
    script = tmp_path / "validate.js"
    script.write_text(
        "const fs = require('fs');\n"
        f"const v = require({json.dumps(str(VALIDATOR))});\n"
        "const data = new Uint8Array(fs.readFileSync(process.argv[2]));\n"
        "v.validateBytes(data, {uri: process.argv[2]}).then(r => console.log(JSON.stringify(r.issues)))\n"
        "  .catch(e => { console.error(String(e)); process.exit(3); });\n")
    proc = subprocess.run([NODE, str(script), str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    issues = json.loads(proc.stdout)
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]


def test_the_bone_mesh_has_a_plain_material(tmp_path):
    """Without a material glTF's default is fully metallic: dark metal in three.js without an environment."""
    m, _ = make_motion("jump", duration=0.2)
    out = tmp_path / "m.glb"
    save_gltf(m, out)
    doc, _ = read_gltf(out)
    (mat,) = doc["materials"]
    assert doc["meshes"][0]["primitives"][0]["material"] == 0
    pbr = mat["pbrMetallicRoughness"]
    assert pbr["metallicFactor"] == 0.0 and 0.5 <= pbr["roughnessFactor"] <= 1.0
    assert min(pbr["baseColorFactor"][:3]) >= 0.5  # light: visible under ordinary lights
