"""OpenSim's gait2354 data through the calibration: the marker-set reader, the built-in ``gait2354``
set, and ``retarget calibrate`` on subject01's static trial followed by IK of its walk.

Data: tests/data/opensim (see SOURCE.md there): OpenSim's own example files.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from mocap import SpecificationError, load_rig
from mocap.io import load
from mocap.markersets import (
    BUILTIN_MARKER_SETS,
    builtin_path,
    load_marker_set,
    placement_sigma,
)
from mocap.markersets.opensim_xml import (
    GAIT2354_BODY_MAP,
    GAIT2354_DEFAULT_POSE,
    GAIT2354_JOINT_OVERRIDES,
    body_origins_from_model,
    opensim_body_transforms,
    read_marker_set,
    to_marker_specs,
)

DATA = Path(__file__).parent / "data" / "opensim"
RIG = load_rig("human")


def ik_marker_weights() -> dict[str, float]:
    """The marker tasks of OpenSim's IK setup for the walk (name -> weight, applied ones only)."""
    root = ET.parse(DATA / "subject01_Setup_IK.xml").getroot()
    return {t.get("name"): float(t.findtext("weight")) for t in root.iter("IKMarkerTask")
            if t.findtext("apply").strip() == "true"}


def test_read_the_gait2354_marker_set_xml():
    markers = read_marker_set(DATA / "gait2354_Scale_MarkerSet.xml")
    assert len(markers) == 39
    by = {m.name: m for m in markers}
    assert by["R.ASIS"].body == "pelvis" and np.allclose(by["R.ASIS"].location, [0.02, 0.03, 0.128])
    assert by["L.Toe.Tip"].body == "calcn_l"
    assert {m.body for m in markers} <= set(GAIT2354_BODY_MAP)
    # the same markers inside the .osim model (4.x files name the body by a socket path)
    assert {m.name for m in read_marker_set(DATA / "subject01_simbody.osim")} >= {"R.ASIS", "Sternum"}


def test_the_default_pose_table_matches_the_generic_model():
    T = opensim_body_transforms(DATA / "gait2354_simbody.osim")
    for body, origin in GAIT2354_DEFAULT_POSE.items():
        np.testing.assert_allclose(T[body][:3, 3], origin, atol=1e-5, err_msg=body)
        np.testing.assert_allclose(T[body][:3, :3], np.eye(3), atol=1e-9)
    # the scaled model: the thigh is hip centre to knee (knee translation spline at 0)
    o = body_origins_from_model(DATA / "subject01_simbody.osim")
    assert np.linalg.norm(o["femur_r"] - o["tibia_r"]) == pytest.approx(0.4545, abs=5e-4)


def test_conversion_puts_markers_where_the_opensim_model_has_them():
    """A marker at a body origin lands on the joint it is anchored to; directions become Z up."""
    from mocap.markersets.opensim_xml import OpenSimMarker

    specs = to_marker_specs([OpenSimMarker("hip", "femur_r", np.zeros(3), False),
                             OpenSimMarker("up", "tibia_l", np.array([0.0, 0.1, 0.0]), False),
                             OpenSimMarker("right", "pelvis", np.array([0.0, 0.0, 0.1]) +
                                           np.array(GAIT2354_DEFAULT_POSE["femur_r"]) * [1, 1, 0] -
                                           np.array(GAIT2354_DEFAULT_POSE["pelvis"]) * [1, 1, 0], False)],
                            RIG.skeleton)
    assert specs[0].joint == "hip_r" and np.allclose(specs[0].offset, 0.0)
    assert specs[1].joint == "knee_l" and np.allclose(specs[1].offset, [0.0, 0.0, 0.1])  # OpenSim +Y is up
    assert specs[2].joint == "pelvis" and np.allclose(specs[2].offset, [0.0, -0.1, 0.0], atol=1e-12)  # +Z right


