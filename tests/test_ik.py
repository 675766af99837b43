"""Marker IK against ground truth: accuracy, bounds, robustness, the DLS reference, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from support.ik_captures import DEG, add_spikes, capture, gait_q, human, random_q

from mocap.errors import SpecificationError
from mocap.kinematics import joint_positions
from mocap.markers import Trajectories
from retarget import metrics
from retarget.ik import IKOptions, MarkerIK, match_marker_names

RATE = 120.0

@pytest.fixture(scope="module")
def rig():
    return human()


_SYNTH_CACHE: dict = {}


def synth_capture(motion: str, *, noise_mm: float = 0.0, gaps: float = 0.0, frames: int = 1000, seed: int = 3):
    """``(trajectories, q_true)`` of a ``mocap.synth`` capture of the human rig itself (planted feet)."""
    key = (motion, noise_mm, gaps, frames, seed)
    if key not in _SYNTH_CACHE:
        import mocap.synth as synth
        from mocap.rigs import load_rig

        spec = synth.CaptureSpec(motion=synth.MotionSpec(motion, seconds=(frames - 1) / RATE, rate=RATE),
                                 subject=load_rig("human"),
                                 artifacts=synth.ArtifactSpec(noise_mm=noise_mm, gap_fraction=gaps))
        traj, truth = synth.synthesize(spec, rng=seed)
        assert traj.n_frames == frames
        _SYNTH_CACHE[key] = (traj, np.asarray(truth.q))
    return _SYNTH_CACHE[key]


@pytest.fixture(scope="module")
def solver(rig):
    """The default solver (compiled once per machine, then loaded from the cache)."""
    return MarkerIK(rig[1])


def angle_error_deg(sk, q, q_true):
    return np.degrees(metrics.joint_angle_error(q, q_true, sk.dof_is_rotation))


def joint_error_mm(sk, q, q_true):
    return metrics.joint_position_error(joint_positions(sk, q), joint_positions(sk, q_true)) * 1e3


@pytest.mark.parametrize("kind", ["walk", "run", "random"])
def test_noise_free_fit_is_exact(rig, solver, kind):
    """No noise, no gaps: marker RMS < 0.1 mm and mean joint-angle error < 0.05° (default options).

    walk/run come from ``mocap.synth`` (planted feet, heel strike and push-off); random is smooth
    random motion over a third of every joint's range, facing anywhere."""
    sk, ms = rig
    if kind == "random":
        rng = np.random.default_rng(10)
        q = random_q(sk, 400, RATE, rng=rng)
        tr = capture(ms, q, RATE, rng=rng)
    else:
        tr, q = synth_capture(kind, frames=400)
    r = solver.solve(tr)
    assert np.nanmax(r.marker_rms) < 1e-4
    assert angle_error_deg(sk, r.q, q).mean() < 0.05
    assert set(r.status) == {"converged"}
    assert r.residuals.shape == (400, ms.n_markers) and r.q.shape == (400, sk.n_dofs)
    assert metrics.limit_violations(r.q, sk.lower, sk.upper) == 0


@pytest.mark.slow
@pytest.mark.parametrize("source", ["synth", "own"])
@pytest.mark.parametrize("kind", ["walk", "run"])
def test_noisy_capture_with_gaps(rig, solver, kind, source):
    """σ = 2 mm, 5 % gaps, 1000 frames at 120 Hz: mean joint error ≤ 1°, joint centres ≤ 5 mm, no
    frame fails, and the residuals the report gives are what the returned poses really leave.
    (``synth``: mocap.synth's gait, its gaps log-normal with 30 % as 0.5–2 s stretches; ``own``: this
    suite's generator.)"""
    sk, ms = rig
    if source == "synth":
        tr, q = synth_capture(kind, noise_mm=2.0, gaps=0.05)
    else:
        rng = np.random.default_rng(20 if kind == "walk" else 21)
        q = gait_q(sk, 1000, RATE, kind=kind, rng=rng)
        tr = capture(ms, q, RATE, noise=0.002, gaps=0.05, rng=rng)
    r = solver.solve(tr)
    assert angle_error_deg(sk, r.q, q).mean() <= 1.0
    assert joint_error_mm(sk, r.q, q).mean() <= 5.0
    assert len(r.failing_frames()) == 0 and not np.isin(r.status, ["failed", "too_few_markers"]).any()
    assert metrics.limit_violations(r.q, sk.lower, sk.upper) == 0
    own = metrics.marker_errors(ms.positions(r.q), tr.positions)
    np.testing.assert_allclose(r.residuals, own, atol=1e-12, equal_nan=True)
    assert np.isnan(r.residuals[tr.missing]).all() and not np.isnan(r.residuals[~tr.missing]).any()
    # at the noise floor: the marker RMS is the noise (3 coordinates, less what the fit absorbs)
    assert 2.0 < np.nanmean(r.marker_rms) * 1e3 < 3.5


