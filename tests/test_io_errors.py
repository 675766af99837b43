"""Bad input: every problem is one FormatError naming the file and the place; options are checked."""

from __future__ import annotations

import struct
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import mocap.io
from mocap.errors import FormatError, FormatWarning, FrameWarning, SpecificationError
from mocap.io import (
    bvh,
    c3d,
    fuzzing,
    fuzzing_gltf,
    gltf_buffers,
    gltf_container,
    gltf_read,
    gltf_validate,
    load,
    mot,
    parse_bytes,
    save,
    trc,
)
from mocap.markers import Trajectories

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"
WALK_C3D = REAL / "c3d/opensim_walking5.c3d"
WALK_TRC = REAL / "trc/opensim_subject01_walk1.trc"
SMALL_BVH = REAL / "bvh/bvhpython_test_mocapbank.bvh"


def raises_at(data: bytes, ext: str, place: str | None = None, *, match: str | None = None, **options) -> FormatError:
    with pytest.raises(FormatError) as info:
        parse_bytes(data, ext, source=f"bad{ext}", **options)
    err = info.value
    assert err.path == Path(f"bad{ext}")
    assert err.place, str(err)
    assert str(err).startswith(f"bad{ext}, {err.place}: ")
    if place is not None:
        assert err.place.startswith(place), str(err)
    if match is not None:
        assert match in err.problem, str(err)
    return err


def test_all_names_exist():
    for name in mocap.io.__all__:
        assert hasattr(mocap.io, name), name
    for module in (bvh, c3d, mot, trc, gltf_read, gltf_container, gltf_validate, gltf_buffers, fuzzing, fuzzing_gltf):
        for name in module.__all__:
            assert hasattr(module, name), (module.__name__, name)


# ----------------------------------------------------------------------------------------- files
def test_missing_file_unknown_extension_and_directory(tmp_path):
    with pytest.raises(FormatError) as info:
        load(tmp_path / "nope.c3d")
    assert info.value.place == "file" and "nope.c3d" in str(info.value)
    with pytest.raises(FormatError, match="unknown extension '.xyz'"):
        load(tmp_path / "capture.xyz")
    (tmp_path / "dir.bvh").mkdir()
    with pytest.raises(FormatError, match="directory"):
        load(tmp_path / "dir.bvh")
    with pytest.raises(FormatError, match="unknown extension"):
        save(Trajectories(("a",), np.zeros((1, 1, 3)), 10.0), tmp_path / "out.fbx")


@pytest.mark.parametrize("ext", [".c3d", ".trc", ".bvh", ".mot"])
def test_empty_files(ext, tmp_path):
    raises_at(b"", ext)
    raises_at(b"\n\n  \n", ext)
    (tmp_path / f"empty{ext}").write_bytes(b"")
    with pytest.raises(FormatError) as info:
        load(tmp_path / f"empty{ext}")
    assert str(info.value).startswith(f"empty{ext}, ")


