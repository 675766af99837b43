"""The commands that wire the cleaning stage and OpenSim models into the CLI: ``retarget clean``,
``retarget fit --model``, ``retarget calibrate --model``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mocap.io import load
from mocap.osim import read_osim
from retarget.cli import main

DATA = Path(__file__).resolve().parent / "data"
OPENSIM = DATA / "opensim"


def test_clean_writes_a_capture_that_reads_back_and_a_report(tmp_path, capsys):
    src = DATA / "real/c3d/opensim_walking5.c3d"
    out, rep = tmp_path / "clean.c3d", tmp_path / "clean.json"
    assert main(["clean", str(src), "-o", str(out), "--report", str(rep)]) == 0
    assert "wrote clean.c3d" in capsys.readouterr().out
    before, after = load(src), load(out)
    assert after.names == before.names and after.n_frames == before.n_frames
    assert after.missing.sum() < before.missing.sum()  # gaps were filled (rigid-body, from the pelvis)
    report = json.loads(rep.read_text())
    # every sample filled was missing in the file or removed as a spike
    assert report["counts"]["rigid"] == before.missing.sum() + report["counts"]["removed"] - after.missing.sum()
    measured = ~before.missing & ~after.missing
    spikes = {(e["start"], e["markers"][0]) for e in report["events"] if e["kind"] == "spike"}
    keep = np.ones_like(measured)
    for f, name in spikes:
        keep[f, before.names.index(name)] = False
    # samples not repaired are the file's own, to the C3D's float32 precision
    np.testing.assert_allclose(after.positions[measured & keep], before.positions[measured & keep], atol=1e-6)


def test_clean_without_fills_only_repairs(tmp_path):
    src = DATA / "real/c3d/opensim_walking5.c3d"
    out = tmp_path / "clean.trc"
    assert main(["clean", str(src), "-o", str(out), "--no-fill"]) == 0
    assert load(out).missing.sum() >= load(src).missing.sum()


def test_clean_refuses_other_outputs(tmp_path, capsys):
    assert main(["clean", str(DATA / "real/c3d/opensim_walking5.c3d"), "-o", str(tmp_path / "x.bvh")]) == 2
    assert "written as .c3d or .trc" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_with_an_opensim_model_writes_opensims_outputs(tmp_path, capsys):
    """Slow (~10 s): OpenSim's IK problem on subject01's scaled gait2354 model, the setup's weights."""
    mot, rep = tmp_path / "walk.mot", tmp_path / "walk.json"
    assert main(["fit", str(OPENSIM / "subject01_walk1.trc"), "--model", str(OPENSIM / "subject01_simbody.osim"),
                 "--setup", str(OPENSIM / "subject01_Setup_IK.xml"), "-o", str(mot), "--report", str(rep)]) == 0
    table = load(mot)
    reference = load(OPENSIM / "subject01_walk1_ik_reference.mot")  # OpenSim's own result
    assert set(reference.names) <= set(table.names)
    report = json.loads(rep.read_text())
    assert report["marker_rms_mm"]["mean"] < 25.0  # OpenSim's own IK: 21.9 mm on this trial
    assert (tmp_path / "walk_ik_marker_errors.sto").is_file()


def test_fit_with_a_model_needs_a_mot(tmp_path, capsys):
    code = main(["fit", str(OPENSIM / "subject01_walk1.trc"), "--model", str(OPENSIM / "subject01_simbody.osim"),
                 "-o", str(tmp_path / "w.bvh"), "--report", str(tmp_path / "r.json")])
    assert code == 2 and "OpenSim .mot" in capsys.readouterr().err


@pytest.mark.slow
def test_calibrate_with_an_opensim_model_writes_a_scaled_osim(tmp_path):
    """Slow (~10 s): OpenSim's Scale problem (gait2354, subject01's static trial and Scale setup)."""
    out = tmp_path / "subject01.osim"
    assert main(["calibrate", str(OPENSIM / "subject01_static.trc"), "--model",
                 str(OPENSIM / "gait2354_simbody.osim"), "--setup", str(OPENSIM / "subject01_Setup_Scale.xml"),
                 "-o", str(out), "--report", str(tmp_path / "r.json")]) == 0
    generic, scaled = read_osim(OPENSIM / "gait2354_simbody.osim"), read_osim(out)
    assert scaled.bodies == generic.bodies and len(scaled.markers) > 0  # the Scale setup's marker set, placed
    factors = json.loads((tmp_path / "r.json").read_text())["scale_factors"]
    assert factors and all(0.7 < v < 1.5 for f in factors.values() for v in f)