@pytest.mark.slow
def test_robust_loss_shrugs_off_spikes(rig):
    """20 spikes of 5 cm: Huber keeps the mean joint error within 0.2° of the spike-free fit, and on the
    spiked frames it is better than squared loss; the spikes show in the report as large residuals."""
    sk, ms = rig
    rng = np.random.default_rng(30)
    clean, q = synth_capture("walk", noise_mm=2.0, gaps=0.05)
    spiked_pos, where = add_spikes(clean.positions, 20, 0.05, rng)
    spiked = Trajectories(clean.names, spiked_pos, RATE)
    huber = MarkerIK(ms, options=IKOptions(loss="huber", robust_scale=0.01))
    squared = MarkerIK(ms)
    base = angle_error_deg(sk, huber.solve(clean).q, q).mean()
    r_h = huber.solve(spiked)
    r_s = squared.solve(spiked)
    e_h = angle_error_deg(sk, r_h.q, q)
    e_s = angle_error_deg(sk, r_s.q, q)
    assert abs(e_h.mean() - base) <= 0.2
    frames = np.unique(where[:, 0])
    assert e_h[frames].mean() < e_s[frames].mean()
    # honest residuals: a robust fit leaves the spike in the residual instead of bending the pose to it
    at_spikes_h = r_h.residuals[where[:, 0], where[:, 1]]
    at_spikes_s = r_s.residuals[where[:, 0], where[:, 1]]
    assert np.median(at_spikes_h) > 0.04 and np.median(at_spikes_h) > np.median(at_spikes_s)


def test_casadi_and_dls_reference_agree(rig):
    """Noise-free: the compiled LM and the textbook DLS (both without temporal damping, the same
    per-frame least-squares problem) agree to < 0.1° on every DOF of every frame."""
    from retarget.ik.dls import solve_points

    sk, ms = rig
    rng = np.random.default_rng(40)
    q = gait_q(sk, 120, RATE, kind="run", rng=rng)
    tr = capture(ms, q, RATE, rng=rng)
    lm = MarkerIK(ms, options=IKOptions(damping=0.0, passes=1)).solve(tr)
    start = np.clip(q + rng.normal(0, 2 * DEG, q.shape), sk.lower, sk.upper)  # near, not at, the truth
    dls = solve_points(sk, ms.joints, ms.offsets, tr.positions, start, damping=1e-4, tolerance=1e-10)
    assert dls.converged.all()
    diff = np.degrees(np.abs(lm.q - dls.q)[:, sk.dof_is_rotation])
    assert diff.max() < 0.1
    # the default (damped, two-pass) solver is within a small lag of the same answer
    default = MarkerIK(ms).solve(tr)
    assert np.degrees(np.abs(default.q - dls.q)[:, sk.dof_is_rotation]).mean() < 0.05


def test_first_frame_starts_from_the_rigid_fit_of_the_pelvis(rig, solver):
    """A subject walking along −Y, turned 90° from the rest pose, with bent knees: no wrong basin."""
    sk, ms = rig
    rng = np.random.default_rng(50)
    q = gait_q(sk, 60, RATE, kind="run", rng=rng)
    yaw = sk.dof_index("pelvis_yaw")
    q[:, yaw] -= np.pi / 2
    r = solver.solve(capture(ms, q, RATE, rng=rng))
    assert r.reinitialised[0] and not r.reinitialised[1:].any()
    assert angle_error_deg(sk, r.q, q).max() < 1.0


def test_initial_pose_recovers_the_root_transform(rig, solver):
    sk, ms = rig
    q = sk.zero_pose()[0]
    q[:3] = [1.0, -2.0, 0.05]
    q[sk.dof_index("pelvis_yaw")] = 2.8
    q[sk.dof_index("pelvis_tilt")] = 0.3
    q[sk.dof_index("pelvis_list")] = -0.2
    x = ms.positions(q)[0]
    q0 = solver.initial_pose(x, np.ones(ms.n_markers))
    root = sk.dof_joint == sk.roots[0]
    np.testing.assert_allclose(q0[root], q[root], atol=1e-10)