@pytest.mark.parametrize("path", [WALK_C3D, WALK_TRC, SMALL_BVH, DATA / "opensim/subject01_walk1_ik_reference.mot"])
def test_truncations(path):
    data = path.read_bytes()
    for cut in (1, 100, 511, 600, len(data) // 3, len(data) // 2, len(data) - 600):
        if path.suffix == ".c3d" and cut == len(data) - 600:
            continue  # the last frame missing is read with a warning (test_c3d_short_data_section_...)
        raises_at(data[:cut], path.suffix)


def test_c3d_short_data_section_reads_the_whole_frames_and_warns():
    data = WALK_C3D.read_bytes()
    full = c3d.parse(data)
    with pytest.warns(FormatWarning, match=r"says 1103.*holds 1102 whole frames; read 1102"):
        short = parse_bytes(data[:-600], ".c3d", source="short.c3d")
    assert short.n_frames == full.n_frames - 1
    np.testing.assert_array_equal(short.positions, full.positions[:-1])


def test_bad_options():
    data = SMALL_BVH.read_bytes()
    with pytest.raises(SpecificationError, match="unsupported up axis"):
        bvh.parse(data, up="W")
    with pytest.raises(SpecificationError, match="unknown length unit 'furlong'"):
        bvh.parse(data, units="furlong")
    with pytest.raises(SpecificationError, match="root_offset"):
        bvh.parse(data, root_offset="sideways")
    with pytest.raises(SpecificationError, match="engine"):
        c3d.parse(WALK_C3D.read_bytes(), engine="ezc3d")
    with pytest.raises(SpecificationError):
        c3d.parse(WALK_C3D.read_bytes(), units=-1.0)
    with pytest.raises(SpecificationError, match="cannot save a Trajectories as .bvh"):
        save(Trajectories(("a",), np.zeros((1, 1, 3)), 10.0), "x.bvh")


# ----------------------------------------------------------------------------------------- C3D
def _params(data: bytes) -> dict[str, tuple[int, int, list[int]]]:
    """``GROUP:NAME -> (offset of its data, bytes per element, dimensions)`` of an Intel file."""
    start = (data[0] - 1) * 512
    pos, end = start + 4, start + data[start + 2] * 512
    groups, found = {}, {}
    while pos < end:
        nchars, gid = struct.unpack_from("bb", data, pos)
        if nchars == 0 or gid == 0:
            break
        name = data[pos + 2:pos + 2 + abs(nchars)].decode()
        (off,) = struct.unpack_from("<h", data, pos + 2 + abs(nchars))
        body = pos + 4 + abs(nchars)
        if gid < 0:
            groups[-gid] = name
        else:
            bpe, nd = struct.unpack_from("bB", data, body)
            found[(gid, name)] = (body + 2 + nd, bpe, list(data[body + 2:body + 2 + nd]))
        if off == 0:
            break
        pos = pos + 2 + abs(nchars) + off
    return {f"{groups[g]}:{n}": v for (g, n), v in found.items()}


def _patch(data: bytes, offset: int, new: bytes) -> bytes:
    return data[:offset] + new + data[offset + len(new):]


def test_c3d_not_c3d_and_bad_processor():
    data = WALK_C3D.read_bytes()
    raises_at(b"x" * 600, ".c3d", "header (block 1), byte 2", match="not a C3D file")
    raises_at(REAL.joinpath("trc/opensim_subject01_walk1.trc").read_bytes(), ".c3d", match="not a C3D file")
    proc = (data[0] - 1) * 512 + 3
    raises_at(_patch(data, proc, b"\x07"), ".c3d", "parameter section", match="processor type 7")
    raises_at(_patch(data, 0, b"\x01"), ".c3d", "header (block 1), byte 1", match="block 2 or later")
    raises_at(_patch(data[:5000], 0, b"\xff"), ".c3d", "header (block 1), byte 1", match="outside the file")
    raises_at(_patch(data, (data[0] - 1) * 512 + 2, b"\xff"), ".c3d", match="overlaps the data")
    raises_at(_patch(data[:20000], (data[0] - 1) * 512 + 2, b"\xff"), ".c3d", match="claims 255 blocks")


def test_c3d_header_declaring_more_frames_than_the_file_holds_is_refused_without_allocating():
    data = WALK_C3D.read_bytes()
    p = _params(data)
    frames, trial = p["POINT:FRAMES"][0], p["TRIAL:ACTUAL_END_FIELD"][0]
    inflated = _patch(_patch(data, 8, struct.pack("<H", 65535)), frames, struct.pack("<H", 65535))
    # TRIAL:ACTUAL_END_FIELD still says 1103 and the data section holds 1103 frames: read them, warn
    with pytest.warns(FormatWarning, match=r"header frames 1-65535 says 65535.*holds 1103 frames; read 1103"):
        assert parse_bytes(inflated, ".c3d").n_frames == 1103
    inflated = _patch(inflated, trial, struct.pack("<HH", 65535, 0))
    tracemalloc.start()
    t0 = time.perf_counter()
    err = raises_at(inflated, ".c3d", "data section", match="65535 frames")
    elapsed = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert "the file has 1136128" in err.problem
    assert elapsed < 1.0 and peak < 30e6  # 65535 frames would be 67 MB of floats


def test_c3d_parameter_problems_name_the_parameter():
    data = WALK_C3D.read_bytes()
    p = _params(data)
    off, bpe, dims = p["POINT:LABELS"]
    # dimensions claiming more bytes than the record holds
    bad = _patch(data, off - 1, bytes([255]))
    raises_at(bad, ".c3d", "parameter POINT:LABELS", match="need")
    off, _, _ = p["POINT:RATE"]
    with pytest.warns(FormatWarning, match="POINT:RATE is 0.0; the header's frame rate 250 Hz is used"):
        assert parse_bytes(_patch(data, off, struct.pack("<f", 0.0)), ".c3d").rate == 250.0
    off, _, dims = p["POINT:UNITS"]
    raises_at(_patch(data, off, b"xx"[: dims[0]]), ".c3d", "parameter POINT:UNITS", match="unknown length unit")
    used_off, _, _ = p["POINT:USED"]
    # POINT:USED 41 against the header's 40: the data section holds 40 points, so 40 are read
    with pytest.warns(FormatWarning, match=r"header word 2 says 40, POINT:USED says 41.*read 40"):
        assert parse_bytes(_patch(data, used_off, struct.pack("<H", 41)), ".c3d").n_markers == 40
    # and when no stated count fits the bytes, it is refused naming the data section
    raises_at(_patch(_patch(data, used_off, struct.pack("<H", 41)), 2, struct.pack("<H", 41)), ".c3d",
              "data section", match="the file has")


def test_c3d_units_override_and_options():
    with pytest.warns(FrameWarning, match="--units m"):  # the file is in metres, as the data show
        t = c3d.read(REAL / "c3d/c3dorg_sample00_IST_Gait_with_EMG.c3d", units="mm", analog=False)
    ref = c3d.read(REAL / "c3d/c3dorg_sample00_IST_Gait_with_EMG.c3d")
    assert t.source_units == "mm" and "analog" not in t.meta
    np.testing.assert_allclose(t.positions * 1000, ref.positions, equal_nan=True)
    vicon = c3d.read(REAL / "c3d/c3dorg_sample23_Vicon_analysis.c3d", zero_is_missing=True, model_outputs=False)
    assert int(vicon.missing.sum()) == 26851  # Vicon's exact-zero gaps, over all 89 POINTs
    markers = c3d.read(REAL / "c3d/c3dorg_sample23_Vicon_analysis.c3d", zero_is_missing=True)
    keep = [vicon.source_names.index(n) for n in markers.source_names]
    assert np.array_equal(markers.missing, vicon.missing[:, keep])  # model outputs keep their zeros


def test_c3d_write_refuses_what_c3d_cannot_hold(tmp_path):
    with pytest.raises(FormatError, match="at least one frame"):
        c3d.write(Trajectories(("a",), np.zeros((0, 1, 3)), 10.0), tmp_path / "x.c3d")
    many = Trajectories(tuple(f"m{i}" for i in range(300)), np.zeros((2, 300, 3)), 10.0)
    with pytest.raises(FormatError, match="255"):
        c3d.write(many, tmp_path / "x.c3d")
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------------------- BVH
TINY = b"""HIERARCHY
ROOT mixamorig:Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Left Leg
  {
    OFFSET 10 -40 0
    CHANNELS 4 Xrotation Yposition Yrotation Zrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
  JOINT Hips_End
  {
    OFFSET 0 10 0
    CHANNELS 0
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: .0083333
1 90 2 0 0 0 0 -40 0 0
1 90 2 90 0 0 45 -30 0 0
"""


def test_bvh_tiny_file_with_mixed_orders_position_channels_colons_spaces_and_crlf():
    for data in (TINY, TINY.replace(b"\n", b"\r\n")):
        m = bvh.parse(data, units="cm")
        sk = m.skeleton
        assert sk.joint_names == ("mixamorig:Hips", "Left Leg", "Left Leg_End", "Hips_End", "Hips_End_End")
        assert m.meta["bvh_end_sites"] == ("Left Leg_End", "Hips_End_End")
        assert [d.name for d in sk.joint_dofs[1]] == ["Left Leg_Xrotation", "Left Leg_Yposition",
                                                      "Left Leg_Yrotation", "Left Leg_Zrotation"]
        assert m.rate == pytest.approx(1 / 0.0083333)
        # REPLACE on the non-root joint with a position channel: its offset becomes (0, channel, 0)
        assert set(m.meta["bvh_offsets"]) == {"mixamorig:Hips", "Left Leg"}
        P = m.joint_positions() / 0.01  # cm, Z up
        np.testing.assert_allclose(P[0, 0], [1, -2, 90])
        np.testing.assert_allclose(P[0, 1], [1, -2, 50])  # x offset 10 replaced by 0, y = -40
        np.testing.assert_allclose(P[0, 2], [1, -2, 10])
        # frame 1: the root turned 90° about the file's Z, which swings the leg's (0, -30, 0) to (30, 0, 0)
        np.testing.assert_allclose(P[1, 1], [31, -2, 90], atol=1e-9)
        text = bvh.to_text(m)
        assert "JOINT Left_Leg\n" in text and "OFFSET 10.000000 -40.000000 0.000000" in text
        back = bvh.parse(text.encode(), units="cm")
        assert back.skeleton.joint_names[1] == "Left_Leg"  # written without spaces, for other readers
        np.testing.assert_allclose(back.joint_positions(), m.joint_positions(), atol=1e-9)


def test_bvh_add_convention_on_the_tiny_file():
    m = bvh.parse(TINY, units="cm", root_offset="add")
    P = m.joint_positions() / 0.01
    np.testing.assert_allclose(P[0, 0], [1, -2, 180])
    assert m.meta["bvh_offsets"] == {}


@pytest.mark.parametrize("old,new,line,match", [
    (b"Frames: 2", b"Frames: 1000000000000", 26, "MOTION section holds 2 lines"),
    (b"Frames: 2", b"Frames: 3", 26, "holds 2 lines"),
    (b"Frames: 2", b"Frames: two", 26, "whole number"),
    (b"Frame Time: .0083333", b"Frame Time: 0", 27, "positive"),
    (b"Frame Time: .0083333", b"Frame Time: x", 27, "expected a number"),
    (b"1 90 2 90 0 0 45 -30 0 0", b"1 90 2 90 0 0 45 -30 0", 29, "expected 10 values"),
    (b"1 90 2 90 0 0 45 -30 0 0", b"1 90 2 90 0 0 45 -30 0 x", 29, "value 10"),
    (b"1 90 2 90 0 0 45 -30 0 0", b"1 90 2 90 0 0 45 -30 0 nan", 29, "not a finite number"),
    (b"CHANNELS 4 Xrotation", b"CHANNELS 4 Qrotation", 9, "not one of Xposition"),
    (b"CHANNELS 4 Xrotation Yposition", b"CHANNELS 4 Xrotation Xrotation", 9, "twice"),
    (b"CHANNELS 4", b"CHANNELS 999", 9, "more than 64"),
    (b"OFFSET 10 -40 0", b"OFFSET 10 nan 0", 8, "finite number"),
    (b"OFFSET 10 -40 0", b"OFFSET 10 -40", 9, "expected a number"),
    (b"JOINT Hips_End", b"JOINT Left Leg", 15, "used twice"),
    (b"  }\n}\nMOTION", b"  }\nMOTION", 23, "not closed"),
    (b"HIERARCHY", b"HIERARCH", 1, "expected HIERARCHY"),
    (b"End Site\n    {", b"End Sight\n    {", 10, "expected 'End Site {'"),
    (b"MOTION", b"MOTON", 29, "no MOTION"),
])
def test_bvh_errors_name_the_line(old, new, line, match):
    data = TINY.replace(old, new, 1)
    assert data != TINY
    err = raises_at(data, ".bvh", match=match)
    assert err.place == f"line {line}", str(err)


def test_bvh_huge_frame_count_is_refused_without_allocating():
    data = SMALL_BVH.read_bytes().replace(b"Frames:\t455", b"Frames:\t455000000000")
    tracemalloc.start()
    raises_at(data, ".bvh", "line 118", match="'Frames: 455000000000' but the MOTION section holds 455")
    assert tracemalloc.get_traced_memory()[1] < 30e6
    tracemalloc.stop()


def test_bvh_deep_nesting_is_not_recursive():
    depth = 5000
    parts = [b"HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n"]
    parts += [b"JOINT j%d\n{\nOFFSET 0 1 0\n" % k for k in range(depth)]
    parts += [b"}\n" * (depth + 1), b"MOTION\nFrames: 1\nFrame Time: 0.1\n0\n"]
    m = bvh.parse(b"".join(parts), units="cm")
    assert m.skeleton.n_joints == depth + 1
    raises_at(b"".join(parts[:-2]) + b"}\n" * depth + b"MOTION\nFrames: 1\nFrame Time: 0.1\n0\n", ".bvh",
              match="not closed")


# ----------------------------------------------------------------------------------------- TRC
def _trc_lines() -> list[str]:
    return WALK_TRC.read_text().splitlines()


@pytest.mark.parametrize("value", ["152", "99999999999", "0"])
def test_trc_numframes_disagreeing_with_the_rows_reads_the_rows_and_warns(value):
    """OpenSim goes by the rows; so does the reader, naming both counts."""
    lines = _trc_lines()
    lines[2] = lines[2].replace("       151", value, 1)
    with pytest.warns(FormatWarning, match=f"line 3: NumFrames says {value} but the file holds 151 data rows"):
        t = trc.parse(("\n".join(lines) + "\n").encode(), source="bad.trc")
    assert t.n_frames == 151
    np.testing.assert_array_equal(t.positions, trc.read(WALK_TRC).positions)


@pytest.mark.parametrize("edit,place,match", [
    # a name missing from the name row while NumMarkers and the rows say 41 (NumMarkers alone off: a warning)
    (lambda L: L.__setitem__(3, "\t".join(L[3].split("\t")[:2] + L[3].split("\t")[5:])), "line 4",
     "NumMarkers is 41 but the name row has 40 names"),
    (lambda L: L.__setitem__(2, L[2].replace("\tmm\t", "\tfurlong\t", 1)), "line 3", "Units: unknown length unit"),
    (lambda L: L.__setitem__(1, L[1].replace("DataRate", "Rate")), "line 2", "header lacks DataRate"),
    (lambda L: L.__setitem__(2, L[2].replace("60.00", "-60", 1)), "line 3", "DataRate must be positive"),
    (lambda L: L.__setitem__(0, "Hello"), "line 1", "not a TRC file"),
    (lambda L: L.__setitem__(10, "\t".join(L[10].split("\t")[:90])), "line 11", "expected 125 fields"),
    (lambda L: L.__setitem__(10, L[10] + "\t1.0"), "line 11", "more than 125 fields"),
    (lambda L: L.__setitem__(10, L[10].replace("\t", "\tabc", 3)), "line 11", "expected a number"),
    (lambda L: L.__setitem__(10, L[10].replace("\t", "\tinf\t", 1)), "line 11", None),
    (lambda L: L.__setitem__(20, "\t".join(["x"] + L[20].split("\t")[1:])), "line 21", "Frame#"),
])
def test_trc_errors_name_the_line(edit, place, match):
    lines = _trc_lines()
    edit(lines)
    raises_at(("\n".join(lines) + "\n").encode(), ".trc", place, match=match)


def test_trc_whitespace_separated_and_units_override():
    lines = _trc_lines()
    spaced = "\n".join(" ".join(x for x in ln.split("\t") if x.strip()) for ln in lines[:4])
    spaced += "\n" + "\n".join(" ".join(ln.split()) for ln in lines[4:]) + "\n"
    a = trc.parse(spaced.encode())
    b = trc.read(WALK_TRC)
    np.testing.assert_allclose(a.positions, b.positions)
    with pytest.warns(FrameWarning):  # cm and Z up are both wrong for this file, and the data say so
        c = trc.read(WALK_TRC, units="cm", up="Z")
    assert (c.source_units, c.source_up) == ("cm", "Z")
    np.testing.assert_allclose(c.positions[..., 0], b.positions[..., 0] * 10)
    with pytest.warns(FormatWarning, match="Time column"):
        auto = trc.read(REAL / "trc/opensim_std_walking5_markers.trc", up="auto")
    assert auto.source_up == "Z" and auto.meta["up_guess"] == "Z"


# ----------------------------------------------------------------------------------------- MOT
MOT = DATA / "opensim/subject01_walk1_ik_reference.mot"


@pytest.mark.parametrize("old,new,match", [
    (b"nRows=73", b"nRows=74", "nRows=74 but the file holds 73"),
    (b"nRows=73", b"nRows=7300000000", "nRows=7300000000"),
    (b"nColumns=24", b"nColumns=25", "nColumns=25"),
    (b"endheader", b"endhead", "no 'endheader'"),
    (b"inDegrees=yes", b"inDegrees=maybe", "yes or no"),
    (b"time\t", b"tame\t", "first column must be 'time'"),
])
def test_mot_errors(old, new, match):
    data = MOT.read_bytes().replace(old, new, 1)
    raises_at(data, ".mot", match=match)


def tiny_mot(times) -> bytes:
    head = f"Coordinates\nversion=1\nnRows={len(times)}\nnColumns=2\ninDegrees=yes\nendheader\ntime\tknee\n"
    return (head + "".join(f"{t}\t1.0\n" for t in times)).encode()  # data from line 8


@pytest.mark.parametrize("times, line, match", [
    ([0, 1e308], 9, "column 'time'"), ([-1e308, 1e308], 8, "column 'time'"), ([1e308], 8, "within"),
    ([-1e308, 0], 8, "column 'time'"), ([0, "nan"], 9, "not a finite number"), ([0, "-inf"], 9, "finite"),
    ([0, 1e-320], 9, "time steps too small"), ([0, 1, 1], 10, "does not increase"),
])
def test_mot_extreme_times_name_the_file_and_line(times, line, match):
    assert mot.parse(tiny_mot([0, 0.5, 1])).rate == 2.0
    err = raises_at(tiny_mot(times), ".mot", match=match)
    assert err.place == f"line {line}", str(err)


def test_mot_header_errors_name_the_header_line():
    err = raises_at(MOT.read_bytes().replace(b"nRows=73", b"nRows=74", 1), ".mot")
    assert err.place == "line 3"
    err = raises_at(MOT.read_bytes().replace(b"inDegrees=yes", b"inDegrees=maybe", 1), ".mot")
    assert err.place == "line 5"


def test_mot_translations_option_and_radians():
    table = mot.read(MOT, translations=["pelvis_tx"])
    assert list(np.array(table.names)[table.is_translation]) == ["pelvis_tx"]
    with pytest.raises(SpecificationError, match="not in the file"):
        mot.read(MOT, translations=["nope"])
    rad = mot.parse(MOT.read_bytes().replace(b"inDegrees=yes", b"inDegrees=no"))
    assert rad.column("pelvis_tilt")[0] == pytest.approx(4.84455933)


def test_a_damaged_c3d_group_name_is_escaped_in_the_place(written_samples):
    from mocap.io.fuzzing import names_place

    data = bytearray(written_samples["written.c3d"])
    pos = (data[0] - 1) * 512 + 4  # the first parameter record: name length, group id, name, offset
    n = data[pos]
    data[pos + 2] = ord("\n")
    data[pos + 2 + n:pos + 4 + n] = (0x7FFF).to_bytes(2, "little")  # points past the section
    err = raises_at(bytes(data), ".c3d", match="runs past the parameter section")
    assert "\n" not in str(err) and "\n" not in err.place  # no control character reaches the message
    assert names_place(err, "bad.c3d")
