"""The calibration's reference posture: derivatives, frame choice, rig files, the gauge it fixes, the CLI.

The end-to-end figure (issue 5: after a synthetic ROM calibration the walk fit is within 1° of the
truth) is the slow test at the bottom; it runs ``mocap.synth``'s ROM, whose first second is the
human rig's ``relaxed`` posture.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from support.poses import random_poses

from mocap import SpecificationError, load_rig
from mocap.errors import FormatError
from mocap.kinematics import forward_kinematics
from mocap.markers import MarkerSet, MarkerSpec, Trajectories
from mocap.rigs import rig_from_dict
from retarget.calibration import CalibrationOptions, calibrate
from retarget.calibration.posture import (
    ReferencePosture,
    choose_reference_frames,
    level_residuals,
    parse_frames,
    posture_cost,
    posture_terms,
    rig_reference_posture,
)

RIG = load_rig("human")
SK = RIG.skeleton
FEET_FLAT = {"ankle_l": [[1, 0, 0], [0, 1, 0]], "ankle_r": [[1, 0, 0], [0, 1, 0]]}


def _random_q(rng, frames):
    lo = np.where(np.isfinite(SK.lower), SK.lower, -1.0)
    hi = np.where(np.isfinite(SK.upper), SK.upper, 1.0)
    return rng.uniform(np.maximum(lo, -1.0), np.minimum(hi, 1.0), (frames, SK.n_dofs))


# --- derivatives -----------------------------------------------------------------------------------
def test_level_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    q = _random_q(rng, 4)
    posture = ReferencePosture.from_degrees({}, level=FEET_FLAT | {"toe_r": [[1, 0, 0]], "wrist_l": [[0.3, 0.4, 0.5]]})
    terms = posture_terms(SK, posture, 4, np.array([0, 3]))
    tilt, J = level_residuals(SK, terms, q)
    num = np.zeros_like(J)
    for d in range(SK.n_dofs):
        dq = np.zeros_like(q)
        dq[:, d] = 1e-6
        num[:, d] = (level_residuals(SK, terms, q + dq)[0] - level_residuals(SK, terms, q - dq)[0]) / 2e-6
    np.testing.assert_allclose(J, num, atol=1e-8)
    # the tilt is the sine of the angle between the direction and the floor, from plain FK
    T = forward_kinematics(SK, q[[0]])[0]
    j = SK.joint_index("wrist_l")
    d = T[j, :3, :3] @ (np.array([0.3, 0.4, 0.5]) / np.linalg.norm([0.3, 0.4, 0.5]))
    assert tilt[5] == pytest.approx(d[2], abs=1e-12)


def test_posture_cost_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    q = _random_q(rng, 3)
    posture = ReferencePosture.from_degrees({"wrist_l_flex": 5.0, "spine_mid_bend": 0.0}, level=FEET_FLAT)
    terms = posture_terms(SK, posture, 3, np.array([1, 2]))
    cost, g, H = posture_cost(SK, terms, q)
    assert cost > 0 and H.shape == (3, SK.n_dofs, SK.n_dofs)
    num = np.zeros_like(q)
    for k in range(3):
        for d in range(SK.n_dofs):
            dq = np.zeros_like(q)
            dq[k, d] = 1e-6
            num[k, d] = (posture_cost(SK, terms, q + dq)[0] - posture_cost(SK, terms, q - dq)[0]) / 2e-6
    np.testing.assert_allclose(g, num, atol=1e-6)
    assert np.all(g[0] == 0.0)  # row 0 holds no posture


def test_feet_flat_in_the_zero_pose():
    posture = rig_reference_posture(RIG.meta)
    terms = posture_terms(SK, posture, 1, np.array([0]))
    tilt, _ = level_residuals(SK, terms, SK.zero_pose(1))
    np.testing.assert_allclose(tilt, 0.0, atol=1e-12)


# --- frames, names, files ----------------------------------------------------------------------------
def test_reference_frames_are_the_still_start_not_a_later_hold():
    rng = np.random.default_rng(2)
    F, M = 200, 5
    x = np.cumsum(rng.normal(0, 0.01, (F, M, 3)), axis=0)  # moving…
    x[:36] = x[36]  # …after standing still for the first 36 frames (0.6 s)…
    x[100:140] = x[100]  # …and holding another pose later, stiller than the start
    x[:36] += rng.normal(0, 0.002, (36, M, 3))  # the sway of someone standing
    x[25, 2] = np.nan  # one of the still frames has a gap
    frames = choose_reference_frames(x, rate=60.0, count=10)
    assert len(frames) == 10 and frames.max() < 40 and 25 not in frames
    assert choose_reference_frames(x, rate=60.0, usable=np.arange(F) >= 30, count=4).min() >= 30
    # within 15 mm of the start, never the later hold
    assert choose_reference_frames(x, rate=60.0, count=100).max() < 40


def test_parse_frames():
    assert parse_frames("0:4") == (0, 1, 2, 3)
    assert parse_frames("3,5,9") == (3, 5, 9)
    for bad in ("a:b", "", "-2,3"):
        with pytest.raises(SpecificationError, match="frames"):
            parse_frames(bad)


def test_the_human_rig_states_its_postures_and_unknown_names_are_errors():
    assert RIG.meta["calibration_posture"] == "relaxed"
    assert set(RIG.meta["calibration_postures"]) == {"relaxed", "T", "A"}
    relaxed = rig_reference_posture(RIG.meta)
    assert dict(relaxed.values)["forearm_l_pron"] == pytest.approx(math.radians(20.0))
    assert {j for j, _ in relaxed.level} == {"ankle_l", "ankle_r"}
    assert dict(rig_reference_posture(RIG.meta, "T").values)["forearm_r_pron"] == 0.0
    with pytest.raises(SpecificationError, match="relaxed, T, A"):
        rig_reference_posture(RIG.meta, "sitting")
    assert rig_reference_posture(load_rig("game").meta) is None
    again = ReferencePosture.from_dict(relaxed.to_dict())
    assert again.level == relaxed.level and again.sigma == pytest.approx(relaxed.sigma)
    np.testing.assert_allclose([v for _, v in again.values], [v for _, v in relaxed.values], atol=1e-15)
    with pytest.raises(SpecificationError, match="degres"):
        ReferencePosture.from_dict({"degres": {}})
    with pytest.raises(SpecificationError, match="knee_x"):
        ReferencePosture.from_degrees({"knee_x": 0}).indices(SK)


def test_a_rig_file_with_a_misspelt_posture_is_refused_with_its_name():
    data = json.loads((__import__("importlib.resources").resources.files("mocap.rigs") / "human.json").read_text())
    data["calibration_postures"]["relaxed"]["degrees"]["wrist_l_flx"] = 0.0
    with pytest.raises(FormatError, match="wrist_l_flx"):
        rig_from_dict(data, source="mine.json")
    data["calibration_postures"]["relaxed"]["degrees"].pop("wrist_l_flx")
    data["calibration_posture"] = "seated"
    with pytest.raises(FormatError, match="seated"):
        rig_from_dict(data, source="mine.json")


def test_synthetic_trials_start_in_the_posture_they_are_named_after():
    """mocap.synth's ROM starts in 'relaxed', its T-pose is 'T' and its A-pose 'A' (within its sway)."""
    from mocap.synth import CaptureSpec, MotionSpec, synthesize

    for motion, name in (("rom", "relaxed"), ("tpose", "T"), ("apose", "A")):
        _, truth = synthesize(CaptureSpec(motion=MotionSpec(motion, seconds=2.0 if motion != "rom" else 66.0,
                                                            rate=30.0)), rng=4)
        posture = rig_reference_posture(RIG.meta, name)
        idx, val = posture.indices(SK)
        q = np.asarray(truth.q)[:30]
        assert np.degrees(np.abs(q[:, idx] - val)).max() < (2.5 if motion == "rom" else 4.0), motion  # sway
        tilt, _ = level_residuals(SK, posture_terms(SK, posture, 30, np.arange(30)), q)
        assert np.degrees(np.arcsin(np.abs(tilt))).max() < 0.5, motion