def test_long_pelvis_gap_restarts_from_the_rigid_fit(rig, solver):
    sk, ms = rig
    rng = np.random.default_rng(60)
    q = gait_q(sk, 200, RATE, rng=rng)
    x = ms.positions(q)
    pelvis = [ms.names.index(n) for n in ("LASI", "RASI", "LPSI", "RPSI")]
    x[80:110, pelvis] = np.nan  # 30 frames without the pelvis
    r = solver.solve(Trajectories(ms.names, x, RATE))
    assert r.reinitialised[0] and r.reinitialised[110]
    assert not r.reinitialised[1:110].any()
    assert angle_error_deg(sk, r.q[110:], q[110:]).mean() < 0.05


def test_frames_with_fewer_than_three_markers_are_reported_not_fatal(rig, solver):
    sk, ms = rig
    rng = np.random.default_rng(70)
    q = gait_q(sk, 100, RATE, rng=rng)
    x = ms.positions(q)
    x[40:45] = np.nan
    x[40:45, :2] = ms.positions(q[40:45])[:, :2]  # only two markers left
    r = solver.solve(Trajectories(ms.names, x, RATE))
    assert list(r.status[40:45]) == ["too_few_markers"] * 5
    np.testing.assert_array_equal(r.q[40:45], np.broadcast_to(r.q[39], (5, sk.n_dofs)))  # pose carried
    assert set(range(40, 45)) <= set(r.failing_frames().tolist())
    rep = r.report()
    assert rep["unsolved_frames"] == [40, 41, 42, 43, 44] and rep["status_counts"]["too_few_markers"] == 5
    assert rep["marker_rms_mm"][40] is not None  # the two markers' residuals are still reported
    assert angle_error_deg(sk, r.q[50:], q[50:]).mean() < 0.05


def test_mismatched_marker_names_say_what_is_missing(rig, solver):
    sk, ms = rig
    x = ms.positions(sk.zero_pose())
    names = tuple(f"X{i}" for i in range(ms.n_markers - 2)) + ms.names[:2]
    with pytest.raises(SpecificationError) as err:
        solver.solve(Trajectories(names, x, RATE), source="walk.c3d")
    msg = str(err.value)
    assert "walk.c3d" in msg and "only 2 marker name(s)" in msg and "need at least 3" in msg
    assert "missing from the capture: " in msg and "LBHD" in msg
    assert "not in the marker set (ignored): X0" in msg


def test_partial_match_with_subject_prefixes_and_case(rig, solver):
    sk, ms = rig
    q = sk.zero_pose(3)
    x = ms.positions(q)
    names = [f"Subject1:{n}" for n in ms.names]
    names[5] = ms.names[5].lower()
    names[6] = "EXTRA"  # unknown to the marker set; ms.names[6] is then missing
    r = solver.solve(Trajectories(tuple(names), x, RATE))
    assert r.match.missing == (ms.names[6],) and r.match.unknown == ("EXTRA",)
    assert r.match.renamed["Subject1:LASI"] == "LASI" and r.match.renamed[ms.names[5].lower()] == ms.names[5]
    assert np.isnan(r.residuals[:, 6]).all()
    rep = r.report()
    assert rep["markers"]["missing_from_capture"] == [ms.names[6]]


def test_match_marker_names_prefers_exact_names():
    m = match_marker_names(["lasi", "LASI", "RASI", "C7"], ["LASI", "RASI", "C7"])
    assert list(m.indices) == [1, 2, 3] and m.unknown == ("lasi",) and not m.renamed


@pytest.mark.parametrize("bad", [{"method": "newton"}, {"loss": "l1"}, {"damping": -1.0},
                                 {"passes": 3}, {"min_markers": 2}, {"robust_scale": 0.0}])
def test_bad_options_raise_with_the_alternatives(bad):
    with pytest.raises(SpecificationError):
        IKOptions(**bad)
    with pytest.raises(SpecificationError, match="lm, ipopt, sqp"):
        IKOptions(method="newton")


def test_ipopt_and_sqp_reference_give_the_same_answer(rig):
    """The NLP back ends solve the same problem: same poses on a short noisy clip (one pass each)."""
    sk, ms = rig
    rng = np.random.default_rng(80)
    q = gait_q(sk, 25, RATE, rng=rng)
    tr = capture(ms, q, RATE, noise=0.002, rng=rng)
    ref = MarkerIK(ms, options=IKOptions(passes=1, rel_tolerance=1e-10)).solve(tr)
    for method in ("ipopt", "sqp"):
        r = MarkerIK(ms, options=IKOptions(method=method, passes=1)).solve(tr)
        assert np.degrees(np.abs(r.q - ref.q)[:, sk.dof_is_rotation]).max() < 0.05, method
        assert metrics.limit_violations(r.q, sk.lower, sk.upper) == 0


