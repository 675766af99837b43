"""Each class of bent C3D/TRC layout, on small hand-made files: read with a warning naming the values, or refused.

The files are written by this project's C3D writer (40 markers with long labels, so the parameter
section spans several blocks and a frame is larger than a block) and then edited byte by byte the
way real exporters bend the format (see tests/test_io_corpus.py for the real samples).
"""

from __future__ import annotations

import importlib
import struct
from pathlib import Path

import numpy as np
import pytest

from mocap.errors import FormatError, FormatWarning
from mocap.io import c3d, load, trc
from mocap.io.c3d_layout import frame_range
from mocap.io.c3d_params import (
    Parameter,
    ParameterSection,
    parse_header,
    parse_parameters,
)
from mocap.io.c3d_points import classify_points, virtual_points
from mocap.labels import match_labels, normalise_label, strip_prefix
from mocap.markers import Trajectories
from mocap.model_outputs import ModelOutputs, compare_angles

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"
F, M = 30, 40


@pytest.fixture(scope="module")
def small() -> bytes:
    rng = np.random.default_rng(0)
    pos = np.cumsum(rng.normal(scale=1e-3, size=(F, M, 3)), axis=0) + rng.uniform(-1, 1, size=(1, M, 3))
    names = tuple(f"Subject_marker_with_a_long_label_{i:02d}" for i in range(M))
    return c3d.to_bytes(Trajectories(names, pos, 100.0))


def _value_offset(data: bytes, key: str) -> int:
    p = parse_parameters(data, None).get(key)
    assert p is not None, key
    return p.offset + 2 + len(p.name) + 2 + 2 + len(p.dims)


def _patch(data: bytes, at: int, new: bytes) -> bytes:
    return data[:at] + new + data[at + len(new):]


def _read(data: bytes, **options) -> Trajectories:
    return c3d.parse(data, source="small.c3d", **options)


def test_the_clean_file_reads_without_warnings(small):
    t = _read(small)
    assert (t.n_frames, t.n_markers) == (F, M) and t.meta["warnings"] == []
    assert small[512 + 2] >= 2 and (4 * M) * 4 > 512  # several parameter blocks, frames above a block


def test_records_past_the_declared_section_size(small):
    assert parse_parameters(small, None).end > 1024  # the records need more than one block
    with pytest.warns(FormatWarning, match="parameter records run past the declared parameter-section size"):
        t = _read(_patch(small, 512 + 2, b"\x01"))
    np.testing.assert_array_equal(t.positions, _read(small).positions)


def test_a_section_that_claims_zero_blocks(small):
    with pytest.warns(FormatWarning, match="claims 0 blocks; read its records up to the data section"):
        t = _read(_patch(small, 512 + 2, b"\x00"))
    assert (t.n_frames, t.n_markers) == (F, M)


def test_a_data_section_one_block_short(small):
    with pytest.warns(FormatWarning, match=f"says {F}.*holds {F - 1} whole frames; read {F - 1}"):
        t = _read(small[:-512])
    np.testing.assert_array_equal(t.positions, _read(small).positions[:-1])
    with pytest.raises(FormatError, match="data section") as info:  # many frames missing: refused
        _read(small[:-5 * 640])
    assert str(info.value).startswith("small.c3d, data section: ")


def test_header_and_parameter_frame_ranges_that_disagree(small):
    edited = _patch(small, 8, struct.pack("<H", F + 7))  # header word 5: last frame
    with pytest.warns(FormatWarning, match=f"header frames 1-{F + 7} says {F + 7}, POINT:FRAMES says {F}"):
        t = _read(edited)
    assert t.n_frames == F
    edited = _patch(small, _value_offset(small, "POINT:FRAMES"), struct.pack("<H", F + 1))
    with pytest.warns(FormatWarning, match=f"POINT:FRAMES says {F + 1}.*holds {F} frames"):
        assert _read(edited).n_frames == F


def test_point_counts_that_disagree(small):
    edited = _patch(small, 2, struct.pack("<H", M - 1))  # header word 2
    with pytest.warns(FormatWarning, match=f"header word 2 says {M - 1}, POINT:USED says {M}.*read {M}"):
        assert _read(edited).n_markers == M


def test_a_parameter_defined_twice_keeps_the_first(small):
    at = parse_parameters(small, None).get("POINT:RATE").offset
    assert small[at + 2:at + 6] == b"RATE"
    edited = _patch(small, at + 2, b"USED")  # POINT:RATE renamed USED: now USED is defined twice
    with pytest.warns(FormatWarning) as caught:
        t = _read(edited)
    assert any("defined twice" in str(w.message) for w in caught)
    assert t.n_markers == M and t.rate == 100.0  # the first USED; the rate from the header


