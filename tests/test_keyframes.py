"""retarget.keyframes: the error bound, optimal vs greedy vs brute force, contacts, the uniform baseline.

Every bound is checked independently of the search: the keys are reconstructed into ``q`` and run
through :func:`mocap.kinematics.forward_kinematics`, here in the test.
"""

import itertools

import numpy as np
import pytest
from support.keyframe_motions import MOTION_NAMES, make_motion, synth_motions

import retarget.keyframes as kf
from mocap import Dof, Motion, Skeleton, SpecificationError
from mocap.keyframes import Keyframes
from mocap.kinematics import attached_point_positions, forward_kinematics
from retarget.contacts import contact_key_frames, detect_foot_contacts
from retarget.foot_points import foot_joints
from retarget.keyframes import (
    extract_keyframes,
    measurement_points,
    search,
    span_errors,
    uniform_baseline,
    uniform_keyframes,
)

SLACK = 1e-9  # metres of rounding


def measured_error(motion: Motion, keys: Keyframes, *, tips: bool = True) -> np.ndarray:
    """(F, P) metres, computed here: reconstruct, FK, compare."""
    pts = measurement_points(motion.skeleton, tips=tips)
    ref = attached_point_positions(forward_kinematics(motion.skeleton, motion.q), *pts)
    rec = attached_point_positions(forward_kinematics(motion.skeleton, keys.reconstruct()), *pts)
    return np.linalg.norm(rec - ref, axis=-1)


def test_all_names_exist():
    for name in kf.__all__:
        assert hasattr(kf, name), name


@pytest.mark.parametrize("interp", ["slerp", "cubic"])
@pytest.mark.parametrize("name", MOTION_NAMES)
def test_bound_holds_on_every_frame_of_every_test_motion(name, interp):
    m, contacts = make_motion(name)
    r = extract_keyframes(m, 0.01, method="greedy", interpolation=interp, contacts=contacts)
    err = measured_error(m, r.keys)
    assert err.max() <= 0.01 + SLACK
    assert np.isclose(err.max(), r.max_error) and r.keys.frames[0] == 0 and r.keys.frames[-1] == m.n_frames - 1
    assert r.n_keys < m.n_frames / 2


@pytest.mark.parametrize("interp", ["slerp", "cubic"])
@pytest.mark.parametrize("name", MOTION_NAMES)
def test_optimal_holds_the_bound_and_never_needs_more_keys_than_greedy(name, interp):
    m, contacts = make_motion(name, duration=1.0)
    g = extract_keyframes(m, 0.008, method="greedy", interpolation=interp, contacts=contacts)
    o = extract_keyframes(m, 0.008, method="optimal", interpolation=interp, contacts=contacts)
    assert measured_error(m, o.keys).max() <= 0.008 + SLACK
    assert o.n_keys <= g.n_keys == o.greedy_keys
    assert o.exhaustive


@pytest.fixture(scope="module")
def synth():
    return synth_motions(seconds=2.0)


@pytest.mark.parametrize("interp", ["slerp", "cubic"])
def test_synthetic_generator_motions_hold_the_bound(synth, interp):
    for name, m, contacts in synth:
        r = extract_keyframes(m, 0.01, method="greedy", interpolation=interp, contacts=contacts)
        assert measured_error(m, r.keys).max() <= 0.01 + SLACK, name
        assert set(contact_key_frames(contacts).tolist()) <= set(r.keys.frames.tolist())


@pytest.fixture(scope="module", params=["synth", "test"])
def walk(request):
    """The synthetic walk at 120 Hz (4 s) and its contacts: mocap.synth's and the test suite's own."""
    if request.param == "synth":
        motions = {n: (m, c) for n, m, c in synth_motions(seconds=4.0)}
        return motions["walk"]
    return make_motion("walk", rate=120.0)