def test_poses_at_their_limits_stay_inside(rig, solver):
    """Truth outside the limits (a knee hyper-extended by 10°): the fit sits exactly on the bound."""
    sk, ms = rig
    q = gait_q(sk, 60, RATE, rng=np.random.default_rng(90))
    knee = sk.dof_index("knee_l_flex")
    q_bad = q.copy()
    q_bad[20:40, knee] = -10 * DEG
    r = solver.solve(Trajectories(ms.names, ms.positions(q_bad), RATE))
    assert metrics.limit_violations(r.q, sk.lower, sk.upper, tol=0.0) == 0
    assert np.all(r.q[25:35, knee] == sk.lower[knee])


def test_report_has_the_documented_fields(rig, solver):
    sk, ms = rig
    rng = np.random.default_rng(100)
    q = gait_q(sk, 30, RATE, rng=rng)
    rep = solver.solve(capture(ms, q, RATE, noise=0.001, rng=rng)).report()
    for key in ("frames", "rate", "marker_rms_mm", "marker_max_mm", "per_marker_rms_mm", "limit_violations",
                "seconds", "frames_per_second", "solver", "thresholds", "failing_frames", "iterations", "status"):
        assert key in rep
    assert rep["frames"] == 30 and len(rep["marker_rms_mm"]) == 30
    assert rep["thresholds"] == {"rms_mm": 20.0, "max_mm": 40.0}
    assert set(rep["per_marker_rms_mm"]) == set(ms.names)
    assert rep["solver"]["method"] == "lm"
    import json

    json.dumps(rep, allow_nan=False)


def test_solve_frame_for_interactive_use(rig, solver):
    sk, ms = rig
    q = gait_q(sk, 2, RATE, rng=np.random.default_rng(110))
    x = ms.positions(q)
    first = solver.solve_frame(x[0])
    assert first.status == "converged" and np.nanmax(first.distances) < 1e-4
    second = solver.solve_frame(x[1], q_start=first.q, q_prev=first.q)
    assert np.degrees(np.abs(second.q - q[1])[sk.dof_is_rotation]).max() < 0.5


def test_a_subject_turning_more_than_half_a_turn(rig, solver):
    """Yaw from 0 to 300° (limits ±360°): both passes follow it and their average is the truth."""
    sk, ms = rig
    rng = np.random.default_rng(120)
    q = gait_q(sk, 240, RATE, rng=rng)
    q[:, sk.dof_index("pelvis_yaw")] = np.linspace(0.0, np.radians(300.0), 240)
    r = solver.solve(capture(ms, q, RATE, rng=rng))
    assert angle_error_deg(sk, r.q, q).mean() < 0.05
    np.testing.assert_allclose(r.q[:, sk.dof_index("pelvis_yaw")], q[:, sk.dof_index("pelvis_yaw")], atol=1e-3)


def test_automatic_damping_follows_the_noise(rig, solver):
    """λ = gain · σ̂²: the floor on a clean capture (fitted without lag), 1e-3 at σ = 2 mm."""
    sk, ms = rig
    rng = np.random.default_rng(130)
    q = gait_q(sk, 200, RATE, rng=rng)
    clean = solver.solve(capture(ms, q, RATE, rng=rng))
    noisy = solver.solve(capture(ms, q, RATE, noise=0.002, rng=rng))
    assert clean.solver["damping_automatic"] and clean.solver["damping"] == pytest.approx(IKOptions().min_damping)
    assert noisy.solver["noise_estimate_mm"] == pytest.approx(2.0, rel=0.05)
    assert noisy.solver["damping"] == pytest.approx(1e-3, rel=0.1)
    fixed = MarkerIK(ms, options=IKOptions(damping=5e-4)).solve(capture(ms, q, RATE, rng=rng))
    assert fixed.solver["damping"] == 5e-4 and not fixed.solver["damping_automatic"]


def test_an_empty_capture_is_a_specification_error(rig, solver):
    _, ms = rig
    with pytest.raises(SpecificationError, match="empty.c3d: no frames"):
        solver.solve(Trajectories(ms.names, np.zeros((0, ms.n_markers, 3)), RATE), source="empty.c3d")
