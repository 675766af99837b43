"""Round trips through every format preserve values to the format's precision."""

from __future__ import annotations

import re
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatWarning, FrameWarning
from mocap.io import bvh, c3d, load, mot, save, trajectories_from_motion, trc
from mocap.markers import Trajectories
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, load_rig
from mocap.rotations import matrix_from_axis_angle
from mocap.skeleton import Dof, Skeleton

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"
BVH = sorted(str(p.relative_to(REAL)) for p in (REAL / "bvh").glob("*.bvh"))
TRC = sorted(str(p.relative_to(REAL)) for p in (REAL / "trc").glob("*.trc")) + ["../opensim/subject01_static.trc"]
C3D = sorted(str(p.relative_to(REAL)) for p in (REAL / "c3d").glob("*.c3d"))
NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _split_bvh(text: str) -> tuple[list[str], np.ndarray]:
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.strip() == "MOTION")
    tokens = re.findall(r"[{}]|[^\s{}]+", "\n".join(lines[:k]))
    return tokens, np.loadtxt(lines[k + 3:], ndmin=2)


# ----------------------------------------------------------------------------------------- BVH
@pytest.mark.parametrize("key", BVH)
def test_bvh_to_bvh_reproduces_the_file(key):
    """Written in the source's units and axes, the file comes back token for token."""
    src = (REAL / key).read_text()
    m = bvh.read(REAL / key)
    text = bvh.to_text(m, units=m.meta["source_units"], up=m.meta["source_up"])
    tok_a, val_a = _split_bvh(src)
    tok_b, val_b = _split_bvh(text)
    assert len(tok_a) == len(tok_b)
    for a, b in zip(tok_a, tok_b):
        if NUMBER.fullmatch(a):
            assert float(a) == pytest.approx(float(b), abs=1e-6), (a, b)
        else:
            assert a == b
    np.testing.assert_allclose(val_b, val_a, atol=5e-7)
    back = bvh.parse(text.encode(), units=m.meta["source_units"])
    assert back.skeleton.joint_names == m.skeleton.joint_names
    assert back.skeleton.dof_names == m.skeleton.dof_names
    np.testing.assert_allclose(back.q, m.q, atol=1e-8)
    assert back.rate == pytest.approx(m.rate, rel=1e-9)
    assert back.meta["bvh_end_sites"] == m.meta["bvh_end_sites"]
    assert back.meta["bvh_offsets"].keys() == m.meta["bvh_offsets"].keys()
    for name, offset in m.meta["bvh_offsets"].items():
        np.testing.assert_allclose(back.meta["bvh_offsets"][name], offset, atol=1e-9)


@pytest.mark.parametrize("key", BVH)
def test_bvh_default_export_is_centimetres_y_up(key, tmp_path):
    m = load(REAL / key)
    out = tmp_path / "out.bvh"
    save(m, out)
    back = load(out, units="cm")
    np.testing.assert_allclose(back.joint_positions(), m.joint_positions(), atol=1e-7)
    assert back.meta["source_units"] == "cm" and back.meta["source_up"] == "Y"
    assert not list(tmp_path.glob(".tmp-*"))


def test_bvh_writes_z_up_points_as_x_z_minus_y():
    root = (Dof("tx", "translation", (1, 0, 0)), Dof("ty", "translation", (0, 1, 0)),
            Dof("tz", "translation", (0, 0, 1)))
    sk = Skeleton(("root", "tip"), np.array([-1, 0]), np.array([[0, 0, 0], [0.1, 0.2, 0.3]]), None,
                  (root, ()))
    m = Motion(sk, np.array([[1.0, 2.0, 3.0]]), 30.0)
    text = bvh.to_text(m)
    assert "OFFSET 10.000000 30.000000 -20.000000" in text  # tip offset (x, z, -y) in cm
    assert "CHANNELS 3 Xposition Zposition Yposition" in text  # DOF order kept, axes renamed
    assert text.splitlines()[-1] == "100.000000 -200.000000 300.000000"
    back = bvh.parse(text.encode(), units="cm")
    np.testing.assert_allclose(back.joint_positions(), m.joint_positions(), atol=1e-12)
    zup = bvh.parse(bvh.to_text(m, units="m", up="Z").encode(), units="m", up="Z")
    np.testing.assert_allclose(zup.joint_positions(), m.joint_positions(), atol=1e-12)