# --- the gauge it fixes --------------------------------------------------------------------------------
def test_the_posture_fixes_a_hand_whose_markers_are_all_misplaced():
    """The left hand's markers all turned 14° about the wrist's flexion axis: no trial can tell that from
    a wrist flexed 14° less. Without the posture the wrist's zero moves with the markers; with it (the
    subject holds the stated wrist flexion at the start) the wrist angle comes out right."""

    from mocap.rotations import matrix_from_axis_angle
    from retarget.ik import MarkerIK

    rng = np.random.default_rng(5)
    q = random_poses(SK, rng, 400)
    idx, val = rig_reference_posture(RIG.meta).indices(SK)
    q[:20] = q[20]  # the first frames held still…
    q[:20, idx] = val  # …in the stated posture
    flex = SK.dof_names.index("wrist_l_flex")
    R = matrix_from_axis_angle(np.asarray(SK.dofs[flex].axis), math.radians(14.0))
    offsets = RIG.markers.offsets.copy()
    on_hand = [i for i, m in enumerate(RIG.markers.markers) if m.joint == "wrist_l"]
    assert on_hand
    offsets[on_hand] = offsets[on_hand] @ R.T
    true = MarkerSet(SK, tuple(MarkerSpec(m.name, m.joint, tuple(o), m.weight)
                               for m, o in zip(RIG.markers.markers, offsets)))
    x = true.positions(q)
    tr = Trajectories(true.names, x + rng.normal(0, 0.001, x.shape), 60.0)
    errors = {}
    for label, posture in (("none", None), ("relaxed", rig_reference_posture(RIG.meta, frames=range(20)))):
        res = calibrate(tr, RIG.markers, options=CalibrationOptions(n_frames=40, reference_posture=posture))
        fit = MarkerIK(res.marker_set).solve(tr)
        errors[label] = np.degrees(np.abs(fit.q[:, flex] - q[:, flex])).mean()
    assert errors["relaxed"] < 1.0 and errors["none"] > 5.0, errors
    assert res.report["reference_posture"]["max_deviation_deg"] < 3.0


