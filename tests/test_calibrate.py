"""Skeleton fitting: the CasADi model, the joint solver, frame selection, reports, and synthetic truth.

The synthetic subjects here are made in this file (scaled segments, markers misplaced along the skin,
random smooth poses within the limits, noise), so the tests do not depend on ``mocap.synth``'s motions.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from support.poses import random_poses

from mocap import SpecificationError, load_rig
from mocap.kinematics import (
    attached_point_positions,
    forward_kinematics,
    joint_positions,
)
from mocap.markers import MarkerSet, MarkerSpec, Trajectories
from mocap.rigs import rig_from_file
from retarget.calibration import CalibrationOptions, calibrate, save_subject, subject_rig_dict
from retarget.calibration.frames import estimate_uniform_scale, is_static, select_frames
from retarget.calibration.joint_solver import JointProblem, solve_joint, solve_joint_ipopt
from retarget.calibration.model import CalibrationModel, mirror_joint_name, parameter_sd
from retarget.calibration.poses import fit_poses

RIG = load_rig("human")


# --- synthetic subjects ----------------------------------------------------------------------------
#: Segments that share one length factor (as in ``mocap.synth``): a segment is named by the joint it
#: starts at, and the offsets of that joint's children scale with it, as do the markers on it.
GROUPS = {"spine_lower": "trunk", "spine_mid": "trunk", "spine_upper": "trunk", "elbow": "forearm",
          "forearm": "forearm", "ankle": "foot", "toe": "foot"}


def synthetic_subject(rng, spread=0.15, misplace=0.02, rig=RIG):
    """``(true MarkerSet, body scales (J,))``: one length factor per segment group, left = right; each
    marker scaled with its segment, then moved up to ``misplace`` m tangentially to the skin."""
    sk = rig.skeleton
    group = [GROUPS.get(n.removesuffix("_l").removesuffix("_r"), n.removesuffix("_l").removesuffix("_r"))
             for n in sk.joint_names]
    factor = {g: rng.uniform(1 - spread, 1 + spread) for g in sorted(set(group))}
    seg = np.array([factor[g] for g in group])  # (J,) the segment starting at each joint
    f = np.where(sk.parents >= 0, seg[np.maximum(sk.parents, 0)], 1.0)
    skeleton = sk.with_offsets(sk.offsets * f[:, None])
    nominal = rig.markers.offsets * seg[rig.markers.joints][:, None]
    d = rng.normal(size=nominal.shape)
    n = nominal / np.maximum(np.linalg.norm(nominal, axis=1, keepdims=True), 1e-9)
    d -= (d * n).sum(1, keepdims=True) * n
    d *= misplace * np.sqrt(rng.uniform(size=(len(d), 1))) / np.linalg.norm(d, axis=1, keepdims=True)
    true = MarkerSet(skeleton, tuple(MarkerSpec(m.name, m.joint, tuple(o), m.weight)
                                     for m, o in zip(rig.markers.markers, nominal + d)))
    return true, seg


def capture(markers, q, rng, sigma=0.002, rate=60.0):
    x = markers.positions(q)
    return Trajectories(markers.names, x + rng.normal(0.0, sigma, x.shape), rate)


# --- the model ----------------------------------------------------------------------------------------
def test_model_marker_positions_match_numpy_forward_kinematics():
    rng = np.random.default_rng(0)
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    q = rng.uniform(-1, 1, (4, RIG.skeleton.n_dofs))
    scale = rng.uniform(0.8, 1.2, model.n_scales)
    offsets = RIG.markers.offsets + rng.normal(0, 0.01, RIG.markers.offsets.shape)
    sk = model.scaled_skeleton(scale)
    expected = attached_point_positions(forward_kinematics(sk, q), RIG.markers.joints, offsets)
    np.testing.assert_allclose(model.marker_positions(q, scale, offsets), expected, atol=1e-12)
    origins = np.asarray(model.joints(q[1], scale)).T
    np.testing.assert_allclose(origins, joint_positions(sk, q[1]), atol=1e-12)


def test_frame_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    D, S, M = RIG.skeleton.n_dofs, model.n_scales, RIG.markers.n_markers
    q = rng.uniform(-0.7, 0.7, (1, D))
    scale = rng.uniform(0.9, 1.1, S)
    off = RIG.markers.offsets.copy()
    _, J = model.jacobians(q, scale, off)
    z = np.concatenate([q[0], scale, off.ravel()])
    h = 1e-6
    for col in rng.choice(D + S + 3 * M, 25, replace=False):
        zp, zm = z.copy(), z.copy()
        zp[col] += h
        zm[col] -= h
        xp = model.marker_positions(zp[:D], zp[D:D + S], zp[D + S:].reshape(M, 3))[0]
        xm = model.marker_positions(zm[:D], zm[D:D + S], zm[D + S:].reshape(M, 3))[0]
        np.testing.assert_allclose(J[0][:, col], (xp - xm).ravel() / (2 * h), atol=1e-7)
    # several frames at once (the evaluation is bound to arrays per frame count): each frame's
    # positions and Jacobian as when that frame is evaluated alone
    qs = rng.uniform(-0.7, 0.7, (3, D))
    xs, Js = model.jacobians(qs, scale, off)
    np.testing.assert_allclose(xs, model.marker_positions(qs, scale, off), rtol=0, atol=1e-14)
    for f in range(3):
        x1, J1 = model.jacobians(qs[f:f + 1], scale, off)
        np.testing.assert_allclose(Js[f], J1[0], rtol=0, atol=1e-14)


def test_casadi_functions_have_python_names():
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    assert model.markers.name_in() == ["q", "scale", "offset"]
    assert model.frame_jacobian.name_out() == ["positions", "jacobian"]
    assert model.joints.name_in() == ["q", "scale"]


def test_length_parameters_body_scales_and_pairs():
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    assert "pelvis" not in model.length_names  # the root's offset is the translation DOFs' business
    assert len(model.length_names) == RIG.skeleton.n_joints - 1
    B = model.body_scale_matrix()
    np.testing.assert_allclose(B.sum(axis=1), 1.0)
    # a thigh marker scales with the thigh (the knee's offset), a head marker with the neck->head segment
    n = model.length_names
    assert B[RIG.skeleton.joint_index("hip_l"), n.index("knee_l")] == 1.0
    assert B[RIG.skeleton.joint_index("head"), n.index("head")] == 1.0
    sym = {(n[a], n[b]) for a, b in model.symmetric_pairs()}
    assert ("knee_l", "knee_r") in sym and ("elbow_l", "elbow_r") in sym and len(sym) == 9
    chain = {(n[a], n[b]) for a, b in model.chain_pairs()}
    assert ("wrist_l", "forearm_l") in chain and ("spine_upper", "spine_mid") in chain
    assert ("knee_l", "hip_l") not in chain  # pelvis half-width and thigh are not one line
    dofs = RIG.skeleton.dof_names
    coupled = {(dofs[i], dofs[k]) for i, k, _ in model.coupled_dofs()}
    assert ("spine_mid_flex", "spine_lower_flex") in coupled and ("head_flex", "neck_flex") in coupled
    assert not any(a.startswith(("knee", "ankle", "elbow")) for a, _ in coupled)


@pytest.mark.parametrize("name, other", [("knee_l", "knee_r"), ("hip_R", "hip_L"), ("LeftArm", "RightArm"),
                                         ("thigh.L", "thigh.R"), ("pelvis", None)])
def test_mirror_joint_name(name, other):
    assert mirror_joint_name(name) == other


def test_parameter_sd_is_infinite_along_null_directions():
    info = np.diag([4.0, 1.0, 0.0])
    sd = parameter_sd(info, 2.0)
    np.testing.assert_allclose(sd[:2], [1.0, 2.0])
    assert math.isinf(sd[2])


# --- the joint solver -------------------------------------------------------------------------------------
def _small_problem(rng, K=3):
    """A noisy two-link planar arm with one length parameter per link and two markers per link."""
    from mocap import Dof, Skeleton

    sk = Skeleton(("base", "upper", "lower"), np.array([-1, 0, 1]),
                  np.array([[0, 0, 0], [0, 0, 0.3], [0.4, 0, 0]], float), None,
                  ((), (Dof("shoulder", "rotation", (0, 1, 0), -2, 2), Dof("twist", "rotation", (1, 0, 0), -1, 1)),
                   (Dof("elbow", "rotation", (0, 1, 0), 0, 2.5),)), name="arm")
    ms = MarkerSet(sk, (MarkerSpec("a", "upper", (0.1, 0.03, 0.0)), MarkerSpec("b", "upper", (0.3, -0.03, 0.0)),
                        MarkerSpec("c", "lower", (0.1, 0.03, 0.0)), MarkerSpec("d", "lower", (0.3, 0.0, 0.02)),
                        MarkerSpec("e", "lower", (0.2, -0.03, 0.0))))
    model = CalibrationModel(sk, ms)
    q_true = rng.uniform([-1.5, -0.8, 0.2], [1.5, 0.8, 2.2], (K, 3))
    s_true = np.array([1.1, 0.9])
    o_true = ms.offsets + rng.normal(0, 0.01, ms.offsets.shape)
    y = model.marker_positions(q_true, s_true, o_true) + rng.normal(0, 0.001, (K, ms.n_markers, 3))
    P = model.n_shape
    A = np.vstack([np.hstack([np.zeros((3 * ms.n_markers, 2)), np.eye(3 * ms.n_markers)]) / 0.02,
                   np.hstack([np.eye(2), np.zeros((2, 3 * ms.n_markers))]) / 0.2])
    b = np.concatenate([ms.offsets.ravel() / 0.02, np.ones(2) / 0.2])
    pb = JointProblem(y=y, w=np.ones((K, ms.n_markers)), noise=0.005, prior_A=A, prior_b=b,
                      pose_prior=np.eye(3) * 1e-3, q_lower=sk.lower, q_upper=sk.upper,
                      theta_lower=np.concatenate([[0.5, 0.5], ms.offsets.ravel() - 0.1]),
                      theta_upper=np.concatenate([[1.5, 1.5], ms.offsets.ravel() + 0.1]))
    q0 = np.clip(q_true + rng.normal(0, 0.2, q_true.shape), sk.lower, sk.upper)
    theta0 = np.concatenate([[1.0, 1.0], ms.offsets.ravel()])
    assert theta0.size == P
    return model, pb, q0, theta0, s_true


def test_structured_levenberg_marquardt_reaches_the_ipopt_optimum():
    rng = np.random.default_rng(3)
    model, pb, q0, theta0, s_true = _small_problem(rng, K=6)
    lm = solve_joint(model, pb, q0, theta0, max_iter=200)
    ip = solve_joint_ipopt(model, pb, q0, theta0)
    assert lm.converged and ip.converged
    assert lm.cost == pytest.approx(ip.cost, rel=1e-6)
    np.testing.assert_allclose(lm.theta[:2], ip.theta[:2], atol=1e-5)
    np.testing.assert_allclose(lm.theta[:2], s_true, atol=0.02)


def test_joint_limits_are_bounds():
    rng = np.random.default_rng(4)
    model, pb, q0, theta0, _ = _small_problem(rng, K=4)
    y = pb.y.copy()
    # ask for an elbow beyond its upper limit: the solution sits on the bound, not past it
    q_bad = np.array([[0.3, 0.0, 3.0]] * 4)
    y[:] = model.marker_positions(q_bad, [1.0, 1.0], model.marker_set.offsets)
    sol = solve_joint(model, pb._replace(y=y), q0, theta0)
    assert np.all(sol.q[:, 2] <= model.skeleton.upper[2] + 1e-12)
    assert np.isclose(sol.q[:, 2], model.skeleton.upper[2]).all()


# --- trial analysis ----------------------------------------------------------------------------------------
def test_select_frames_prefers_complete_frames_and_spreads_over_the_motion():
    rng = np.random.default_rng(5)
    q = random_poses(RIG.skeleton, rng, 300)
    tr = capture(RIG.markers, q, rng)
    pos = tr.positions.copy()
    pos[::3, 5] = np.nan  # a third of the frames lose a marker
    chosen = select_frames(pos, 20)
    assert len(chosen) == 20 and len(set(chosen)) == 20
    assert not np.isnan(pos[chosen]).any()
    assert np.ptp(chosen) > 200  # spread, not a clump
    np.testing.assert_array_equal(chosen, select_frames(pos, 20))  # deterministic


def test_is_static():
    rng = np.random.default_rng(6)
    q = RIG.skeleton.zero_pose(100)
    q[:, 0] = np.linspace(0, 0.05, 100)  # swaying is still static
    assert is_static(capture(RIG.markers, q, rng).positions)
    assert not is_static(capture(RIG.markers, random_poses(RIG.skeleton, rng, 100), rng).positions)


def test_uniform_scale_from_the_height():
    rng = np.random.default_rng(7)
    sk = RIG.skeleton.scaled(1.1)
    ms = MarkerSet(sk, tuple(MarkerSpec(m.name, m.joint, tuple(np.array(m.offset) * 1.1)) for m in RIG.markers.markers))
    tr = capture(ms, sk.zero_pose(20), rng)
    assert estimate_uniform_scale(tr.positions, RIG.markers) == pytest.approx(1.1, rel=0.01)
    res = calibrate(tr, RIG.markers, options=CalibrationOptions(height=1.1 * 1.8))
    assert res.report["uniform_scale"] == pytest.approx(1.1 * 1.8 / _template_height(), rel=1e-9)


def _template_height():
    x = RIG.markers.positions(RIG.skeleton.zero_pose())[0]
    return float(np.ptp(x[:, 2]))


def test_fit_poses_recovers_poses_of_the_true_geometry():
    rng = np.random.default_rng(8)
    q = random_poses(RIG.skeleton, rng, 200)[::20]
    y = RIG.markers.positions(q)
    q_fit = fit_poses(RIG.skeleton, RIG.markers.joints, RIG.markers.offsets, RIG.markers.weights, y)
    rms = np.sqrt(np.mean(np.sum((RIG.markers.positions(q_fit) - y) ** 2, -1), 1))
    assert np.all(rms < 1e-3)


# --- options and errors -----------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value", [("n_frames", 0), ("noise", 0.0), ("offset_prior", -1.0),
                                          ("scale_bounds", (1.2, 1.5)), ("symmetry", 0.0), ("height", -1.7),
                                          ("solver", "newton"), ("initial_poses", "magic"), ("chain_prior", math.inf)])
def test_invalid_options_are_refused(field, value):
    with pytest.raises(SpecificationError, match=field):
        CalibrationOptions(**{field: value})


def test_a_trial_without_the_marker_set_s_markers_is_refused_by_name():
    tr = Trajectories(("A", "B", "LASI"), np.zeros((5, 3, 3)), 100.0)
    with pytest.raises(SpecificationError, match="share only 1 marker name"):
        calibrate(tr, RIG.markers)


def test_bad_explicit_frames_are_refused():
    rng = np.random.default_rng(9)
    tr = capture(RIG.markers, RIG.skeleton.zero_pose(10), rng)
    with pytest.raises(SpecificationError, match="frames"):
        calibrate(tr, RIG.markers, options=CalibrationOptions(frames=[3, 99]))


# --- what the report says ---------------------------------------------------------------------------------
def test_static_trial_warns_what_it_cannot_determine_and_still_helps():
    rng = np.random.default_rng(10)
    true, _ = synthetic_subject(rng)
    tr = capture(true, true.skeleton.zero_pose(60), rng)  # a T-pose held for a second
    res = calibrate(tr, RIG.markers)
    assert res.report["static"] is True
    assert any(w.startswith("static trial") and "range-of-motion" in w for w in res.warnings)
    assert set(res.report["undetermined"]) == {"lengths", "offsets", "still_joints"}
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    L = np.linalg.norm(res.skeleton.offsets[model.length_joints], axis=1)
    L_true = np.linalg.norm(true.skeleton.offsets[model.length_joints], axis=1)
    L_uniform = model.nominal_lengths() * res.report["uniform_scale"]
    assert np.median(np.abs(L - L_true)) < np.median(np.abs(L_uniform - L_true))
    assert res.report["residuals"]["rms_mm"] < 3.0


def test_gaps_absent_markers_and_unseen_limbs_are_reported():
    rng = np.random.default_rng(11)
    true, _ = synthetic_subject(rng)
    q = random_poses(true.skeleton, rng, 240)
    q[:, RIG.skeleton.dof_slice("knee_r")] = 0.2  # a joint that never moves
    tr = capture(true, q, rng)
    keep = [n for n in tr.names if n not in ("RFIN", "RTOE")]  # two markers absent
    pos = tr.select(keep).positions.copy()
    pos[rng.uniform(size=pos.shape[:2]) < 0.05] = np.nan  # 5 % gaps
    tr = Trajectories(tuple(keep), pos, tr.rate)
    res = calibrate(tr, RIG.markers, options=CalibrationOptions(n_frames=15))
    text = " ".join(res.warnings)
    assert "RFIN" in res.report["trial"]["markers_absent"] and "RTOE" in text
    assert "knee_r" in res.report["undetermined"]["still_joints"] and "knee_r" in text
    assert "toe_r" in text  # no marker on or beyond the right toe any more
    # the absent markers keep their nominal placement, scaled with their segment
    m = res.marker_set.names.index("RTOE")
    j = RIG.skeleton.joint_index("toe_r")
    np.testing.assert_allclose(res.marker_set.offsets[m], RIG.markers.offsets[m] * res.body_scales[j])


def test_subject_json_round_trips_through_the_rig_loader(tmp_path):
    rng = np.random.default_rng(12)
    true, _ = synthetic_subject(rng)
    tr = capture(true, random_poses(true.skeleton, rng, 200), rng)
    res = calibrate(tr, RIG.markers, options=CalibrationOptions(n_frames=10))
    path = tmp_path / "subject.json"
    save_subject(res, path, sites=RIG.sites, template_meta=RIG.meta)
    rig = rig_from_file(path)
    np.testing.assert_allclose(rig.skeleton.offsets, res.skeleton.offsets, atol=1e-12)
    np.testing.assert_allclose(rig.markers.offsets, res.marker_set.offsets, atol=1e-12)
    assert rig.skeleton.dof_names == RIG.skeleton.dof_names
    np.testing.assert_allclose(rig.skeleton.lower, RIG.skeleton.lower)
    heel = rig.site("heel_sole_l")
    j = RIG.skeleton.joint_index("ankle_l")
    np.testing.assert_allclose(heel.offset, np.array(RIG.site("heel_sole_l").offset) * res.body_scales[j])
    cal = rig.meta["calibration"]
    assert cal["residual_rms_mm"] == pytest.approx(res.report["residuals"]["rms_mm"])
    assert set(cal["per_marker_rms_mm"]) == set(RIG.markers.names)
    assert rig.meta["rest_pose"] == RIG.meta["rest_pose"]
    json.dumps(res.report, allow_nan=False)  # the report is plain JSON
    assert load_rig(str(path)).skeleton.n_joints == RIG.skeleton.n_joints
    d = subject_rig_dict(res)
    assert d["units"] == "m" and d["up"] == "Z"


# --- accuracy on a synthetic range-of-motion trial --------------------------------------------------------
LIMBS = ("shoulder", "elbow", "hip", "knee", "ankle")
ON_LIMBS = ("pelvis", "hip", "knee", "shoulder", "elbow")  # bodies whose markers a ROM trial pins down


def _rom_and_walk(seed):
    """(template markers, ROM trial, true subject MarkerSet, body scales or None, walk trial, walk q, walk
    joint centres): mocap.synth's ``rom`` and ``walk`` when available, else this file's stand-ins."""
    try:
        from mocap.synth import (
            ArtifactSpec,
            CaptureSpec,
            MotionSpec,
            SubjectSpec,
            synthesize,
        )
    except ImportError:
        synthesize = None
    if synthesize is not None:
        spec = CaptureSpec(motion=MotionSpec("rom", seconds=66.0, rate=30.0), artifacts=ArtifactSpec(noise_mm=2.0),
                           subject=SubjectSpec(segment_scale=0.15, misplace_m=0.02))
        rom, truth = synthesize(spec, rng=seed)
        subject = truth.subject()
        walk, wt = synthesize(spec.replace(motion=MotionSpec("walk", seconds=4.0, rate=60.0), subject=subject),
                              rng=seed + 1)
        return rom, subject.markers, walk, wt.q, wt.joint_positions
    rng = np.random.default_rng(seed)
    true, _ = synthetic_subject(rng)
    rom = capture(true, random_poses(true.skeleton, rng, 900), rng)
    q_walk = random_poses(true.skeleton, rng, 240, amplitude=0.5)
    return rom, true, capture(true, q_walk, rng), q_walk, joint_positions(true.skeleton, q_walk)


@pytest.mark.slow
def test_range_of_motion_calibration_recovers_lengths_and_offsets_and_the_walk_fit():
    """Subject scaled ±15 % per segment, markers misplaced up to 2 cm, σ = 2 mm, a ROM trial; then IK
    of a walk of the same subject with the calibrated model."""
    from retarget.ik import MarkerIK
    from retarget.metrics import joint_angle_error

    rom, true, walk, q_walk, joints_walk = _rom_and_walk(1)
    res = calibrate(rom, RIG.markers)
    model = CalibrationModel(RIG.skeleton, RIG.markers)
    names = model.length_names
    err_len = np.abs(np.linalg.norm(res.skeleton.offsets[model.length_joints], axis=1)
                     - np.linalg.norm(true.skeleton.offsets[model.length_joints], axis=1)) * 1e3
    err_off = np.linalg.norm(res.marker_set.offsets - true.offsets, axis=1) * 1e3
    limb = np.array([n.startswith(LIMBS) for n in names])
    on_limbs = np.array([RIG.skeleton.joint_names[j].startswith(ON_LIMBS) for j in RIG.markers.joints])
    print(f"\nlengths: median {np.median(err_len):.2f} mm, max {err_len.max():.2f} mm, limbs max "
          f"{err_len[limb].max():.2f} mm; offsets: median {np.median(err_off):.2f} mm, max {err_off.max():.2f} mm, "
          f"pelvis, legs and arms max {err_off[on_limbs].max():.2f} mm")
    assert np.median(err_len) <= 3.0
    assert err_len[limb].max() <= 3.0
    assert np.median(err_off) <= 5.0
    assert err_off[on_limbs].max() <= 6.0
    for n in ("knee_l", "ankle_r", "elbow_l", "shoulder_r", "hip_l"):  # what a ROM trial exercises
        assert n not in res.report["undetermined"]["lengths"], n

    rot = RIG.skeleton.dof_is_rotation
    errors = {}
    for label, ms in (("calibrated", res.marker_set), ("true subject", true)):
        fit = MarkerIK(ms).solve(walk)
        ang = np.degrees(joint_angle_error(fit.q, q_walk, rot)).mean()
        varying = np.degrees(np.std(fit.q - q_walk, axis=0)[rot]).mean()  # once each DOF's constant offset is removed
        jc = np.linalg.norm(joint_positions(ms.skeleton, fit.q) - joints_walk, axis=-1).mean()
        errors[label] = ang, varying, jc
        print(f"walk fit, {label}: joint angles {ang:.2f}° mean ({varying:.2f}° varying over time), joint centres "
              f"{jc * 1e3:.2f} mm mean, marker RMS {np.nanmean(fit.marker_rms) * 1e3:.2f} mm")
    ang, varying, jc = errors["calibrated"]
    assert jc <= 0.005
    assert ang <= 3.0  # most of it constant offsets of DOFs whose zero the markers cannot pin (see the report)
    assert varying <= errors["true subject"][1] + 0.5


def test_cli_refuses_a_motion_file_as_the_trial(tmp_path, capsys):
    """A .bvh loads as a Motion, not markers: exit 2 with a message, no traceback, nothing written."""
    from mocap.io import save
    from mocap.motion import Motion
    from retarget.cli import main

    sk = load_rig("human").skeleton
    bvh = tmp_path / "walk.bvh"
    save(Motion(sk, sk.zero_pose(5), 60.0), bvh)
    out = tmp_path / "subject.json"
    assert main(["calibrate", str(bvh), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "walk.bvh: expected marker trajectories" in err and "Motion" in err
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("rig", ["human", "small"])
def test_block_normal_equations_equal_the_dense_jacobian_products(rig):
    """The joint solver forms the offset blocks of its normal equations block by block (a marker moves
    with its own offset only): they must equal JᵀJ and Jᵀr of the full Jacobian, gaps weighted out."""
    from retarget.calibration.joint_solver import _normal_equations

    rng = np.random.default_rng(11)
    if rig == "small":
        model, pb, q, theta, _ = _small_problem(rng, K=4)
    else:
        model = CalibrationModel(RIG.skeleton, RIG.markers)
        K, M, D, P = 5, RIG.markers.n_markers, RIG.skeleton.n_dofs, model.n_shape
        q = RIG.skeleton.zero_pose(K) + rng.normal(0.0, 0.2, (K, D))
        theta = np.concatenate([np.ones(model.n_scales), RIG.markers.offsets.ravel()]) + rng.normal(0.0, 0.01, P)
        w = (rng.random((K, M)) > 0.2).astype(float)
        y = model.marker_positions(q, theta[:model.n_scales], theta[model.n_scales:].reshape(M, 3))
        y = y + rng.normal(0.0, 0.01, y.shape)
        A = rng.normal(size=(7, P))
        pb = JointProblem(y=y, w=w, noise=0.004, prior_A=A, prior_b=rng.normal(size=7),
                          pose_prior=np.eye(D) * 1e-3, q_lower=RIG.skeleton.lower, q_upper=RIG.skeleton.upper,
                          theta_lower=theta - 1, theta_upper=theta + 1)
    S, M, D = model.n_scales, model.marker_set.n_markers, model.skeleton.n_dofs
    x, J = model.jacobians(q, theta[:S], theta[S:].reshape(M, 3))
    sw = np.sqrt(np.repeat(pb.w, 3, axis=1)) / pb.noise
    J = J * sw[..., None]
    r = (x - pb.y).reshape(q.shape[0], -1) * sw
    Jq, Jt = J[..., :D], J[..., D:]
    H_qq, H_qt, H_tt, g_q, g_t = _normal_equations(model, pb, q, theta)
    scale = np.abs(J).max() ** 2
    np.testing.assert_allclose(H_qt, Jq.transpose(0, 2, 1) @ Jt, rtol=0, atol=1e-12 * scale)
    Jt2 = Jt.reshape(-1, Jt.shape[-1])
    np.testing.assert_allclose(H_tt, Jt2.T @ Jt2 + pb.prior_A.T @ pb.prior_A, rtol=0, atol=1e-12 * scale)
    g_ref = Jt2.T @ r.ravel() + pb.prior_A.T @ (pb.prior_A @ theta - pb.prior_b)
    np.testing.assert_allclose(g_t, g_ref, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(g_q, (Jq.transpose(0, 2, 1) @ r[..., None])[..., 0] + q @ pb.pose_prior,
                               rtol=0, atol=1e-12 * scale)  # (no posture prior in these problems)
    assert H_qq.shape == (q.shape[0], D, D)