def _random_poses(sk: Skeleton, rng: np.random.Generator, frames: int = 12) -> np.ndarray:
    lo = np.where(np.isfinite(sk.lower), sk.lower, np.where(sk.dof_is_rotation, -np.pi, -1.0))
    hi = np.where(np.isfinite(sk.upper), sk.upper, np.where(sk.dof_is_rotation, np.pi, 1.0))
    return rng.uniform(lo, hi, size=(frames, sk.n_dofs))


def _positions_by_name(m: Motion, names) -> np.ndarray:
    idx = [m.skeleton.joint_index(n) for n in names]
    return m.joint_positions()[:, idx]


def _names_read_back(sk: Skeleton) -> list[str]:
    """Joint names as a written file reads back: a DOF-less leaf is an End Site, ``<parent>_End``."""
    out = []
    for j, name in enumerate(sk.joint_names):
        p = sk.parents[j]
        out.append(f"{sk.joint_names[p]}_End" if p >= 0 and not sk.children(j) and not sk.joint_dofs[j] else name)
    return out


@pytest.mark.parametrize("rig", RIG_NAMES)
@pytest.mark.parametrize("units,up", [("cm", "Y"), ("m", "Z"), ("mm", "Y")])
def test_bvh_preserves_rig_joint_positions(rig, units, up, tmp_path):
    """Native where the axes allow it, baked where rest rotations or axes need it; FK preserved."""
    sk = load_rig(rig).skeleton
    rng = np.random.default_rng(zlib.crc32(f"{rig}/{units}/{up}".encode()))
    m = Motion(sk, _random_poses(sk, rng), 60.0)
    out = tmp_path / f"{rig}.bvh"
    save(m, out, units=units, up=up)
    back = load(out, units=units, up=up)
    names = _names_read_back(sk)
    assert set(names) <= set(back.skeleton.joint_names)
    tol = 2e-5 if units == "m" else 1e-6  # 6 decimals of the output unit, summed down a chain
    np.testing.assert_allclose(_positions_by_name(back, names), m.joint_positions(), atol=tol)
    # the rest pose is the BVH zero pose
    rest = Motion(sk, sk.zero_pose(1) * 0.0, 60.0)
    zero = Motion(back.skeleton, back.skeleton.zero_pose(1) * 0.0, 60.0)
    if not any(d.kind == "translation" for d in sk.joint_dofs[0]):  # a root without position channels
        np.testing.assert_allclose(_positions_by_name(zero, names), rest.joint_positions(), atol=tol)
    # three rotation channels on every rotating joint, and an End Site under every leaf
    text = out.read_text()
    assert not re.search(r"CHANNELS [12] |CHANNELS \d+( \w+position)* \w+rotation( \w+rotation)?\n", text)
    assert "CHANNELS 0" not in text or sk.joint_dofs[0] == ()
    leaves = [j for j in range(sk.n_joints) if not sk.children(j)]
    assert text.count("End Site") == len(leaves)


def test_bvh_native_channels_for_a_bvh_like_rig():
    """The human rig has identity rest rotations and ±X/Y/Z axes: nothing is baked."""
    sk = load_rig("human").skeleton
    rng = np.random.default_rng(3)
    m = Motion(sk, _random_poses(sk, rng, 3), 30.0)
    back = bvh.parse(bvh.to_text(m, rotations="native").encode(), units="cm")
    assert back.skeleton.n_dofs == sk.n_dofs
    # every rotation value comes back as ± the original angle
    for j, _dofs in enumerate(sk.joint_dofs):
        sl_a, sl_b = sk.dof_slice(j), back.skeleton.dof_slice(sk.joint_names[j])
        rot_a = [i for i in range(sl_a.start, sl_a.stop) if sk.dof_is_rotation[i]]
        rot_b = [i for i in range(sl_b.start, sl_b.stop) if back.skeleton.dof_is_rotation[i]]
        assert len(rot_a) == len(rot_b)
        for a, b in zip(rot_a, rot_b):
            np.testing.assert_allclose(np.abs(back.q[:, b]), np.abs(m.q[:, a]), atol=1e-7)


