"""Properties of the transfer: identity, uniform scale, rest pose and up axis, DOF projection,
contact detection and the motion metrics."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from support.transfer_motions import (
    angle_deg,
    bone_directions,
    real_bvh,
    synth_motion,
    wrapped,
)

from mocap.rigs import load_rig, rig_from_dict
from mocap.units import ZUP_FROM_YUP
from retarget import metrics as mm
from retarget.contacts import ContactOptions, contact_phases, detect_contacts
from retarget.motion_transfer import TransferOptions, transfer
from retarget.motion_transfer.dof_projection import (
    project_rotations,
    rotation_from_dofs,
    unwrap_within_limits,
)

ROTATION_ONLY = TransferOptions(contacts=False)


@pytest.fixture(scope="module")
def walk():
    return synth_motion("walk", seconds=1.6, rate=50.0)


# --- identity and scale ------------------------------------------------------------------------
def test_identity_rotation_copy_is_exact(walk):
    m, _ = walk
    r = transfer(m, m.skeleton, options=ROTATION_ONLY)
    assert np.abs(r.motion.q - m.q).max() < 1e-6


@pytest.mark.slow
def test_identity_transfer_of_an_ik_fit_keeps_the_toes():
    """An IK-fitted walk (σ 2 mm) retargeted onto its own skeleton comes back: joints within 1e-3 of
    the walk's extent (issue 14), toes within 2.5° (95th percentile; issue 14 asks 2°: what is left is
    the fit's own 2-4° toe jitter in foot-flat, which the holds flatten). Each of these broke it
    once: the ball held on the foot segment, which rolls forward as the heel rises (toes flattened at
    push-off, 95th percentile 34°); a foot's second point placed by a shape from one frame (joints
    moved by 1.2 % of the extent); a landing ramp toward a point's own correction while the heel
    already held the foot, and a full-weight toe tip (the ankle rolled by 5-13° at heel strike,
    1.45e-3 of the extent)."""
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize
    from retarget.ik import MarkerIK
    from retarget.pipeline.stages import LOWPASS_HZ, smooth_fit

    traj, truth = synthesize(CaptureSpec(motion=MotionSpec("walk", seconds=5.0, rate=120.0),
                                         artifacts=ArtifactSpec(noise_mm=2.0)), rng=1)
    m = smooth_fit(MarkerIK(truth.subject().markers).solve(traj).motion, LOWPASS_HZ)
    r = transfer(m, m.skeleton)
    sk = m.skeleton
    toes = [sk.dof_index(n) for n in ("toe_l_flex", "toe_r_flex")]
    toe_change = np.degrees(np.abs(r.motion.q[:, toes] - m.q[:, toes]))
    P0, P1 = m.joint_positions(), r.motion.joint_positions()
    extent = np.ptp(P0.reshape(-1, 3), axis=0).max()
    moved = np.linalg.norm(P1 - P0, axis=-1).max() / extent
    print(f"toes p95 {np.percentile(toe_change, 95):.2f} deg, max {toe_change.max():.2f}; joints max {moved:.2e} of the extent")
    assert np.percentile(toe_change, 95) < 2.5 and toe_change.max() < 5.0
    assert moved < 1e-3 and r.report["limit_violations"] == 0
    # the holds still take the fit's jitter out of the planted feet (the source's own skating: 17 mm)
    assert r.report["foot_skating_mm"] < 0.3


def test_identity_with_contacts_is_exact(walk):
    """Feet the source plants exactly stay where they are: the contact IK has nothing to do."""
    m, truth = walk
    r = transfer(m, load_rig("human"), source_contacts=truth)
    assert np.abs(r.motion.q - m.q).max() < 1e-6
    assert r.report["foot_skating_mm"] < 1e-3 and r.report["limit_violations"] == 0


@pytest.mark.parametrize("name", ["walk", "run", "jump"])
def test_identity_with_detected_contacts_is_exact(name):
    """Contacts detected on the source itself: they start where a point has come to rest and end where
    it starts to move (a ball rolling off the floor as the heel rises is not held), the anchors are
    where the points rest and the heights theirs, so the contact IK has nothing to do."""
    m, _ = synth_motion(name, seconds=2.0, rate=50.0)
    r = transfer(m, load_rig("human"))
    assert r.report["contact_phases"] > 0 and r.report["ik"]["frames_solved"] == 0
    assert np.abs(r.motion.q - m.q).max() < 1e-6
    assert r.report["foot_skating_mm"] < 1e-3


@pytest.mark.parametrize("given", [True, False], ids=["given", "detected"])
@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_uniformly_scaled_copy_keeps_angles_and_scales_the_root(walk, factor, given):
    m, truth = walk
    r = transfer(m, m.skeleton.scaled(factor), source_contacts=truth if given else None)
    rot = m.skeleton.dof_is_rotation
    assert r.report["root_scale"] == pytest.approx(factor)
    assert np.abs(r.motion.q[:, rot] - m.q[:, rot]).max() < 1e-6
    assert np.abs(r.motion.q[:, ~rot] - factor * m.q[:, ~rot]).max() < 1e-6 * factor


@pytest.mark.parametrize("name", ["cmu_131_01_3dsmax_scaled_m.bvh", "animdrawings_rokoko_jesse_dance.bvh"])
def test_bvh_identity_and_scale(name):
    """Euler channels without limits: the same rotations come back (angles equal modulo 2π)."""
    m = real_bvh(name, frames=60)
    rot = m.skeleton.dof_is_rotation
    opts = TransferOptions(contacts=False, floor_offset=False)
    for factor in (1.0, 0.5):
        r = transfer(m, m.skeleton.scaled(factor) if factor != 1.0 else m.skeleton, options=opts)
        assert np.abs(wrapped(r.motion.q[:, rot] - m.q[:, rot])).max() < 1e-6
        assert np.abs(r.motion.q[:, ~rot] - factor * m.q[:, ~rot]).max() < 1e-6


# --- rest pose, up axis, facing --------------------------------------------------------------
def _human_dict() -> dict:
    return json.loads(resources.files("mocap.rigs").joinpath("human.json").read_text())


def _apose_human():
    d = _human_dict()
    for j in d["joints"]:
        if j["name"] in ("shoulder_l", "shoulder_r"):
            sign = -1.0 if j["name"].endswith("_l") else 1.0
            j["rest_rotation"] = Rotation.from_euler("x", sign * 45, degrees=True).as_matrix().tolist()
            for dof in j["dofs"]:
                dof.pop("limits_deg", None)
    d["name"] = "human_apose"
    return rig_from_dict(d, source="human_apose")


def _yup_human():
    d = _human_dict()
    assert d.get("up", "Z") == "Z" and d.get("units", "m") == "m"
    C = ZUP_FROM_YUP
    to_file = C.T  # a Z-up vector written in Y-up file coordinates

    def axis(a):
        from mocap.rigs import _axis

        return (to_file @ _axis(a, "test")).tolist()

    for j in d["joints"]:
        j["offset"] = (to_file @ np.asarray(j.get("offset", [0, 0, 0]), float)).tolist()
        if j.get("rest_rotation") is not None:
            j["rest_rotation"] = (C.T @ np.asarray(j["rest_rotation"]) @ C).tolist()
        for dof in j.get("dofs", []):
            dof["axis"] = axis(dof["axis"])
    for key in ("markers", "sites"):
        for x in d.get(key, []):
            x["offset"] = (to_file @ np.asarray(x["offset"], float)).tolist()
    d["up"], d["name"] = "Y", "human_yup"
    return rig_from_dict(d, source="human_yup")


def _facing_y_human():
    d = _human_dict()
    d["joints"][0]["rest_rotation"] = Rotation.from_euler("z", 90, degrees=True).as_matrix().tolist()
    d["name"] = "human_facing_y"
    return rig_from_dict(d, source="human_facing_y")


def _bvh_human(motion):
    from mocap.io import bvh

    return bvh.parse(bvh.to_text(motion).encode(), source="human.bvh").skeleton


@pytest.mark.parametrize("variant", ["apose", "yup", "facing_y", "bvh"])
def test_rest_pose_and_axes_do_not_change_world_bone_directions(walk, variant):
    m, _ = walk
    target = {"apose": lambda: _apose_human(), "yup": lambda: _yup_human(), "facing_y": lambda: _facing_y_human(),
              "bvh": lambda: _bvh_human(m)}[variant]()
    r = transfer(m, target, options=ROTATION_ONLY)
    joints = [n for n in m.skeleton.joint_names if m.skeleton.children(m.skeleton.joint_index(n))]
    d_src = bone_directions(m.skeleton, m.q, joints)
    d_tgt = bone_directions(r.motion.skeleton, r.motion.q, joints)
    assert angle_deg(d_src, d_tgt).max() < 0.5
    assert r.report["limit_violations"] == 0


# --- DOF projection -----------------------------------------------------------------------------
@pytest.mark.parametrize("axes", [[[0, -1, 0], [1, 0, 0], [0, 0, 1]], [[0, 0, 1], [1, 0, 0], [0, 1, 0]],
                                  [[1, 0, 0], [0, 0, -1], [0, 1, 0]]])
def test_three_orthogonal_axes_reproduce_any_rotation(axes):
    axes = np.array(axes, float)
    R = Rotation.random(200, random_state=3).as_matrix()
    inf = np.full(3, np.inf)
    q = project_rotations(axes, R, -inf, inf)
    assert np.abs(rotation_from_dofs(axes, q) - R).max() < 1e-9


def test_one_dof_projection_is_the_best_angle_within_limits():
    rng = np.random.default_rng(0)
    axis = np.array([[0.0, 1.0, 0.0]])
    R = Rotation.from_rotvec(rng.normal(size=(100, 3))).as_matrix()
    lo, hi = np.radians([0.0]), np.radians([135.0])
    q = project_rotations(axis, R, lo, hi)[:, 0]
    grid = np.linspace(lo[0], hi[0], 2701)
    Rg = rotation_from_dofs(axis, grid[:, None])
    best = grid[np.argmax(np.einsum("gab,fab->fg", Rg, R), axis=1)]  # max trace(Rgᵀ R)
    assert np.all((q >= lo[0]) & (q <= hi[0]))
    assert np.abs(q - best).max() < 2 * (grid[1] - grid[0])


def test_bounded_projection_stays_inside_the_limits_and_near_the_best():
    axes = np.array([[0, 0, 1.0], [1, 0, 0], [0, -1, 0]])  # the robot hip: yaw, roll, pitch
    lo, hi = np.radians([-30, -20, -30]), np.radians([30, 35, 110])
    rng = np.random.default_rng(1)
    q_true = rng.uniform(lo - 0.3, hi + 0.3, size=(300, 3))
    R = rotation_from_dofs(axes, q_true)
    q = project_rotations(axes, R, lo, hi)
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    relative = np.einsum("fab,fcb->fac", rotation_from_dofs(axes, q), R)
    cost = np.linalg.norm(Rotation.from_matrix(relative).as_rotvec(), axis=1)
    clipped = np.clip(q_true, lo, hi)
    cost_clip = np.linalg.norm(Rotation.from_matrix(
        np.einsum("fab,fcb->fac", rotation_from_dofs(axes, clipped), R)).as_rotvec(), axis=1)
    assert np.all(cost <= cost_clip + 1e-9)  # never worse than clipping the true angles
    inside = np.all((q_true >= lo) & (q_true <= hi), axis=1)
    assert np.abs(q[inside] - q_true[inside]).max() < 1e-8  # exact where the rotation is reachable


def test_projection_keeps_one_euler_branch_over_a_smooth_motion():
    """An elbow flexing through 90° about the middle axis: no π flips of the other two angles."""
    axes = np.array([[0, -1.0, 0], [1, 0, 0], [0, 0, 1]])
    t = np.linspace(0, 1, 200)
    R = rotation_from_dofs(axes, np.stack([0.05 * np.sin(6 * t), np.radians(60 + 60 * t), 0.05 * t], axis=1))
    inf = np.full(3, np.inf)
    q = project_rotations(axes, R, -inf, inf)
    assert np.abs(np.diff(q, axis=0)).max() < 0.05


def test_unwrap_within_limits():
    q = np.array([[3.0], [-3.1], [-3.0]])
    u = unwrap_within_limits(q, np.array([-2 * np.pi]), np.array([2 * np.pi]))
    assert np.allclose(u[:, 0], [3.0, -3.1 + 2 * np.pi, -3.0 + 2 * np.pi])
    kept = unwrap_within_limits(q, np.array([-np.pi]), np.array([np.pi]))
    assert np.allclose(kept, q)


# --- contacts ----------------------------------------------------------------------------------
def test_contact_detection_finds_the_synthetic_truth(walk):
    m, truth = walk
    r = transfer(m, m.skeleton, options=ROTATION_ONLY)  # contact points of the human rig
    from mocap.kinematics import attached_point_positions, forward_kinematics

    pts = list(_points(m.skeleton))
    x = attached_point_positions(forward_kinematics(m.skeleton, m.q), [p.joint for p in pts], [p.offset for p in pts])
    det = detect_contacts(x, m.rate)
    # the ball point rides on the toes (retarget.foot_points.foot_points): the synthetic gait keeps the
    # toes flat exactly while their tip is planted, so its truth is the tip's (the gait's own ball site,
    # on the foot segment, leaves the floor with the heel)
    assert all(m.skeleton.joint_names[p.joint].startswith("toe") for p in pts if p.role == "ball")
    tru = np.stack([truth[f"toe_tip_{p.side}" if p.role == "ball" else p.name] for p in pts], axis=1)
    recall = (det & tru).sum() / tru.sum()
    precision = (det & tru).sum() / det.sum()
    # the truth counts a site only while it is exactly on the floor and still; the height and speed
    # thresholds also take the ball creeping up near the floor as the foot rolls onto the toes, but
    # on an exact motion a contact ends as soon as the point starts to move
    assert recall > 0.95 and precision > 0.99, (recall, precision)
    assert r.motion.n_frames == m.n_frames


def _points(skeleton):
    from retarget.foot_points import foot_points
    from retarget.motion_transfer.mapping import label_joints

    return foot_points(skeleton, label_joints(skeleton), load_rig("human").sites)


def test_detection_hysteresis_min_duration_and_gaps():
    rate = 100.0
    z = np.full(100, 0.2)
    z[10:50] = 0.0
    z[30] = 0.03        # a one-frame blip above the entry height but below the exit height: stays in
    z[70:72] = 0.0      # two frames: shorter than min_duration
    x = np.zeros((100, 1, 3))
    x[:, 0, 2] = z
    c = detect_contacts(x, rate, options=ContactOptions(min_duration=0.05), floor=0.0)[:, 0]
    assert contact_phases(c) == [(10, 50)]


def _landing_and_roll_off(rate: float) -> np.ndarray:
    """A point (F, 1, 3) coming down onto the floor and slowing to a stop at frame 40, resting until
    frame 80, then creeping back and up as a ball does when the heel rises, slowly enough for the
    thresholds."""
    t = np.arange(120) / rate
    x = np.zeros((120, 1, 3))
    land, lift = 40 / rate, 80 / rate
    s = np.clip((land - t) / (10 / rate), 0.0, None)   # 1 ten frames before landing, 0 from landing on
    x[:, 0, 0] = 0.01 * s ** 2
    x[:, 0, 2] = 0.01 * s ** 2
    r = np.clip(t - lift, 0.0, None)
    x[:, 0, 0] -= 0.06 * r
    x[:, 0, 2] += 0.1 * r
    return x


def test_detection_settles_contacts_on_exact_data():
    """An exact motion's contact is the frames where the point is at rest, not the slow frames either side."""
    rate = 100.0
    x = _landing_and_roll_off(rate)
    loose = detect_contacts(x, rate, options=ContactOptions(settle=np.inf), floor=0.0)[:, 0]
    a, b = contact_phases(loose)[0]
    assert a < 40 and b > 81  # the thresholds alone let in the landing and the roll-off
    assert contact_phases(detect_contacts(x, rate, floor=0.0)[:, 0]) == [(40, 81)]