def test_walk_at_10mm_keeps_at_most_10_percent_and_halves_uniform_sampling(walk):
    m, contacts = walk
    assert m.rate == pytest.approx(120.0, rel=1e-3)
    r = extract_keyframes(m, 0.01, method="optimal", interpolation="cubic", contacts=contacts)
    assert r.ratio <= 0.10, r.report()
    assert measured_error(m, r.keys).max() <= 0.01 + SLACK
    # uniform sampling (down-sampling + cubic playback) at the same max error, found by bisection
    u = uniform_baseline(m, r.max_error, interpolation="cubic")
    assert u.max_error <= r.max_error
    assert u.n_keys >= 2 * r.n_keys, (u.n_keys, r.n_keys)
    # slerp keeps more keys at 10 mm (every swing needs several) but still beats uniform sampling
    s = extract_keyframes(m, 0.01, method="greedy", interpolation="slerp", contacts=None)
    us = uniform_baseline(m, s.max_error, interpolation="slerp")
    assert us.n_keys > 1.3 * s.n_keys


def test_uniform_baseline_bisection_meets_the_target_and_the_count_below_fails(walk):
    m, _ = walk
    m = m.frames(slice(0, 241))
    target = 0.006
    u = uniform_baseline(m, target, interpolation="slerp")
    assert u.max_error <= target
    keys = uniform_keyframes(m, u.n_keys - 1, interpolation="slerp")
    assert measured_error(m, keys).max() > target
    fitted = uniform_baseline(m, target, interpolation="cubic", tangents="fitted")
    assert measured_error(m, Keyframes.from_motion(m, fitted.frames, interpolation="cubic")).max() <= target


# --- optimal against brute force ----------------------------------------------------------------
def brute_force_minimum(m: Motion, tol: float, interp: str, forced=()) -> int:
    """Fewest keys (ends and ``forced`` included) whose reconstruction is within ``tol``, by enumeration.

    Which spans ``i → j`` are feasible is measured here, span by span, on the reconstruction of keys
    ``{0, i, j, F−1}`` (the interpolation inside a span depends on its two keys only); every subset of
    frames is then tried in order of size, and the winner is checked on its full reconstruction.
    """
    F = m.n_frames
    ok = np.ones((F, F), dtype=bool)
    for i in range(F - 1):
        for j in range(i + 2, F):
            keys = Keyframes.from_motion(m, sorted({0, i, j, F - 1}), interpolation=interp)
            ok[i, j] = measured_error(m, keys)[i + 1:j].max() <= tol + SLACK
    base = sorted({0, F - 1, *forced})
    free = [f for f in range(1, F - 1) if f not in base]
    for extra in range(len(free) + 1):
        for combo in itertools.combinations(free, extra):
            frames = sorted(base + list(combo))
            if all(ok[a, b] for a, b in itertools.pairwise(frames)):
                keys = Keyframes.from_motion(m, frames, interpolation=interp)
                assert measured_error(m, keys).max() <= tol + SLACK
                return len(frames)
    raise AssertionError("every frame as a key always works")


def one_dof_track(x_cm):
    sk = Skeleton(("root",), np.array([-1]), np.zeros((1, 3)), None, ((Dof("tx", "translation", (1, 0, 0)),),))
    return Motion(sk, np.array(x_cm, float)[:, None] * 0.01, 30.0)


def test_optimal_handles_non_monotone_feasibility_where_greedy_does_not():
    # span 0→2 fails at frame 1 (chord 0.6 vs 1.9) but 0→3 is feasible (chord 1, 2 vs 1.9, 1.2)
    m = one_dof_track([0.0, 1.9, 1.2, 3.0])
    g = extract_keyframes(m, 0.01, method="greedy", interpolation="slerp", contacts=None, tips=False)
    o = extract_keyframes(m, 0.01, method="optimal", interpolation="slerp", contacts=None, tips=False)
    assert g.n_keys == 4 and o.n_keys == 2 == brute_force_minimum(m, 0.01, "slerp")
    np.testing.assert_array_equal(o.keys.frames, [0, 3])


@pytest.mark.parametrize("name, start, interp, tol", [
    ("walk", 0, "slerp", 0.03), ("run", 7, "slerp", 0.05), ("jump", 21, "slerp", 0.02),
    ("walk", 14, "cubic", 0.004), ("run", 28, "cubic", 0.006), ("jump", 21, "cubic", 0.004)])
def test_optimal_equals_brute_force_on_small_clips(name, start, interp, tol):
    m, _ = make_motion(name, rate=40.0)
    clip = m.frames(slice(start, start + 16))
    o = extract_keyframes(clip, tol, method="optimal", interpolation=interp, contacts=None)
    assert 3 <= o.n_keys <= 12  # a non-trivial search
    assert o.n_keys == brute_force_minimum(clip, tol, interp)
    assert o.n_keys <= o.greedy_keys
    if (name, interp) == ("jump", "slerp"):
        assert o.n_keys < o.greedy_keys  # a real clip where greedy is not optimal