def test_bvh_bakes_arbitrary_axes_and_rest_rotations():
    axis = np.array([1.0, 1.0, 0.3]) / np.linalg.norm([1.0, 1.0, 0.3])
    rest = matrix_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.7)
    sk = Skeleton(("base", "arm", "hand", "tip"), np.array([-1, 0, 1, 2]),
                  np.array([[0.1, 0.2, 0.3], [0, 0, 0.4], [0.3, 0.0, 0.0], [0.1, 0.05, 0.0]]),
                  np.stack([np.eye(3), rest, rest.T, np.eye(3)]),
                  ((Dof("slide", "translation", tuple(axis)), Dof("yaw", "rotation", (0, 0, 1))),
                   (Dof("a1", "rotation", tuple(axis)), Dof("a2", "rotation", (0, 1, 0))),
                   (Dof("b", "rotation", (1, 0, 0)),), ()))
    rng = np.random.default_rng(5)
    m = Motion(sk, rng.uniform(-2, 2, size=(40, sk.n_dofs)), 100.0)
    text = bvh.to_text(m)
    # slide baked, yaw native and padded to three channels
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n" in text
    assert "CHANNELS 3 Zrotation Xrotation Yrotation\n" in text  # arm: baked Euler angles
    back = bvh.parse(text.encode(), units="cm")
    names = _names_read_back(sk)
    np.testing.assert_allclose(_positions_by_name(back, names), m.joint_positions(), atol=1e-6)
    # and orientations too: world rotations equal up to the rest orientation of each joint
    Ra = m.world_transforms()[..., :3, :3]
    Rb = back.world_transforms()[:, [back.skeleton.joint_index(n) for n in names], :3, :3]
    A = np.empty((sk.n_joints, 3, 3))
    for j in range(sk.n_joints):
        p = sk.parents[j]
        A[j] = (A[p] if p >= 0 else np.eye(3)) @ sk.rest_rotations[j]
    np.testing.assert_allclose(Rb, Ra @ np.swapaxes(A, -1, -2), atol=1e-6)


# ----------------------------------------------------------------------------------------- TRC
def _trc_file_values(path: Path, t: Trajectories) -> np.ndarray:
    rows = [ln.split("\t") for ln in path.read_text().splitlines()[5:] if ln.strip()]
    width = 2 + 3 * t.n_markers
    return np.array([[float(x) if x.strip() else np.nan for x in r[2:width]] for r in rows])


@pytest.mark.parametrize("key", TRC)
def test_trc_to_trc(key, tmp_path):
    src = REAL / key
    with warnings.catch_warnings():
        # opensim_std_walking5_markers.trc warns that its Time column overrules DataRate (tested elsewhere);
        # the copy written back states the rate its times show, so it must read back without a warning
        warnings.simplefilter("ignore", FormatWarning)
        # the two walking5 copies hold Z-up data in a Y-up TRC: reading them so warns (tests/test_frame_guess.py)
        warnings.simplefilter("ignore", FrameWarning)
        t = trc.read(src)
        out = tmp_path / "out.trc"
        trc.write(t, out, units=t.source_units, up=t.source_up)
        back = trc.read(out)
    assert back.names == t.names and back.rate == t.rate and back.first_frame == t.first_frame
    assert np.array_equal(back.missing, t.missing)
    np.testing.assert_allclose(back.meta["times"], t.meta["times"], atol=1e-9)
    # the numbers in the file, compared as text values: equal to the format's 6 decimals
    np.testing.assert_allclose(_trc_file_values(out, t), _trc_file_values(src, t), atol=5e-7, equal_nan=True)
    np.testing.assert_allclose(back.positions, t.positions, atol=1e-9, equal_nan=True)


def test_trc_writes_opensim_convention_and_blank_missing(tmp_path):
    t = Trajectories(("A", "B"), np.array([[[1.0, 2.0, 3.0], [np.nan, np.nan, np.nan]]]), 100.0)
    out = tmp_path / "x.trc"
    trc.write(t, out)
    lines = out.read_text().splitlines()
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\tx.trc"
    assert lines[2].split("\t")[:5] == ["100", "100", "1", "2", "mm"]
    assert lines[3].split("\t")[:5] == ["Frame#", "Time", "A", "", ""]
    assert lines[6].split("\t") == ["1", "0.000000", "1000.000000", "3000.000000", "-2000.000000", "NaN", "NaN", "NaN"]
    trc.write(t, out, missing="", units="m", up="Z")
    row = out.read_text().splitlines()[6].split("\t")
    assert row == ["1", "0.000000", "1.000000", "2.000000", "3.000000", "", "", ""]
    back = trc.read(out, up="Z")
    assert back.source_units == "m"
    np.testing.assert_allclose(back.positions, t.positions, equal_nan=True)