def test_unusual_dimensions_of_the_trial_range():
    """TRIAL:ACTUAL_*_FIELD as [1, 2] (ART) or [2] words: the same frame numbers."""
    header = parse_header(b"\x02\x50" + b"\x00" * 510, 84)
    for dims in ((2,), (1, 2), (2, 1)):
        params = {f"TRIAL:{n}": Parameter("TRIAL", n, 2, dims, struct.pack("<HH", v, 1), 0)
                  for n, v in (("ACTUAL_START_FIELD", 5), ("ACTUAL_END_FIELD", 9))}
        first, counts = frame_range(header, ParameterSection(84, params, ("TRIAL",), 0))
        assert first == 5 + 65536 and counts["TRIAL:ACTUAL_START/END_FIELD 65541-65545"] == 5


@pytest.mark.parametrize("module", ["mocap.io.c3d_params", "mocap.io.c3d_layout", "mocap.io.c3d_points",
                                    "mocap.labels", "mocap.model_outputs", "mocap.sample_validity"])
def test_all_names_exist(module):
    mod = importlib.import_module(module)
    assert mod.__all__ and all(hasattr(mod, n) for n in mod.__all__)


def test_joint_centres_stay_markers_unless_asked():
    t = load(REAL / "c3d/opensim_walking5.c3d")
    assert t.model_outputs is None and t.meta["virtual_points"] == ("LAJC", "LHJC", "LKJC", "RAJC", "RHJC", "RKJC")
    v = load(REAL / "c3d/opensim_walking5.c3d", virtual_as_markers=False)
    assert v.n_markers == 34 and v.model_outputs.kinds == ("virtual",) * 6
    np.testing.assert_array_equal(v.model_outputs.get("LHJC"), t.positions[:, t.names.index("LHJC")])


def test_model_outputs_of_a_plug_in_gait_file():
    t = load(REAL / "c3d/c3dorg_sample23_Vicon_analysis.c3d")
    mo = t.model_outputs
    assert t.n_markers == 19 and "LKNE" in t.names and "LKneeAngles" not in t.names
    counts = {k: mo.kinds.count(k) for k in set(mo.kinds)}
    assert counts == {"angle": 12, "force": 8, "moment": 8, "power": 6, "segment_axis": 36}
    assert mo.units["angle"] == "deg" and mo.values.flags.writeable is False
    knee = mo.get("LKneeAngles")  # degrees, as stored: knee flexion of a walk spans ~0-70°
    assert 40 < np.nanmax(knee[:, 0]) - np.nanmin(knee[:, 0]) < 90
    assert t.frames(slice(10, 20)).model_outputs.n_frames == 10
    assert Trajectories(t.names, t.positions, t.rate).model_outputs is None  # old constructor calls still work


