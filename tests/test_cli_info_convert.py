"""``retarget info`` and ``retarget convert`` through ``retarget.cli.main``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocap.io import load
from retarget.cli import convert, info, main

DATA = Path(__file__).parent / "data"
REAL = DATA / "real"
EXPECTED = json.loads((REAL / "expected.json").read_text())


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("module", [info, convert])
def test_command_modules_follow_the_cli_protocol(module):
    assert module.NAME in ("info", "convert")
    assert module.HELP and "examples:" in module.DESCRIPTION
    assert callable(module.add_arguments) and callable(module.run)


def test_help_lists_both(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "info" in out and "convert" in out
    with pytest.raises(SystemExit):
        main(["convert", "--help"])
    assert "retarget convert walk.c3d walk.trc" in capsys.readouterr().out


@pytest.mark.parametrize("key", sorted(EXPECTED))
def test_info_json_for_every_real_file(key, capsys):
    code, out, err = run(capsys, "info", REAL / key, "--json")
    # the CLI prints the project's warnings, one line each: walking5's Time column overrules its DataRate,
    # and both walking5 TRCs hold Z-up data in a Y-up format
    expected = {"trc/opensim_std_walking5_markers.trc": ["Time column", "look Z up"],
                "trc/opensim_dataWithBlanksForMissingMarkers.trc": ["look Z up"]}.get(key, [])
    said = [ln for ln in err.splitlines() if ln]
    assert code == 0 and len(said) == len(expected), err
    assert all(ln.startswith("retarget info: warning: ") for ln in said)
    assert all(any(x in ln for ln in said) for x in expected), err
    s = json.loads(out)  # exactly one JSON object
    e = EXPECTED[key]
    assert {"kind", "frames", "rate", "names", "units", "up", "missing_samples"} <= set(s)
    assert len(set(s["names"])) == len(s["names"])
    if key.startswith("bvh/"):
        assert s["kind"] == "motion" and s["frames"] == e["frames_declared"]
        assert s["rate"] == pytest.approx(e["fps"], rel=1e-4)
        assert [n for n in s["names"] if n not in s["end_sites"]] == e["joint_names"]
        assert (s["up"], s["missing_samples"]) == ("Y", 0)
    elif key.startswith("c3d/"):
        assert s["kind"] == "markers" and s["frames"] == e["n_frames"]
        assert s["rate"] == pytest.approx(e["POINT_RATE"])
        assert (s["units"], s["up"]) == (e["units"], "Z")
        # markers only: a model's outputs (Plug-in Gait angles, forces, axes) are kept apart by the reader
        t = load(REAL / key)
        n_outputs = 0 if t.model_outputs is None else len(t.model_outputs.names)
        assert len(s["names"]) == t.n_markers == e["POINT_USED"] - n_outputs
        every = load(REAL / key, model_outputs=False)
        assert int(every.missing.sum()) == e["invalid_samples"]
        # samples that are present but not data (Vicon_analysis writes its gaps as exact zeros) count too
        assert s["missing_samples"] == int(t.missing.sum()) + s["invalid_samples"]["zero"]
        zeros = int(np.all(t.positions == 0.0, axis=-1).sum())
        assert s["invalid_samples"]["zero"] == zeros
    else:
        assert s["kind"] == "markers" and s["frames"] == e["n_data_rows"]
        assert (s["units"], s["up"]) == (e["header"]["Units"], "Y")
        assert s["missing_samples"] == e["marker_samples_blank"] + e["marker_samples_nan_token"]


def test_info_duplicate_labels_stay_distinguishable(capsys):
    code, out, _ = run(capsys, "info", REAL / "c3d/c3dorg_sample00_MAC_Sample_Jump2.c3d", "--json")
    s = json.loads(out)
    assert s["names"].count("RKNE") == 1 and "RKNE#2" in s["names"]
    assert s["source_names"].count("RKNE") == 2


def test_info_text(capsys):
    code, out, _ = run(capsys, "info", REAL / "c3d/opensim_walking5.c3d")
    assert code == 0
    assert "frames      1103 @ 250 Hz (4.408 s)" in out
    assert "converted   from mm, Z up -> m, Z up" in out
    assert "markers     40: LTH3" in out
    assert "20082 of 44120 samples missing (45.5 %)" in out and "longest gap" in out
    assert "analog      12 channels @ 2000 Hz" in out
    code, out, err = run(capsys, "info", REAL / "trc/opensim_std_walking5_markers.trc")
    assert "Time column" in err and "look Z up" in err  # the CLI prints the reader's warnings
    assert "the time column does not follow the rate" in out and "--up Z" in out
    code, out, err = run(capsys, "info", REAL / "trc/opensim_std_walking5_markers.trc", "--up", "Z")
    assert "Time column" in err and "look Z up" not in err
    assert "converted   from mm, Z up" in out and "hint" not in out
    code, out, _ = run(capsys, "info", REAL / "bvh/cmu_12_01_walk_cgspeed.bvh")
    # the CMU conversion's unit (1/0.45 inch), found from a human height with named head and feet
    assert "joints      38 (7 End Sites), 96 channels" in out and "spans 1.3" in out and "cmu" in out
    code, out, _ = run(capsys, "info", DATA / "opensim/subject01_walk1_ik_reference.mot")
    assert "coordinates 23: pelvis_tilt" in out


def test_info_bvh_units_override(capsys):
    code, out, _ = run(capsys, "info", REAL / "bvh/cmu_12_01_walk_cgspeed.bvh", "--units", "0.05644", "--json")
    assert code == 0 and json.loads(out)["units"] == "0.05644"


@pytest.mark.parametrize("argv,match", [
    (["info", "missing.c3d"], "missing.c3d, file: no such file"),
    (["info", "capture.fbx"], "unknown extension"),
    (["info", str(DATA / "opensim/subject01_walk1_ik_reference.mot"), "--up", "Z"], "--up does not apply"),
])
def test_info_errors_exit_2_without_traceback(argv, match, capsys):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert match in err and "Traceback" not in err
    assert err.startswith("retarget info: error: ")


def test_info_bad_file_names_the_place(tmp_path, capsys):
    bad = tmp_path / "broken.bvh"
    bad.write_bytes((REAL / "bvh/bvhpython_test_mocapbank.bvh").read_bytes()[:3000])
    code, _, err = run(capsys, "info", bad)
    assert code == 2 and "broken.bvh, line " in err


# ----------------------------------------------------------------------------------------- convert
def test_convert_c3d_to_trc_and_back(tmp_path, capsys):
    src = REAL / "c3d/opensim_walking5.c3d"
    code, out, err = run(capsys, "convert", src, tmp_path / "w.trc")
    assert code == 0 and err == ""
    assert "read  opensim_walking5.c3d: 40 markers × 1103 frames @ 250 Hz, from mm, Z up" in out
    assert "wrote w.trc: mm, Y up" in out
    a, b = load(src), load(tmp_path / "w.trc")
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9, equal_nan=True)
    code, out, _ = run(capsys, "convert", tmp_path / "w.trc", tmp_path / "w.c3d")
    assert "from mm, Y up" in out and "wrote w.c3d: mm, Z up" in out
    c = load(tmp_path / "w.c3d")
    np.testing.assert_allclose(c.positions, a.positions, rtol=1e-6, atol=1e-9, equal_nan=True)
    assert c.names == a.names and np.array_equal(c.missing, a.missing)
    assert not list(tmp_path.glob(".tmp-*"))


def test_convert_trc_with_input_up_and_output_units(tmp_path, capsys):
    src = REAL / "trc/opensim_dataWithBlanksForMissingMarkers.trc"
    code, out, _ = run(capsys, "convert", src, tmp_path / "b.c3d", "--input-up", "Z", "--units", "m")
    assert code == 0 and "from mm, Z up" in out and "wrote b.c3d: m, Z up" in out
    t = load(tmp_path / "b.c3d")
    assert t.source_units == "m"
    np.testing.assert_allclose(t.positions, load(src, up="Z").positions, rtol=1e-6, atol=1e-9, equal_nan=True)


def test_convert_bvh(tmp_path, capsys):
    src = REAL / "bvh/animdrawings_rokoko_jesse_dance.bvh"
    code, out, _ = run(capsys, "convert", src, tmp_path / "d.bvh", "--units", "m", "--up", "Z")
    assert code == 0 and "from cm, Y up" in out and "wrote d.bvh: m, Z up" in out
    m, d = load(src), load(tmp_path / "d.bvh", units="m", up="Z")
    np.testing.assert_allclose(d.joint_positions(), m.joint_positions(), atol=2e-6)
    code, out, _ = run(capsys, "convert", src, tmp_path / "j.trc")
    assert code == 0 and "(joint centres as markers)" in out
    j = load(tmp_path / "j.trc")
    assert j.names == m.skeleton.joint_names
    np.testing.assert_allclose(j.positions, m.joint_positions(), atol=1e-9)


def test_convert_mot(tmp_path, capsys):
    code, out, _ = run(capsys, "convert", DATA / "opensim/subject01_walk1_ik_reference.mot", tmp_path / "c.mot")
    assert code == 0 and "wrote c.mot: angles in degrees" in out


@pytest.mark.parametrize("src,dst,extra,match", [
    ("real/trc/opensim_subject01_walk1.trc", "x.bvh", [], "fit one with `retarget fit`"),
    ("real/bvh/bvhpython_test_mocapbank.bvh", "x.mot", [], "converts to .bvh, .trc or .c3d"),
    ("opensim/subject01_walk1_ik_reference.mot", "x.trc", [], "convert to .mot"),
    ("opensim/subject01_walk1_ik_reference.mot", "x.mot", ["--units", "mm"], "--units does not apply"),
    ("real/trc/opensim_subject01_walk1.trc", "x.trc", ["--units", "furlong"], "unknown length unit"),
])
def test_convert_refusals_exit_2(src, dst, extra, match, tmp_path, capsys):
    code, out, err = run(capsys, "convert", DATA / src, tmp_path / dst, *extra)
    assert code == 2 and match in err and "Traceback" not in err
    assert not (tmp_path / dst).exists()


def test_summary_is_json_safe_and_tolerates_odd_metadata():
    from mocap.io.summary import format_summary, gap_runs, summarize
    from mocap.markers import Trajectories

    pos = 1.0 + 0.01 * np.random.default_rng(0).normal(size=(5, 2, 3))  # data (exact zeros would not be)
    pos[1:3, 0] = np.nan
    pos[4, 0] = np.nan
    t = Trajectories(("a", "b"), pos, 10.0, meta={"analog": {"labels": ("x",), "rate": float("nan")}})
    s = summarize(t, "x.c3d")
    json.dumps(s, allow_nan=False)
    assert s["analog"]["rate"] is None and "unknown rate" in format_summary(s)
    assert s["gaps"] == {"a": {"missing": 3, "gaps": 2, "longest": 2}}
    count, longest = gap_runs(t.missing)
    assert count.tolist() == [2, 0] and longest.tolist() == [2, 0]


def test_every_up_axis_the_readers_take_is_an_option_and_a_negative_one_parses(capsys, tmp_path):
    """The CLI offers the readers' six signed axes, and ``--up=-Y`` (what the warnings suggest) reads the
    file as the library does: the -Y read is the Y read turned upside down."""
    from mocap.units import UP_AXES, up_option
    from retarget.cli.options import UP_CHOICES

    assert UP_CHOICES == (*UP_AXES, "auto")
    assert up_option("-Y") == "--up=-Y" and up_option("Z") == "--up Z"
    src = REAL / "trc" / "opensim_subject01_walk1.trc"
    for up in ("Y", "-Y"):
        code, _, err = run(capsys, "convert", src, tmp_path / f"walk{up}.trc", f"--input-up={up}")
        assert code == 0, err
    y = load(tmp_path / "walkY.trc")
    from mocap.errors import FrameWarning

    with pytest.warns(FrameWarning, match="read it with --up=-Y"):  # written upside down, and said so
        neg = load(tmp_path / "walk-Y.trc")
    np.testing.assert_allclose(neg.positions[..., 2], -y.positions[..., 2], atol=1e-9)
