"""Real files reproduce the values in tests/data/real/expected.json (driven by that file, not retyped).

The expected values are in file units and file axes, so positions are converted back with the
inverse of the reader's conversion before comparing (``p_file = Cᵀ p / s``).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatWarning, FrameWarning
from mocap.io import load, mot
from mocap.io.axes import resolve_units, resolve_up
from mocap.kinematics import joint_positions
from mocap.markers import Trajectories
from mocap.motion import Motion

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"
EXPECTED = json.loads((REAL / "expected.json").read_text())
TOL = 1e-3  # EXPECTED.md: values rounded to 4 decimals; INT16 readers differ by 1.2e-4

C3D = sorted(k for k in EXPECTED if k.startswith("c3d/"))
BVH = sorted(k for k in EXPECTED if k.startswith("bvh/"))
TRC = sorted(k for k in EXPECTED if k.startswith("trc/"))


def test_expected_json_covers_every_real_file():
    on_disk = sorted(str(p.relative_to(REAL)) for sub in ("c3d", "trc", "bvh") for p in (REAL / sub).iterdir())
    assert on_disk == sorted(EXPECTED)
    assert len(C3D) == 8 and len(BVH) == 5 and len(TRC) == 3


def test_copies_are_the_shared_files():
    shared = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"  # ../shared beside the repo
    if not shared.exists():
        pytest.skip(f"{shared} is not beside this checkout (CI and the developers' machines have it)")
    for key in EXPECTED:
        assert (REAL / key).read_bytes() == (shared / key).read_bytes(), key


def file_coordinates(t: Trajectories) -> np.ndarray:
    """Positions back in the file's units and axes, ``(F, M, 3)``."""
    _, s = resolve_units(t.source_units)
    _, C = resolve_up(t.source_up)
    return (t.positions @ C) / s


# ----------------------------------------------------------------------------------------- C3D
@pytest.fixture(scope="module")
def c3d_files():
    """Every POINT as the file lists it (expected.json describes them all, model outputs included)."""
    return {k: load(REAL / k, model_outputs=False) for k in C3D}


@pytest.mark.parametrize("key", C3D)
def test_c3d_model_outputs_are_the_listed_points_apart(key, c3d_files):
    """Markers + model outputs partition the POINTs; each output's values are the file's."""
    every, t = c3d_files[key], load(REAL / key)
    mo = t.model_outputs
    out_names = () if mo is None else mo.names
    assert sorted(t.source_names + out_names) == sorted(every.source_names)
    for n in t.source_names:
        i = every.source_names.index(n)
        np.testing.assert_array_equal(t.positions[:, t.source_names.index(n)], every.positions[:, i])
    if mo is not None:
        raw = file_coordinates(every)
        for k, (n, kind) in enumerate(zip(mo.names, mo.kinds)):
            i = every.source_names.index(n)
            want = every.positions[:, i] if kind == "segment_axis" else raw[:, i]
            np.testing.assert_allclose(mo.values[:, k], want, rtol=1e-12, equal_nan=True)


@pytest.mark.parametrize("key", C3D)
def test_c3d_counts_labels_and_header(key, c3d_files):
    e, t = EXPECTED[key], c3d_files[key]
    assert isinstance(t, Trajectories)
    assert t.n_frames == e["n_frames"]
    assert t.n_markers == e["POINT_USED"]
    assert t.rate == pytest.approx(e["POINT_RATE"])
    assert t.source_units == e["units"]
    assert t.source_up == "Z"
    assert list(t.source_names) == e["labels"][: e["POINT_USED"]]
    assert len(set(t.names)) == t.n_markers
    assert t.meta["storage"] == e["format"]
    assert e["header"]["processor"].startswith(t.meta["processor"])
    h, eh = t.meta["header"], e["header"]
    assert h["parameter_block"] == eh["param_block"]
    assert h["points"] == eh["n_points"]
    assert h["analog_values_per_frame"] == eh["analog_per_frame_total"]
    assert (h["first_frame"], h["last_frame"]) == (eh["first_frame"], eh["last_frame"])
    assert h["max_interp_gap"] == eh["max_interp_gap"]
    assert h["scale"] == pytest.approx(eh["scale"], rel=1e-6)
    assert h["data_block"] == eh["data_start_block"]
    assert h["analog_samples_per_frame"] == eh["analog_samples_per_frame"]
    assert h["frame_rate"] == pytest.approx(eh["frame_rate"])
    assert t.first_frame == eh["first_frame"]
    assert {g for g in e["groups"] if g} <= set(t.meta["groups"])
    assert t.meta["warnings"] == []