def test_detection_settling_leaves_noisy_contacts_to_the_thresholds():
    """Jitter of a marker fit (here ±1 mm, ~5 cm/s): far faster than rest, so settling trims nothing."""
    rate = 100.0
    x = _landing_and_roll_off(rate) + np.random.default_rng(0).normal(0.0, 0.0005, (120, 1, 3))
    loose = detect_contacts(x, rate, options=ContactOptions(settle=np.inf), floor=0.0)
    assert loose.any() and np.array_equal(detect_contacts(x, rate, floor=0.0), loose)


def test_detection_thresholds_scale_with_the_figure():
    x = np.zeros((50, 1, 3))
    x[:, 0, 2] = 0.04  # 4 cm: too high for a 0.85 m leg, fine for a giant twice as big
    x[:, 0, 0] = np.linspace(0, 0.001, 50)
    assert not detect_contacts(x, 50.0, floor=0.0).any()
    assert detect_contacts(x, 50.0, floor=0.0, size=2.0).all()


def test_point_ik_weights_per_axis():
    """Heel and ball of one foot held where they stand, the heel asked 3 cm up: with the height
    weighted less the points slide less and the heights give way; (P,) weights are (P, 3) ones."""
    from retarget.ik.point_ik import PointIK, correction_weights

    rig = load_rig("human")
    sk = rig.skeleton
    # two points of one rigid segment (the foot's heel and ball sites): raising one makes both move
    sites = [s for s in rig.sites if s.name in ("heel_sole_l", "ball_sole_l")]
    ik = PointIK(sk, [sk.joint_index(s.joint) for s in sites], [s.offset for s in sites],
                 w_ref=correction_weights(sk, 0.85), w_smooth=0.0)
    q0 = np.zeros(sk.n_dofs)
    targets = ik.positions(q0)
    targets[0, 2] += 0.03
    free = np.full(2, np.inf)

    def solve(w):
        r = ik.solve(q0, targets=targets, w_target=w, z_lower=-free, z_upper=free)
        x = ik.positions(r.q)
        return r, np.linalg.norm(x[:, :2] - targets[:, :2], axis=1).max(), np.abs(x[:, 2] - targets[:, 2]).max()

    same, slide, rise = solve(np.full(2, 1e6))
    same3, _, _ = solve(np.full((2, 3), 1e6))
    _, slide_axis, rise_axis = solve(np.array([[1e6, 1e6, 1e4]] * 2))
    assert np.abs(same.q - same3.q).max() < 1e-9
    assert slide_axis < 0.5 * slide and rise_axis > rise


