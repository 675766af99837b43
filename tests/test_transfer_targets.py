"""Synthetic walking, running and jumping retargeted to the built-in characters and robots.

Acceptance: foot skating ≤ 2 mm (mean sliding per contact phase, beside the plain rotation copy's
figure), floor penetration ≤ 2 mm, no joint-limit violations — on the exact synthetic motions and on
synthetic captures fitted by marker IK; for ``robot_arm`` the tool follows the hand within a
millimetre where the hand is within reach.
"""

from __future__ import annotations

import numpy as np
import pytest
from support.transfer_motions import synth_motion

from mocap.errors import SpecificationError
from mocap.rigs import load_rig
from retarget.motion_transfer import TransferOptions, transfer

MOTIONS = ("walk", "run", "jump")


@pytest.fixture(scope="module")
def motions():
    return {name: synth_motion(name, seconds=2.0, rate=50.0)[0] for name in MOTIONS}


def _check_feet(report, *, skating_mm=2.0):
    assert report["contact_phases"] > 0
    assert report["foot_skating_mm"] <= skating_mm, report["foot_skating_mm"]
    assert report["foot_skating_mm"] < report["foot_skating_naive_mm"]
    assert report["floor_penetration_mm"] <= 2.0
    assert report["limit_violations"] == 0
    assert report["ik"]["failures"] == 0


@pytest.fixture(scope="module")
def fitted():
    """Synthetic captures (2 mm marker noise, 5 % gaps) fitted by marker IK and low-passed at 10 Hz,
    as the pipeline hands them to the transfer: their feet jitter where the truth stands still."""
    from mocap.filtering import lowpass_motion
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
    from retarget.ik import MarkerIK

    ik = MarkerIK(load_rig("human").markers)
    out = {}
    for name in MOTIONS:
        spec = CaptureSpec(motion=MotionSpec(name, seconds=3.0, rate=60.0),
                           artifacts=ArtifactSpec(noise_mm=2.0, gap_fraction=0.05))
        traj, _ = synthesize(spec, rng=3)
        out[name] = lowpass_motion(ik.solve(traj).motion, 10.0)
    return out


@pytest.mark.parametrize("target", ["game", "humanoid_robot"])
@pytest.mark.parametrize("name", MOTIONS)
def test_marker_fitted_captures(fitted, name, target):
    """The feet held although the source's own jitter (the naive copy slides 5-65 mm per phase), and
    although the game character's feet cannot match the source's heel, ball and toe heights at once."""
    r = transfer(fitted[name], target)
    _check_feet(r.report)


@pytest.mark.parametrize("name", MOTIONS)
def test_humanoid_robot(motions, name):
    r = transfer(motions[name], "humanoid_robot")
    _check_feet(r.report)
    assert r.report["root_scale"] == pytest.approx(0.51 / 0.85, rel=1e-3)  # its legs over the subject's
    assert "clavicle_l" not in r.report["mapping"] and r.report["mapping"]["knee_l"] == "l_knee"


@pytest.mark.parametrize("name", MOTIONS)
def test_game_character(motions, name):
    r = transfer(motions[name], "game")
    _check_feet(r.report)
    assert r.report["joint_angle_difference_deg"]["mean"] < 3.0


def test_robot_arm_tracks_the_right_hand(motions):
    r = transfer(motions["walk"], "robot_arm")
    rep = r.report
    assert rep["mode"] == "end_effector" and rep["mapping"] == {"wrist_r": "end_effector"}
    assert rep["reachable_frames"] == r.motion.n_frames
    assert rep["end_effector_error_median_mm"] < 0.1 and rep["end_effector_error_max_mm"] < 1.0
    assert rep["limit_violations"] == 0 and rep["foot_skating_mm"] is None


def test_hands_option_pulls_the_wrists(motions):
    m = motions["walk"]
    plain = transfer(m, "humanoid_robot").report["end_effector_error_mm"]
    hands = transfer(m, "humanoid_robot", options=TransferOptions(hands=True)).report
    assert hands["end_effector_error_mm"] < plain
    assert hands["limit_violations"] == 0 and hands["foot_skating_mm"] <= 2.0


def test_plain_rotation_copy_option(motions):
    r = transfer(motions["walk"], "humanoid_robot", options=TransferOptions(contacts=False))
    assert np.array_equal(r.motion.q, r.naive.q)
    assert r.report["ik"]["frames_solved"] == 0


def test_report_holds_the_required_keys(motions):
    rep = transfer(motions["jump"], "humanoid_robot").report
    for key in ("foot_skating_mm", "foot_skating_naive_mm", "floor_penetration_mm", "limit_violations",
                "end_effector_error_mm", "jitter", "mapping", "joint_angle_difference_deg"):
        assert key in rep
    assert isinstance(rep["limit_violations"], int)


def test_no_common_joints_is_a_clear_error(motions):
    with pytest.raises(SpecificationError, match="mapping file"):
        transfer(motions["walk"], load_rig("car").skeleton)


def test_bad_options_are_rejected():
    with pytest.raises(SpecificationError, match="modes"):
        TransferOptions(mode="fly")
    with pytest.raises(SpecificationError, match="root_scale"):
        TransferOptions(root_scale=-1.0)