def test_a_subject_not_in_the_posture_is_warned_about():
    rng = np.random.default_rng(6)

    q = random_poses(SK, rng, 300)
    tr = Trajectories(RIG.markers.names, RIG.markers.positions(q) + rng.normal(0, 0.001, (300, 41, 3)), 60.0)
    wrong = ReferencePosture.from_degrees({"elbow_l_flex": 0.0, "hip_r_flex": 0.0, "knee_l_flex": 0.0},
                                          frames=(100, 150), description="legs straight")
    res = calibrate(tr, RIG.markers, options=CalibrationOptions(n_frames=30, reference_posture=wrong))
    assert res.report["reference_posture"]["frames"] == [100, 150]
    assert any("not in the stated reference posture" in w for w in res.warnings)


def test_a_trial_that_does_not_start_still_does_not_get_the_posture():
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize

    walk, _ = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=3.0, rate=60.0),
                                     artifacts=ArtifactSpec(noise_mm=1.0)), rng=8)
    res = calibrate(walk, RIG.markers, options=CalibrationOptions(n_frames=20,
                                                                  reference_posture=rig_reference_posture(RIG.meta)))
    assert res.report["reference_posture"] is None
    assert any("does not start standing still" in w for w in res.warnings)


def test_a_high_rate_trial_that_starts_still_gets_the_posture():
    """At 240 Hz a 0.5 s hold is 120 frames: the hold is judged by its length, not by how many of its
    frames are chosen (30)."""

    rng = np.random.default_rng(9)
    q = random_poses(SK, rng, 720)
    idx, val = rig_reference_posture(RIG.meta).indices(SK)
    q[:120] = q[120]
    q[:120, idx] = val
    tr = Trajectories(RIG.markers.names, RIG.markers.positions(q) + rng.normal(0, 0.001, (720, 41, 3)), 240.0)
    res = calibrate(tr, RIG.markers, options=CalibrationOptions(n_frames=20,
                                                                reference_posture=rig_reference_posture(RIG.meta)))
    assert res.report["reference_posture"] is not None
    assert max(res.report["reference_posture"]["frames"]) < 125
    assert not any("does not start standing still" in w for w in res.warnings)