def test_compare_angles_reports_the_difference():
    t = load(REAL / "c3d/c3dorg_sample23_Vicon_analysis.c3d")
    mo = t.model_outputs
    stored = mo.get("RKneeAngles")
    ours = stored + np.array([2.0, -1.0, 0.0])
    ours[::7] = np.nan
    (r,) = compare_angles(mo, {"Subject:RKneeAngles": ours, "NoSuchAngles": ours})
    ok = np.isfinite(ours).all(axis=1) & np.isfinite(stored).all(axis=1)
    assert r.name == "RKneeAngles" and r.frames == int(ok.sum())
    np.testing.assert_allclose(r.rms_deg, [2.0, 1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(r.mean_diff_deg, [2.0, -1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(r.correlation, 1.0, atol=1e-12)
    wrapped = ModelOutputs(("A",), ("angle",), np.full((4, 1, 3), 179.0))
    (w,) = compare_angles(wrapped, {"A": np.full((4, 3), -179.0)})
    np.testing.assert_allclose(w.rms_deg, 2.0)


def test_labels_normalise_and_match():
    assert strip_prefix("A22:RKNE") == "RKNE" and strip_prefix("RKNE") == "RKNE"
    assert normalise_label("Matt:r.knee") == normalise_label("R_KNEE") == "RKNEE"
    m = match_labels(["A22:RKNE", "A22:lkne", "R.Heel", "LHEE", "RASI", "X:RASI"],
                     ["RKNE", "LKNE", "R_Heel", "LHEE", "RASI", "C7"])
    assert m.pairs == {"RKNE": "A22:RKNE", "LKNE": "A22:lkne", "R_Heel": "R.Heel", "LHEE": "LHEE", "RASI": "RASI"}
    assert m.rules == {"RKNE": "prefix", "LKNE": "case", "R_Heel": "separator", "LHEE": "exact", "RASI": "exact"}
    assert m.unmatched_set == ("C7",) and m.unmatched_capture == ("X:RASI",)
    assert m.counts() == {"exact": 2, "prefix": 1, "case": 1, "separator": 1}
    np.testing.assert_array_equal(m.indices(["A22:RKNE", "A22:lkne", "R.Heel", "LHEE", "RASI", "X:RASI"],
                                            ["RKNE", "LKNE", "R_Heel", "LHEE", "RASI", "C7"]), [0, 1, 2, 3, 4, -1])
    amb = match_labels(["A:LKNE", "B:LKNE"], ["LKNE"])
    assert amb.pairs == {} and "LKNE" in amb.ambiguous
    assert "not in the capture: C7" in m.report()


def test_trc_doubled_tabs_and_a_slow_time_column():
    src = (DATA / "opensim/subject01_walk1.trc").read_text().splitlines()
    lines = list(src)
    lines[2] = "\t\t".join(f"  {v.strip()}" for v in lines[2].split("\t"))  # "  60.00\t\t  60.00\t\t  151 ..."
    t = trc.parse(("\n".join(lines) + "\n").encode())
    assert t.n_frames == 151 and t.rate == 60.0
    ten = list(src)  # the Time column steps 6x slower than DataRate: a decimated copy
    for i in range(6, len(ten)):
        f = ten[i].split("\t")
        if len(f) > 2:
            f[1] = f"{(i - 6) * 0.1:.6f}"
            ten[i] = "\t".join(f)
    with pytest.warns(FormatWarning, match=r"DataRate says 60 Hz but the Time column steps by 0.1 s \(10 Hz\)"):
        slow = trc.parse(("\n".join(ten) + "\n").encode(), source="slow.trc")
    assert slow.rate == 10.0
    ms = list(src)  # a Time column in milliseconds that agrees with DataRate keeps the rate
    for i in range(6, len(ms)):
        f = ms[i].split("\t")
        if len(f) > 2:
            f[1] = f"{(i - 6) * 1000 / 60:.6f}"
            ms[i] = "\t".join(f)
    with pytest.warns(FormatWarning, match="looks like milliseconds"):
        assert trc.parse(("\n".join(ms) + "\n").encode()).rate == 60.0


def test_model_outputs_survive_a_c3d_round_trip(tmp_path):
    t = load(REAL / "c3d/c3dorg_sample23_Vicon_analysis.c3d")
    c3d.write(t, tmp_path / "pig.c3d", units=t.source_units)
    back = load(tmp_path / "pig.c3d")
    assert back.names == t.names and back.model_outputs.names == t.model_outputs.names
    assert back.model_outputs.kinds == t.model_outputs.kinds and back.model_outputs.units == t.model_outputs.units
    np.testing.assert_allclose(back.model_outputs.values, t.model_outputs.values, rtol=1e-6, atol=1e-6,
                               equal_nan=True)
    np.testing.assert_allclose(back.positions, t.positions, rtol=1e-6, atol=1e-9, equal_nan=True)
    c3d.write(t, tmp_path / "markers.c3d", model_outputs=False)
    assert load(tmp_path / "markers.c3d").model_outputs is None


def test_segment_axes_need_all_four_points():
    empty = ParameterSection(84, {}, (), 0)
    labels = ["PELO", "PELP", "PELA", "PELL", "LFEO", "LFEP", "LFEA", "o_Trunk", "x_Trunk", "y_Trunk", "z_Trunk",
              "ORIGINPelvis", "AXISXPelvis", "AXISYPelvis", "AXISZPelvis", "LASI", "LHJC"]
    kinds = classify_points(labels, empty)
    axes = [lb for lb, k in zip(labels, kinds) if k == "segment_axis"]
    assert axes == ["PELO", "PELP", "PELA", "PELL", "o_Trunk", "x_Trunk", "y_Trunk", "z_Trunk",
                    "ORIGINPelvis", "AXISXPelvis", "AXISYPelvis", "AXISZPelvis"]  # LFE* lacks LFEL
    assert virtual_points(labels) == ("LHJC",)


def test_trc_nummarkers_disagreeing_with_names_and_rows():
    lines = (DATA / "opensim/subject01_walk1.trc").read_text().splitlines()
    lines[2] = lines[2].replace("\t41\t", "\t40\t", 1)
    with pytest.warns(FormatWarning, match="NumMarkers says 40 but the name row and the data rows hold 41"):
        t = trc.parse(("\n".join(lines) + "\n").encode(), source="m.trc")
    assert t.n_markers == 41