# --- metrics -------------------------------------------------------------------------------------
def test_foot_skating_is_the_path_length_in_contact():
    x = np.zeros((10, 1, 3))
    x[:, 0, 0] = np.arange(10) * 0.001  # 1 mm per frame
    c = np.zeros((10, 1), bool)
    c[2:6, 0] = True  # 4 frames: 3 steps
    assert mm.foot_skating(x, c) == pytest.approx([0.003])


def test_floor_penetration_and_jitter_docstring_maths():
    x = np.zeros((3, 2, 3))
    x[1, 0, 2] = -0.004
    assert mm.floor_penetration(x) == pytest.approx(0.004)
    rate = 50.0
    t = np.arange(20)[:, None] / rate
    assert mm.mean_abs_acceleration(t ** 2, rate) == pytest.approx(2.0)  # |q''| = 2 for q = t²
    assert mm.rotation_difference(np.eye(3), Rotation.from_rotvec([0, 0, 0.3]).as_matrix()) == pytest.approx(0.3)


@pytest.mark.parametrize("rig", ["human", "game", "humanoid_robot"])
def test_place_root_transforms_equal_forward_kinematics(rig):
    """place_root shifts the transforms of the unplaced pose instead of a second FK: they must be the
    transforms of the pose it returns, whichever joint is placed, with limits clipping the translation."""
    from mocap.kinematics import forward_kinematics
    from retarget.motion_transfer.root_placement import place_root, root_unplaced

    sk = load_rig(rig).skeleton
    rng = np.random.default_rng(5)
    q = sk.zero_pose(40) + rng.normal(0.0, 0.3, (40, sk.n_dofs))
    for joint in (0, sk.n_joints // 2):
        target = rng.normal(0.0, 2.0, (40, 3))
        q2, T = place_root(sk, q, joint, target, root_unplaced(sk, q, joint))
        np.testing.assert_allclose(T, forward_kinematics(sk, q2), rtol=0, atol=1e-12)
        q3, T3 = place_root(sk, q, joint, target)
        np.testing.assert_array_equal(q3, q2)


def test_rest_alignment_rotations_equal_scipys():
    """rotation_between and the chain slerp are written with the project's Rodrigues and log maps
    (the transfer itself no longer imports scipy.spatial, ~0.4 s): the same rotations as scipy's."""
    from scipy.spatial.transform import Rotation

    from retarget.motion_transfer.rest_alignment import ChainJoint, interpolate_chain_rotations, rotation_between

    rng = np.random.default_rng(5)
    for a, b in [*rng.normal(size=(50, 2, 3)), ([1.0, 0, 0], [-1.0, 0, 0]), ([0, 2.0, 0], [0, 3.0, 0])]:
        R = rotation_between(a, b)
        an, bn = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
        assert np.abs(R @ an - bn).max() < 1e-12 and abs(np.linalg.det(R) - 1) < 1e-12
        ax = np.cross(an, bn)
        if np.linalg.norm(ax) > 1e-9:  # the smallest rotation: about the normal, by the angle between
            ref = Rotation.from_rotvec(ax / np.linalg.norm(ax) * np.arctan2(np.linalg.norm(ax), an @ bn))
            assert np.abs(R - ref.as_matrix()).max() < 1e-12
    G = Rotation.random(400, random_state=3).as_matrix().reshape(100, 4, 3, 3)
    G[:5, 2] = G[:5, 1]  # equal neighbours: no rotation between them
    got = interpolate_chain_rotations(G, ChainJoint(0, np.array([1, 2, 3]), np.array([0.1, 0.5, 0.9]), 0.3))
    Ra, Rb = Rotation.from_matrix(G[:, 1]), Rotation.from_matrix(G[:, 2])
    want = (Ra * Rotation.from_rotvec(0.5 * (Ra.inv() * Rb).as_rotvec())).as_matrix()
    assert np.abs(got - want).max() < 1e-12