# ----------------------------------------------------------------------------------------- C3D
@pytest.mark.parametrize("key", C3D)
def test_c3d_to_c3d(key, tmp_path):
    t = c3d.read(REAL / key)
    out = tmp_path / "out.c3d"
    c3d.write(t, out, units=t.source_units)
    back = c3d.read(out)
    assert back.source_names == t.source_names and back.names == t.names
    assert back.rate == pytest.approx(t.rate) and back.first_frame == t.first_frame
    assert back.source_units == t.source_units
    assert np.array_equal(back.missing, t.missing)
    if t.meta["storage"] == "float":  # float32 in, float32 out: bit for bit
        assert np.array_equal(back.positions, t.positions, equal_nan=True)
    else:  # INT16 × scale stored as float32
        np.testing.assert_allclose(back.positions, t.positions, rtol=1e-7, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(back.meta["residuals"], t.meta["residuals"], rtol=1e-6, equal_nan=True)
    assert np.array_equal(back.meta["cameras"], t.meta["cameras"])
    a, b = t.meta["analog"], back.meta["analog"]
    assert b["labels"] == a["labels"] and b["rate"] == pytest.approx(a["rate"])
    np.testing.assert_allclose(b["values"], a["values"], rtol=1e-6, atol=1e-6)
    assert back.meta["warnings"] == []


def test_c3d_y_up_and_metres(tmp_path):
    t = c3d.read(REAL / "c3d/c3dorg_sample00_MAC_Sample_Jump2.c3d")
    out = tmp_path / "y.c3d"
    c3d.write(t, out, units="m", up="Y")
    back = c3d.read(out, up="Y")
    assert back.source_units == "m" and back.source_up == "Y"
    np.testing.assert_allclose(back.positions, t.positions, rtol=1e-6, atol=1e-7)
    with pytest.warns(FrameWarning, match="look Y up.*--up Y"):
        raw = c3d.read(out)  # read as Z up: the file holds (x, z, -y)
    np.testing.assert_allclose(raw.positions[..., 1], t.positions[..., 2], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(raw.positions[..., 2], -t.positions[..., 1], rtol=1e-6, atol=1e-7)


def test_c3d_written_from_trc_and_motion(tmp_path):
    t = trc.read(REAL / "trc/opensim_dataWithBlanksForMissingMarkers.trc", up="Z")
    out = tmp_path / "blanks.c3d"
    save(t, out)
    back = load(out)
    assert np.array_equal(back.missing, t.missing)
    np.testing.assert_allclose(back.positions, t.positions, rtol=1e-6, atol=1e-8, equal_nan=True)
    m = load(REAL / "bvh/bvhpython_test_mocapbank.bvh")
    save(m, tmp_path / "joints.c3d")
    j = load(tmp_path / "joints.c3d")
    assert j.names == m.skeleton.joint_names
    np.testing.assert_allclose(j.positions, m.joint_positions(), rtol=1e-6, atol=1e-6)


def test_motion_saved_as_trc_has_joint_centres(tmp_path):
    m = load(REAL / "bvh/cmu_131_01_3dsmax_scaled_m.bvh")
    save(m, tmp_path / "j.trc")
    t = load(tmp_path / "j.trc")
    assert t.names == m.skeleton.joint_names
    np.testing.assert_allclose(t.positions, m.joint_positions(), atol=1e-9)
    no_ends = trajectories_from_motion(m, end_sites=False)
    assert no_ends.n_markers == m.skeleton.n_joints - len(m.meta["bvh_end_sites"])


# ----------------------------------------------------------------------------------------- MOT
def test_mot_to_mot(tmp_path):
    src = DATA / "opensim/subject01_walk1_ik_reference.mot"
    a = mot.read(src)
    out = tmp_path / "out.mot"
    save(a, out)
    b = load(out)
    assert b.names == a.names and b.in_degrees
    np.testing.assert_allclose(b.values, a.values, atol=1e-9)
    np.testing.assert_allclose(b.times, a.times, atol=1e-9)
    assert np.array_equal(b.is_translation, a.is_translation)
    mot.write(a, out, in_degrees=False)
    c = mot.read(out)
    assert not c.in_degrees
    np.testing.assert_allclose(c.values, a.values, atol=1e-8)