def test_optimal_equals_brute_force_with_forced_keys():
    m, _ = make_motion("walk", rate=40.0)
    clip = m.frames(slice(10, 24))
    contacts = np.zeros((clip.n_frames, 2), dtype=bool)
    contacts[4:9, 0] = True
    o = extract_keyframes(clip, 0.02, method="optimal", interpolation="slerp", contacts=contacts)
    assert {4, 8} <= set(o.keys.frames.tolist())
    assert o.n_keys == brute_force_minimum(clip, 0.02, "slerp", forced=(4, 8))


@pytest.mark.parametrize("interp", ["slerp", "cubic"])
def test_root_cut_offs_never_drop_a_feasible_span(interp):
    m, _ = make_motion("run", rate=60.0, duration=1.2)
    tol = 0.01
    points = measurement_points(m.skeleton)
    ev = span_errors.PoseSpanErrors(m, interp, tol, points)
    F = m.n_frames
    root = ev.ref[:, [0]]
    cut = (search._root_cone_limits(root, 0, F - 1, tol, F) if interp == "slerp"
           else search._root_cubic_limits(root, m.rate, 0, F - 1, tol, F))
    assert np.any(cut < F - 1)  # it does prune
    for i in range(0, F - 2, 3):
        beyond = np.arange(cut[i] + 1, F)
        if beyond.size:
            assert np.all(ev.edge_errors(i, beyond) > 1.0), i


# --- contacts ---------------------------------------------------------------------------------------
def test_contact_runs_force_keys_and_pin_the_feet():
    m, contacts = make_motion("walk")
    r = extract_keyframes(m, 0.01, method="optimal", interpolation="cubic", contacts=contacts)
    forced = contact_key_frames(contacts)
    assert forced.size >= 8 and set(forced.tolist()) <= set(r.keys.frames.tolist())
    np.testing.assert_array_equal(r.forced_frames, forced)
    # the feet are exactly where they were when they plant and lift
    sk = m.skeleton
    feet = [sk.joint_index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]
    rec = forward_kinematics(sk, r.keys.reconstruct())[:, feet][..., :3, 3]
    ref = forward_kinematics(sk, m.q)[:, feet][..., :3, 3]
    np.testing.assert_allclose(rec[forced], ref[forced], atol=1e-9)


def test_contact_key_frames_are_run_starts_and_ends():
    c = np.zeros((12, 2), dtype=bool)
    c[2:5, 0] = True
    c[7:12, 1] = True
    c[0, 1] = True
    np.testing.assert_array_equal(contact_key_frames(c), [0, 2, 4, 7, 11])


def test_detector_finds_the_walks_contacts():
    m, truth = make_motion("walk")
    found = detect_foot_contacts(m)
    assert found.shape == truth.shape
    assert (found == truth).mean() > 0.9
    assert found[:, 0].any() and found[:, 1].any() and not found.all()


def test_foot_joints_by_name():
    from mocap import load_rig

    left, right = foot_joints(load_rig("human").skeleton)
    sk = load_rig("human").skeleton
    assert {sk.joint_names[j] for j in left} == {"ankle_l", "toe_l"}
    assert {sk.joint_names[j] for j in right} == {"ankle_r", "toe_r"}
    left, right = foot_joints(load_rig("game").skeleton)
    assert "LeftFoot" in [load_rig("game").skeleton.joint_names[j] for j in left]


# --- per-joint keys, tips, options ------------------------------------------------------------------
@pytest.mark.parametrize("interp", ["slerp", "cubic"])
def test_per_joint_keys_hold_the_bound(interp):
    m, contacts = make_motion("jump", duration=1.0)
    r = extract_keyframes(m, 0.01, method="greedy", interpolation=interp, contacts=contacts, per_joint=True)
    assert r.keys.joint_frames is not None
    assert measured_error(m, r.keys).max() <= 0.01 + SLACK
    counts = [r.keys.joint_key_frames(j).size for j in range(m.skeleton.n_joints)]
    assert min(counts) < max(counts)  # joints really do get their own keys
    assert r.report()["joint_keys"] == r.keys.n_joint_keys()