@pytest.mark.parametrize("key", C3D)
def test_c3d_invalid_masks_and_gaps(key, c3d_files):
    e, t = EXPECTED[key], c3d_files[key]
    miss = t.missing
    assert int(miss.sum()) == e["invalid_samples"]
    per_marker = miss.sum(axis=0)
    assert int(((per_marker > 0) & (per_marker < t.n_frames)).sum()) == e["markers_with_gaps"]
    assert [t.source_names[m] for m in np.flatnonzero(per_marker == t.n_frames)] == e["markers_never_valid"]
    assert int((~miss).all(axis=1).sum()) == e["frames_with_all_markers_valid"]
    raw = file_coordinates(t)
    zero = (~miss) & np.all(raw == 0.0, axis=-1)
    assert int(zero.sum()) == e["exact_zero_xyz_samples"]
    assert int(zero.all(axis=1).sum()) == e["frames_all_points_zero"]


@pytest.mark.parametrize("key", C3D)
def test_c3d_sampled_coordinates(key, c3d_files):
    e, t = EXPECTED[key], c3d_files[key]
    raw = file_coordinates(t)
    for where, xyz in e["samples_0based_frame"].items():
        frame, label = where.split("/")
        f, m = int(frame.removeprefix("frame")), t.source_names.index(label)
        want = np.array([np.nan if v is None else v for v in xyz])
        np.testing.assert_allclose(raw[f, m], want, atol=TOL, equal_nan=True, err_msg=where)
    f0 = e["marker0_first_valid_frame_0based"]
    assert int(np.argmax(~t.missing[:, 0])) == f0
    np.testing.assert_allclose(raw[f0, 0], e["marker0_first_valid_xyz"], atol=TOL)
    valid = ~t.missing
    np.testing.assert_allclose(raw[valid].mean(axis=0), e["mean_xyz_all_valid"], atol=TOL)


@pytest.mark.parametrize("key", C3D)
def test_c3d_analog(key, c3d_files):
    e, t = EXPECTED[key], c3d_files[key]
    a = t.meta["analog"]
    used = e["ANALOG_USED"]
    assert len(a["labels"]) == used
    assert list(a["labels"]) == e["analog_labels"][:used]
    assert a["rate"] == pytest.approx(e["ANALOG_RATE"])
    assert a["values"].shape == (e["analog_samples_total"], used)
    np.testing.assert_allclose(a["values"][:3, 0], e["analog_ch0_first3"], atol=1e-4, rtol=1e-5)
    np.testing.assert_allclose(a["values"][:3, used - 1], e["analog_chlast_first3"], atol=1e-4, rtol=1e-5)
    assert set(e["analog_units"]) <= set(a["units"])