# --- the command line -----------------------------------------------------------------------------------
def test_cli_posture_options(tmp_path, capsys):
    from mocap.io import save
    from mocap.synth import CaptureSpec, MotionSpec, synthesize
    from retarget.cli import main

    tr, _ = synthesize(CaptureSpec(motion=MotionSpec("tpose", seconds=1.0, rate=30.0)), rng=7)
    trial = tmp_path / "static.trc"
    save(tr, trial)
    out = tmp_path / "s.json"
    assert main(["calibrate", str(trial), "--posture", "T", "-o", str(out), "--report", str(tmp_path / "r.json")]) == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["reference_posture"]["frames"] == "median posture"
    assert rep["reference_posture"]["max_deviation_deg"] < 3.0
    assert "calibration_postures" in json.loads(out.read_text())  # the subject keeps the template's postures
    capsys.readouterr()
    code = main(["calibrate", str(trial), "--posture", "sitting", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "sitting" in err and "relaxed, T, A" in err and "Traceback" not in err
    assert main(["calibrate", str(trial), "--posture", "none", "-o", str(out),
                 "--report", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["reference_posture"] is None


# --- issue 5's figure -------------------------------------------------------------------------------------
@pytest.mark.slow
def test_rom_calibration_then_walk_fit_within_one_degree():
    """Subject ±15 % per segment, markers misplaced ≤ 2 cm, σ = 2 mm, the synthetic ROM (66 s at 30 Hz);
    then IK of an 8 s walk at 120 Hz of the same subject: ≤ 1° mean joint-angle error (all rotation
    DOFs, as the IK issue measures it) and ≤ 5 mm joint centres. Without the posture: ~2°."""
    from mocap.kinematics import joint_positions
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, SubjectSpec, synthesize
    from retarget.ik import MarkerIK
    from retarget.metrics import joint_angle_error

    spec = CaptureSpec(motion=MotionSpec("rom", seconds=66.0, rate=30.0), artifacts=ArtifactSpec(noise_mm=2.0),
                       subject=SubjectSpec(segment_scale=0.15, misplace_m=0.02))
    rom, truth = synthesize(spec, rng=1)
    subject = truth.subject()
    walk, wt = synthesize(spec.replace(motion=MotionSpec("walk", seconds=8.0, rate=120.0), subject=subject), rng=2)
    rot = SK.dof_is_rotation
    figures = {}
    for label, posture in (("relaxed", rig_reference_posture(RIG.meta)), ("none", None)):
        res = calibrate(rom, RIG.markers, options=CalibrationOptions(reference_posture=posture))
        fit = MarkerIK(res.marker_set).solve(walk)
        ang = np.degrees(joint_angle_error(fit.q, wt.q, rot)).mean()
        jc = np.linalg.norm(joint_positions(res.skeleton, fit.q) - wt.joint_positions, axis=-1).mean()
        figures[label] = (ang, jc)
        print(f"\nwalk after calibration, posture {label}: {ang:.3f}° mean, joint centres {jc * 1e3:.2f} mm")
    assert figures["relaxed"][0] <= 1.0 and figures["relaxed"][1] <= 0.005
    assert figures["none"][0] > figures["relaxed"][0] + 0.5
