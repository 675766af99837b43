"""What the viewer shows, read from files: actors, rig limits, residuals, reports, contacts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mocap.errors import FormatError
from mocap.io import save
from mocap.markers import Trajectories
from retarget.viewer.scene import load_scene, scene_json


def test_capture_and_fit_overlaid_with_residuals_from_the_rig_markers(viewer_walk, tmp_path):
    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    model = rig.markers.positions(motion.q)
    moved = model.copy()
    m = rig.markers.names.index("RFHD")
    moved[:, m, 2] += 0.03  # one marker 3 cm off, one sample missing
    moved[5, 0] = np.nan
    path = tmp_path / "off.c3d"
    save(Trajectories(rig.markers.names, moved, motion.rate), path)
    scene = load_scene([viewer_walk["bvh"], path])
    (actor,) = scene.actors
    assert actor.markers.shape == model.shape
    expected = np.zeros(model.shape[:2])
    expected[:, m] = 0.03
    expected[5, 0] = np.nan
    assert np.allclose(actor.residuals, expected, atol=2e-5, equal_nan=True)  # C3D stores float32 mm
    page = json.loads(json.dumps(scene_json(scene), allow_nan=False))["actors"][0]
    assert page["markers"]["residuals"][5 * len(rig.markers.names)] is None
    assert page["markers"]["positions"][5 * 3 * len(rig.markers.names)] is None


def test_report_gives_hud_rms_and_colours_when_no_marker_model(viewer_walk, tmp_path):
    report = {"marker_rms_mm": [1.5] * 30 + [None] * 31, "per_marker_rms_mm": {"RFHD": 45.0, "LFHD": 3.0}}
    rpath = tmp_path / "fit_report.json"
    rpath.write_text(json.dumps(report))
    actor = load_scene([viewer_walk["c3d"], rpath]).actors[0]  # markers alone
    assert actor.motion is None and actor.note == "markers only"
    assert actor.rms[0] == pytest.approx(0.0015) and np.isnan(actor.rms[40])
    names = list(actor.marker_names)
    assert actor.residuals[0, names.index("RFHD")] == pytest.approx(0.045)
    assert np.isnan(actor.residuals[0, names.index("RBHD")])


def test_rig_limits_and_contacts(viewer_walk):
    actor = load_scene([viewer_walk["bvh"]]).actors[0]
    sk = actor.motion.skeleton
    rig = viewer_walk["rig"].skeleton
    assert np.array_equal(sk.lower, rig.lower) and np.array_equal(sk.upper, rig.upper)
    assert np.abs(actor.motion.q - viewer_walk["motion"].q).max() < 1e-6  # the rig's own DOF values back
    names = [sk.joint_names[j] for j in actor.feet]
    assert names == ["ankle_l", "toe_l", "ankle_r", "toe_r"]
    truth = viewer_walk["motion"].meta["contacts"]  # (F, 2) left/right foot planted flat
    ankles = actor.contacts[:, [0, 2]]
    assert (ankles == truth).mean() >= 0.95
    assert actor.contacts[:, [1, 3]][truth].all()  # a planted foot has its toe down too


def test_bad_inputs_are_format_errors(tmp_path, viewer_walk):
    with pytest.raises(FormatError, match="no files"):
        load_scene([])
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(FormatError, match="x.txt"):
        load_scene([tmp_path / "x.txt"])
    (tmp_path / "r.json").write_text("[1, 2]")
    with pytest.raises(FormatError, match="r.json"):
        load_scene([viewer_walk["bvh"], tmp_path / "r.json"])
    with pytest.raises(FormatError, match="missing.bvh"):
        load_scene([tmp_path / "missing.bvh"])


def test_viewer_exports_exist():
    from retarget import viewer

    assert viewer.__all__ and all(hasattr(viewer, n) for n in viewer.__all__)


def test_objects_in_memory_with_a_calibrated_subject(viewer_walk):
    from mocap.rigs import rig_from_dict, rig_to_dict

    rig, motion = viewer_walk["rig"], viewer_walk["motion"]
    # a "calibrated subject": the same joints, every marker moved 1 cm along its joint's x axis
    data = rig_to_dict(rig.skeleton, rig.markers.with_offsets(rig.markers.offsets + [0.01, 0.0, 0.0]))
    subject = rig_from_dict(data)
    capture = subject.markers.to_trajectories(motion.q, motion.rate)
    actor = load_scene([motion, capture, subject]).actors[0]
    assert actor.name == "motion1" and actor.sources == ()
    assert np.nanmax(actor.residuals) < 1e-9  # measured against the subject's markers, not the rig's
    plain = load_scene([motion, capture]).actors[0]
    assert np.allclose(plain.residuals, 0.01, atol=1e-9)