@pytest.mark.parametrize("key", C3D)
def test_c3d_numpy_engine_equals_pyc3d_read_frames(key):
    """The vectorised decoder reproduces ``c3d.Reader.read_frames`` sample for sample."""
    fast = load(REAL / key)
    ref = load(REAL / key, engine="py-c3d")
    assert np.array_equal(fast.missing, ref.missing)
    # py-c3d keeps INT16 coordinates in float32; the vectorised path keeps float64
    np.testing.assert_allclose(fast.positions, ref.positions, rtol=1e-6, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(fast.meta["residuals"], ref.meta["residuals"], rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(fast.meta["analog"]["values"], ref.meta["analog"]["values"], rtol=1e-6, atol=1e-9)


def test_eb015_triplet_loads_identically(c3d_files):
    """Intel INT16, MIPS float and DEC float copies of C3D.org sample 01 hold the same data."""
    pi, sr, vr = (c3d_files[f"c3d/c3dorg_sample01_Eb015{x}.c3d"] for x in ("pi", "sr", "vr"))
    assert (pi.meta["processor"], sr.meta["processor"], vr.meta["processor"]) == ("Intel", "MIPS", "DEC")
    for other in (sr, vr):
        assert other.n_frames == pi.n_frames == 450
        assert other.source_names == pi.source_names
        assert np.array_equal(other.missing, pi.missing)
        assert int(other.missing.sum()) == 226
        # INT16 × scale against float32: within a float32 rounding of the millimetre values
        np.testing.assert_allclose(other.positions, pi.positions, atol=2e-7, equal_nan=True)
        np.testing.assert_allclose(other.meta["analog"]["values"], pi.meta["analog"]["values"], rtol=1e-6,
                                   atol=1e-5)
    assert np.array_equal(sr.positions, vr.positions, equal_nan=True)
    assert np.array_equal(sr.meta["analog"]["values"], vr.meta["analog"]["values"])


def test_walking5_c3d_matches_its_trc_exports(c3d_files):
    """The OpenSim TRCs were exported from walking5.c3d in the same (Z-up) lab axes."""
    c = c3d_files["c3d/opensim_walking5.c3d"]
    with pytest.warns(FormatWarning, match=r"DataRate says 250 Hz but the Time column steps by 0.04 s \(25 Hz\)"):
        dec = load(REAL / "trc/opensim_std_walking5_markers.trc", up="Z")
    idx = list(range(0, 1101, 10)) + [1102]
    assert dec.n_frames == len(idx) and dec.names == c.names
    assert dec.rate == pytest.approx(c.rate / 10)  # decimated by 10 without updating DataRate
    np.testing.assert_allclose(dec.positions, c.positions[idx], atol=0.05e-3, equal_nan=True)
    assert np.array_equal(dec.missing, c.missing[idx])
    np.testing.assert_allclose(dec.meta["times"], np.array(idx) / c.rate, atol=1e-9)
    blanks = load(REAL / "trc/opensim_dataWithBlanksForMissingMarkers.trc", up="Z")
    assert blanks.n_frames == 464
    np.testing.assert_allclose(blanks.positions, c.positions[:464], atol=1e-5 * 1e-3, equal_nan=True)
    assert np.array_equal(blanks.missing, c.missing[:464])


# ----------------------------------------------------------------------------------------- BVH
@pytest.fixture(scope="module")
def bvh_files():
    return {k: load(REAL / k) for k in BVH}


def file_values(m: Motion) -> np.ndarray:
    """``q`` back in file units: degrees and the file's length unit, ``(F, D)``."""
    _, s = resolve_units(m.meta["source_units"])
    rot = m.skeleton.dof_is_rotation
    return np.where(rot, np.rad2deg(m.q), m.q / s)


def file_positions(m: Motion, positions: np.ndarray) -> np.ndarray:
    _, s = resolve_units(m.meta["source_units"])
    _, C = resolve_up(m.meta["source_up"])
    return (positions @ C) / s


@pytest.mark.parametrize("key", BVH)
def test_bvh_structure(key, bvh_files):
    e, m = EXPECTED[key], bvh_files[key]
    sk = m.skeleton
    ends = m.meta["bvh_end_sites"]
    joints = [n for n in sk.joint_names if n not in ends]
    assert joints == e["joint_names"]
    assert len(joints) == e["n_joints"] and len(ends) == e["n_end_sites"]
    assert [sk.joint_names[sk.parents[sk.joint_index(n)]] for n in ends] == e["end_site_parents"]
    assert sk.n_dofs == e["n_channels"]
    assert sk.joint_names[0] == e["root"]
    assert [d.name.removeprefix(e["root"] + "_") for d in sk.joint_dofs[0]] == e["root_channels"]
    orders: dict[str, int] = {}
    for _j, dofs in enumerate(sk.joint_dofs):
        letters = "".join(d.name[-9] for d in dofs if d.kind == "rotation")
        if letters:
            orders[letters] = orders.get(letters, 0) + 1
    assert orders == e["rotation_orders"]
    with_pos = [sk.joint_names[j] for j in range(1, sk.n_joints)
                if any(d.kind == "translation" for d in sk.joint_dofs[j])]
    assert with_pos == e["nonroot_joints_with_position_channels"]
    leaves = [n for n in joints if not sk.children(sk.joint_index(n))]
    assert leaves == e["leaf_joints_without_end_site"]
    assert e["values_per_line"] == [sk.n_dofs]
    root_offset = file_positions(m, np.asarray(m.meta["bvh_offsets"][e["root"]]))
    np.testing.assert_allclose(root_offset, e["root_offset"], atol=TOL)
    assert m.n_frames == e["frames_declared"] == e["frame_lines"]
    assert m.rate == pytest.approx(e["fps"], rel=1e-4)
    assert m.rate == pytest.approx(1.0 / float(e["frame_time"]), rel=1e-12)
    assert (b"\r\n" in (REAL / key).read_bytes()) == e["crlf"]


@pytest.mark.parametrize("key", BVH)
def test_bvh_channel_values(key, bvh_files):
    e, m = EXPECTED[key], bvh_files[key]
    v = file_values(m)
    np.testing.assert_allclose(v[0, :6], e["frame0_first6"], atol=TOL)
    np.testing.assert_allclose(v[-1, :6], e["frame_last_first6"], atol=TOL)
    assert v.sum() == pytest.approx(e["sum_all_values"], abs=1e-2)
    assert v[:, 0].sum() == pytest.approx(e["root_channel0_sum"], abs=1e-3)


@pytest.mark.parametrize("key", BVH)
def test_bvh_forward_kinematics_replace(key, bvh_files):
    """FK joint positions (REPLACE convention, file units, Y up) at the listed frames."""
    e, m = EXPECTED[key], bvh_files[key]
    P = file_positions(m, m.joint_positions())
    zero_offset = not np.any(e["root_offset"])
    checks = {0: e.get("fk_frame0_replace") or (e["fk_frame0_add"] if zero_offset else None),
              m.n_frames - 1: e.get("fk_lastframe_replace") or (e["fk_lastframe_add"] if zero_offset else None),
              e["mid_frame_index"]: e["fk_midframe_replace"]}
    for frame, joints in checks.items():
        assert joints is not None
        for name, xyz in joints.items():
            np.testing.assert_allclose(P[frame, m.skeleton.joint_index(name)], xyz, atol=TOL,
                                       err_msg=f"{name} at frame {frame}")
    rest = file_positions(m, joint_positions(m.skeleton, m.skeleton.zero_pose(1))[0])
    np.testing.assert_allclose(np.ptp(rest, axis=0), e["rest_pose_extent_xyz"], atol=TOL)


def test_bvh_root_offset_add_reproduces_the_add_convention():
    key = "bvh/animdrawings_rokoko_jesse_dance.bvh"
    e = EXPECTED[key]
    m = load(REAL / key, root_offset="add")
    P = file_positions(m, m.joint_positions())
    for frame, joints in ((0, e["fk_frame0_add"]), (m.n_frames - 1, e["fk_lastframe_add"])):
        for name, xyz in joints.items():
            np.testing.assert_allclose(P[frame, m.skeleton.joint_index(name)], xyz, atol=TOL)


def test_bvh_replace_puts_the_rokoko_dancer_on_the_floor(bvh_files):
    """The module docstring's reason for REPLACE: ADD lifts this dancer 94 cm off the floor."""
    key = "bvh/animdrawings_rokoko_jesse_dance.bvh"
    lowest = bvh_files[key].joint_positions()[..., 2].min(axis=1)  # per frame, metres, Z up
    assert lowest.min() == pytest.approx(0.0, abs=0.02)
    assert np.percentile(lowest, 10) < 0.1
    added = load(REAL / key, root_offset="add").joint_positions()[..., 2].min(axis=1)
    np.testing.assert_allclose(added - lowest, 0.94, atol=1e-9)


@pytest.mark.parametrize("key", BVH)
def test_bvh_units_guess(key, bvh_files):
    e, m = EXPECTED[key], bvh_files[key]
    size = max(e["rest_pose_extent_xyz"])
    assert m.meta["units_guess"]["rest_size"] == pytest.approx(size, abs=TOL)
    # a human figure's height decides (mocap.frame_guess): the CMU conversion's 1/0.45 inch is found
    want = {"bvh/cmu_12_01_walk_cgspeed.bvh": f"{0.0254 / 0.45:.12g}"}.get(key, "m" if 0.3 <= size <= 3 else "cm")
    assert m.meta["source_units"] == want


def test_bvh_explicit_units_and_up():
    key = "bvh/cmu_12_01_walk_cgspeed.bvh"
    cmu = 0.0254 / 0.45
    m = load(REAL / key, units=cmu)
    assert float(m.meta["source_units"]) == pytest.approx(cmu, rel=1e-11) and m.meta["units_guess"] is None
    height = np.ptp(m.joint_positions()[0, :, 2])
    assert 1.2 < height < 1.9  # a person, in metres, Z up
    with pytest.warns(FrameWarning) as said:  # read wrong on purpose (units and up): the data say so
        z = load(REAL / key, units="cm", up="Z")
    assert any("look Y up" in str(w.message) for w in said) and any("--units cmu" in str(w.message) for w in said)
    assert z.meta["source_up"] == "Z"
    np.testing.assert_allclose(z.joint_positions()[0], file_positions(m, m.joint_positions()[0]) * 0.01, atol=1e-12)


# ----------------------------------------------------------------------------------------- TRC
#: OpenSim's walking5 data are Z up although a TRC is read Y up by default (tests/test_frame_guess.py)
Z_UP_TRC = ("trc/opensim_std_walking5_markers.trc", "trc/opensim_dataWithBlanksForMissingMarkers.trc")


@pytest.mark.parametrize("key", TRC)
def test_trc_header_names_and_samples(key):
    e = EXPECTED[key]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = load(REAL / key)
    assert t.meta["header"] == e["header"]
    rate = float(e["header"]["DataRate"])
    step = float(np.median(np.diff(t.meta["times"])))
    frame = [w for w in caught if isinstance(w.message, FrameWarning)]  # Z-up data in a Y-up TRC
    assert len(frame) == (key in Z_UP_TRC), [str(w.message) for w in frame]
    caught = [w for w in caught if not isinstance(w.message, FrameWarning)]
    if abs(step * rate - 1) > 0.05:  # a time column that disagrees with DataRate decides, with a warning
        assert t.rate == pytest.approx(1 / step)
        assert [type(w.message) for w in caught] == [FormatWarning]
        assert f"DataRate says {rate:g} Hz" in str(caught[0].message)
    else:
        assert t.rate == pytest.approx(rate) and not caught
    assert (t.source_units, t.source_up) == (e["header"]["Units"], "Y")
    assert t.n_markers == e["n_markers_named"]
    assert list(t.source_names) == e["markers_all"]
    assert list(t.source_names[:10]) == e["markers_first10"]
    assert t.n_frames == e["n_data_rows"]
    assert t.n_frames * t.n_markers == e["marker_samples_total"]
    assert int(t.missing.sum()) == e["marker_samples_blank"] + e["marker_samples_nan_token"]
    assert int(t.missing.any(axis=0).sum()) == e["markers_with_any_missing"]
    raw = file_coordinates(t)

    def tokens(xs):
        return [float(x) if x not in ("", "NaN") else np.nan for x in xs]

    np.testing.assert_allclose(raw[0, 0], tokens(e["first_row_marker0"]), atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(raw[-1, -1], tokens(e["last_row_marker_last"]), atol=1e-9, equal_nan=True)
    frames, times = t.meta["frame_numbers"], t.meta["times"]
    assert [frames[0], times[0]] == [float(x) for x in e["first_row_frame_time"]]
    assert [frames[-1], times[-1]] == [float(x) for x in e["last_row_frame_time"]]
    assert t.first_frame == int(e["first_row_frame_time"][0])
    assert [times[0], times[-1]] == pytest.approx(e["time_span"])
    assert sorted(set(np.round(np.diff(times), 3))) == pytest.approx(e["time_step_values"])
    assert t.meta["uniform_times"] == (len(e["time_step_values"]) == 1 or np.ptp(e["time_step_values"]) < 0.5 / t.rate)


def test_opensim_trcs_load():
    walk = load(DATA / "opensim/subject01_walk1.trc")
    same = load(REAL / "trc/opensim_subject01_walk1.trc")
    assert np.array_equal(walk.positions, same.positions)
    static = load(DATA / "opensim/subject01_static.trc")
    assert (static.n_frames, static.n_markers, static.rate) == (300, 49, 60.0)
    assert not static.missing.any()
    # OpenSim is Y up: the markers stand above the floor, heads ~1.7 m up
    assert static.positions[..., 2].min() > -0.05 and 1.5 < static.positions[..., 2].max() < 2.0
    assert hashlib.sha256((DATA / "opensim/subject01_walk1.trc").read_bytes()).hexdigest().startswith("b7ff1d0f")


# ----------------------------------------------------------------------------------------- MOT
def test_opensim_mot_reference():
    table = load(DATA / "opensim/subject01_walk1_ik_reference.mot")
    assert isinstance(table, mot.CoordinateTable)
    assert table.n_frames == 73 and len(table.names) == 23
    assert table.names[:4] == ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx")
    assert table.times[0] == pytest.approx(0.4) and table.times[-1] == pytest.approx(1.6)
    assert table.rate == pytest.approx(60.0, rel=1e-6)
    assert table.in_degrees
    assert list(np.array(table.names)[table.is_translation]) == ["pelvis_tx", "pelvis_ty", "pelvis_tz"]
    assert table.column("pelvis_tilt")[0] == pytest.approx(np.deg2rad(4.84455933))
    assert table.column("pelvis_tx")[0] == pytest.approx(0.60102028)
    assert table.column("knee_angle_r")[0] == pytest.approx(np.deg2rad(-54.91982332))