def test_tips_bound_the_leaf_rotations():
    m, _ = make_motion("sway", duration=2.0)
    with_tips = extract_keyframes(m, 0.01, method="greedy", contacts=None)
    joints_only = extract_keyframes(m, 0.01, method="greedy", contacts=None, tips=False)
    assert measured_error(m, with_tips.keys, tips=True).max() <= 0.01 + SLACK
    assert measured_error(m, joints_only.keys, tips=False).max() <= 0.01 + SLACK
    assert with_tips.n_keys >= joints_only.n_keys
    joints, offsets = measurement_points(m.skeleton)
    names = {m.skeleton.joint_names[j] for j, o in zip(joints, offsets) if np.any(o)}
    assert names == {"head", "wrist_l", "wrist_r", "toe_l", "toe_r"}


def test_max_span_caps_spans_and_is_reported():
    m, _ = make_motion("sway", duration=2.0)
    r = extract_keyframes(m, 0.01, method="optimal", interpolation="slerp", contacts=None, max_span=12)
    assert np.diff(r.keys.frames).max() <= 12 and not r.exhaustive


def test_report_fields():
    m, contacts = make_motion("jump", duration=1.0)
    rep = extract_keyframes(m, 0.01, method="greedy", contacts=contacts).report()
    for key in ("frames", "keys", "ratio", "max_error_mm", "mean_error_mm", "seconds"):
        assert key in rep
    assert rep["frames"] == m.n_frames and rep["ratio"] == pytest.approx(rep["keys"] / rep["frames"])
    assert 0 <= rep["mean_error_mm"] <= rep["max_error_mm"] <= 10.0 + 1e-6


def test_bad_options_raise_specification_errors():
    m, _ = make_motion("jump", duration=0.5)
    with pytest.raises(SpecificationError, match="tolerance"):
        extract_keyframes(m, -1.0)
    with pytest.raises(SpecificationError, match="unknown method 'best'; use one of greedy, optimal"):
        extract_keyframes(m, 0.01, method="best")
    with pytest.raises(SpecificationError, match="unknown interpolation"):
        extract_keyframes(m, 0.01, interpolation="squad")
    with pytest.raises(SpecificationError, match="contacts must have shape"):
        extract_keyframes(m, 0.01, contacts=np.zeros((3, 2), bool))
    with pytest.raises(SpecificationError, match="max_span"):
        extract_keyframes(m, 0.01, max_span=0)


def test_single_and_two_frame_motions():
    m, _ = make_motion("jump", duration=0.5)
    for n in (1, 2):
        r = extract_keyframes(m.frames(slice(0, n)), 0.01, contacts=None)
        assert r.n_keys == n and r.max_error == 0.0


def test_keyframe_json_round_trip(tmp_path):
    m, contacts = make_motion("jump", duration=1.0)
    r = extract_keyframes(m, 0.01, method="greedy", interpolation="cubic", contacts=contacts)
    path = tmp_path / "keys.json"
    kf.save_keyframes_json(r.keys, path, report=r.report())
    back = kf.load_keyframes_json(path)
    np.testing.assert_allclose(back.reconstruct(), r.keys.reconstruct(), atol=1e-12)
    assert back.interpolation == "cubic" and back.n_frames == m.n_frames
    (tmp_path / "bad.json").write_text("{not json")
    from mocap.errors import FormatError

    with pytest.raises(FormatError, match="bad.json"):
        kf.load_keyframes_json(tmp_path / "bad.json")


@pytest.mark.parametrize("rig", ["human", "game", "humanoid_robot", "robot_arm", "car"])
def test_search_kinematics_equal_the_reference_fk(rig):
    from mocap import load_rig
    from mocap.channels import channel_layout, channels_from_q
    from retarget.keyframes.channel_kinematics import ChannelKinematics

    sk = load_rig(rig).skeleton
    rng = np.random.default_rng(3)
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    q = rng.uniform(lo, hi, (7, sk.n_dofs))
    pts = measurement_points(sk)
    fast = ChannelKinematics(sk, pts).positions(channels_from_q(channel_layout(sk), q))
    ref = attached_point_positions(forward_kinematics(sk, q), *pts)
    np.testing.assert_allclose(fast, ref, atol=1e-12)