def test_builtin_gait2354_agrees_with_the_xml_and_covers_the_trials():
    ms = load_marker_set("gait2354", RIG.skeleton)
    assert "gait2354" in BUILTIN_MARKER_SETS and placement_sigma("gait2354") == 0.04
    static = load(DATA / "subject01_static.trc")
    walk = load(DATA / "subject01_walk1.trc")
    assert set(ms.names) == set(static.names) and set(walk.names) <= set(ms.names)
    xml = {s.name: s for s in to_marker_specs(read_marker_set(DATA / "gait2354_Scale_MarkerSet.xml"), RIG.skeleton)}
    direct = load_marker_set(DATA / "gait2354_Scale_MarkerSet.xml", RIG.skeleton)
    assert direct.names == tuple(xml)
    for m in ms.markers:
        if m.name in xml and m.name != "Top.Head":  # Top.Head is placed by hand (see the file's header)
            assert m.joint == xml[m.name].joint, m.name
            np.testing.assert_allclose(m.offset, xml[m.name].offset, atol=6e-5, err_msg=m.name)
    joints = dict(zip(ms.names, (m.joint for m in ms.markers)))
    assert joints["R.Thigh.Upper"] == "hip_r" and joints["L.Shank.Front"] == "knee_l"
    assert joints["R.Heel"] == "ankle_r" and joints["L.Acromium"] == GAIT2354_JOINT_OVERRIDES["L.Acromium"]
    assert joints["R.Elbow"] == "shoulder_r" and joints["L.Wrist.Med"] == "forearm_l" and joints["Top.Head"] == "head"
    weights = dict(zip(ms.names, ms.weights))
    for name, w in ik_marker_weights().items():
        assert weights[name] == w, name
    # the plain marker-set loader reads the built-in file as it is
    from mocap.markersets.toml_file import read_marker_set_file as load_file

    assert load_file(builtin_path("gait2354"), RIG.skeleton).names == ms.names


def test_unknown_marker_set_names_list_the_builtins():
    with pytest.raises(SpecificationError, match="gait2354"):
        load_marker_set("gait2392", RIG.skeleton)


@pytest.mark.slow
def test_calibrate_static_then_fit_the_walk_beats_opensim(tmp_path, capsys):
    """OpenSim's IK with its own scaled model: 22.5 mm mean per-frame RMS on these 31 markers."""
    from retarget.cli import main
    from retarget.ik import MarkerIK

    subject, report = tmp_path / "subject01.json", tmp_path / "calibration.json"
    code = main(["calibrate", str(DATA / "subject01_static.trc"), "--markerset", "gait2354",
                 "-o", str(subject), "--report", str(report), "--quiet"])
    assert code == 0
    rep = json.loads(report.read_text())
    assert rep["static"] is True and rep["residuals"]["rms_mm"] < 5.0
    assert any("static trial" in w for w in rep["warnings"])
    rig = load_rig(str(subject))
    assert rig.meta["calibration"]["residual_rms_mm"] == pytest.approx(rep["residuals"]["rms_mm"])
    walk = load(DATA / "subject01_walk1.trc")
    fit = MarkerIK(rig.markers).solve(walk)
    tasks = [n for n, w in ik_marker_weights().items() if w > 0]
    assert len(tasks) == 31
    cols = [fit.marker_names.index(n) for n in tasks]
    rms = np.sqrt(np.nanmean(fit.residuals[:, cols] ** 2, axis=1))
    window = (walk.times >= 0.4 - 1e-9) & (walk.times <= 1.6 + 1e-9)  # OpenSim's IK time range
    print(f"\n31-marker RMS over 0.4-1.6 s: mean {rms[window].mean() * 1e3:.1f} mm, "
          f"max {rms[window].max() * 1e3:.1f} mm (OpenSim: 22.5 / 85.5)")
    assert rms[window].mean() <= 0.015


def test_cli_reports_a_bad_marker_set_without_a_traceback(tmp_path, capsys):
    from retarget.cli import main

    code = main(["calibrate", str(DATA / "subject01_static.trc"), "--markerset", "nope", "-o",
                 str(tmp_path / "s.json"), "--quiet"])
    assert code == 2
    assert "gait2354" in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()
