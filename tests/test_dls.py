"""The textbook solver: pseudo-inverse and damped least squares with clamping, and dragging a point."""

import numpy as np
import pytest

from mocap import Dof, Skeleton, load_rig
from mocap.kinematics import attached_point_positions, forward_kinematics
from retarget.ik.dls import dls_step, drag_point, solve_points


def two_link(l1=0.7, l2=0.45, limits=None):
    """The seed's planar chain: x₁ = l₁ cos θ₁ + l₂ cos(θ₁ − θ₂)."""
    lo, hi = limits if limits is not None else (-np.inf, np.inf)
    sk = Skeleton(("link1", "link2"), np.array([-1, 0]), np.array([[0, 0, 0], [l1, 0, 0]], float), None,
                  ((Dof("theta1", "rotation", (0, 0, 1)),), (Dof("theta2", "rotation", (0, 0, -1), lo, hi),)))
    return sk, np.array([1]), np.array([[l2, 0.0, 0.0]])


def tip(sk, pj, po, q):
    return attached_point_positions(forward_kinematics(sk, np.atleast_2d(q)), pj, po)[:, 0]


@pytest.mark.parametrize("method", ["dls", "pinv"])
def test_two_link_reaches_a_reachable_goal(method):
    sk, pj, po = two_link()
    q_goal = np.array([0.6, 0.9])
    goal = tip(sk, pj, po, q_goal)[0]
    r = solve_points(sk, pj, po, goal[None], np.array([0.1, 0.2]), method=method, damping=1e-3,
                     step=1.0 if method == "dls" else 0.5)
    assert r.converged and r.rms < 1e-9
    np.testing.assert_allclose(tip(sk, pj, po, r.q)[0], goal, atol=1e-9)


def test_dls_step_solves_the_damped_normal_equations():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(4, 6, 3))
    dx = rng.normal(size=(4, 6))
    lam = 0.3
    dq = dls_step(J, dx, damping=lam)
    for f in range(4):
        lhs = (J[f].T @ J[f] + lam**2 * np.eye(3)) @ dq[f]
        np.testing.assert_allclose(lhs, J[f].T @ dx[f], atol=1e-12)
    # no damping and a full-rank J: the same as the pseudo-inverse
    np.testing.assert_allclose(dls_step(J, dx, damping=0.0), dls_step(J, dx, damping=0.0, method="pinv"), atol=1e-10)
    with pytest.raises(ValueError, match="dls, pinv"):
        dls_step(J, dx, damping=0.1, method="svd")


def test_unreachable_goal_damping_stays_calm_where_the_pseudo_inverse_does_not():
    """Out of reach, near the stretched singularity: DLS settles on the straight arm pointing at the goal
    in small steps; the raw pseudo-inverse takes huge joint steps and never settles (the seed's
    ill-conditioning)."""
    sk, pj, po = two_link()
    goal = np.array([[2.0, 0.5, 0.0]])  # beyond l1 + l2 = 1.15

    def history(method, damping):
        q, qs = np.array([0.3, 0.5]), []
        for _ in range(200):
            q = solve_points(sk, pj, po, goal, q, method=method, damping=damping, max_step=0.1,
                             max_iterations=1).q
            qs.append(q)
        qs = np.array(qs)
        dist = np.linalg.norm(tip(sk, pj, po, qs) - goal[0], axis=1)
        return np.abs(np.diff(qs, axis=0)).max(), dist

    jump_dls, dist_dls = history("dls", 0.3)
    jump_pinv, dist_pinv = history("pinv", 0.0)
    best = np.linalg.norm(goal[0]) - 1.15  # the arm stretched straight at the goal
    assert jump_dls < 0.2 and jump_pinv > 10 * jump_dls
    assert dist_dls[-1] == pytest.approx(best, abs=1e-9)
    assert dist_pinv[-1] > best + 0.05  # still thrashing about the singularity


def test_clamping_holds_a_limited_joint_and_lets_the_other_compensate():
    sk, pj, po = two_link(limits=(0.0, 0.5))
    goal = tip(sk, pj, po, np.array([0.2, 1.2]))  # needs θ₂ = 1.2, beyond its 0.5 limit
    r = solve_points(sk, pj, po, goal, np.array([0.0, 0.1]), damping=1e-3, max_iterations=300)
    assert 0.0 <= r.q[1] <= 0.5 and r.q[1] == pytest.approx(0.5)
    # the best the limited arm can do: the closest point of its reachable set
    sweep = np.stack([np.linspace(-np.pi, np.pi, 20001), np.full(20001, 0.5)], axis=1)
    best = np.linalg.norm(tip(sk, pj, po, sweep) - goal[0], axis=1).min()
    assert r.rms == pytest.approx(best, abs=1e-4)


def test_batched_frames_equal_one_at_a_time():
    rig = load_rig("human")
    sk, ms = rig.skeleton, rig.markers
    rng = np.random.default_rng(2)
    q_true = sk.zero_pose(4) + rng.normal(0, 0.15, (4, sk.n_dofs))
    q_true = np.clip(q_true, sk.lower + 0.01, sk.upper - 0.01)
    goals = ms.positions(q_true)
    q0 = np.clip(q_true + rng.normal(0, 0.05, q_true.shape), sk.lower, sk.upper)
    batch = solve_points(sk, ms.joints, ms.offsets, goals, q0, damping=1e-4)
    assert batch.converged.all()
    np.testing.assert_allclose(batch.q, q_true, atol=1e-7)
    single = solve_points(sk, ms.joints, ms.offsets, goals[2], q0[2], damping=1e-4)
    np.testing.assert_allclose(single.q, batch.q[2], atol=1e-9)


def test_missing_goals_are_ignored_and_weights_count():
    sk, pj, po = two_link()
    goal = tip(sk, pj, po, np.array([0.4, 0.3]))
    both = np.concatenate([goal, [[np.nan, np.nan, np.nan]]])  # two points on the same site, one missing
    r = solve_points(sk, np.array([1, 1]), np.vstack([po, po]), both, np.zeros(2), damping=1e-4)
    assert r.converged and r.rms < 1e-9


def test_drag_moves_the_hand_and_not_the_body():
    rig = load_rig("human")
    sk = rig.skeleton
    q = sk.zero_pose()[0]
    q[sk.dof_index("shoulder_l_abd")] = -1.2  # arm down-ish
    j, off = rig.site_arrays(["hand_tip_l"])
    start = attached_point_positions(forward_kinematics(sk, q[None]), j, off)[0, 0]
    target = start + np.array([0.15, 0.0, 0.2])
    r = drag_point(sk, q, "wrist_l", off[0], target)
    assert r.rms < 1e-4
    root = sk.dof_joint == sk.roots[0]
    np.testing.assert_array_equal(r.q[root], q[root])  # the root did not move
    legs = np.isin(sk.dof_joint, sk.subtree("hip_l") + sk.subtree("hip_r"))
    np.testing.assert_array_equal(r.q[legs], q[legs])  # nor did the legs
    assert sk.limit_violations(r.q) == 0


def test_bad_arguments():
    sk, pj, po = two_link()
    with pytest.raises(ValueError, match="step"):
        solve_points(sk, pj, po, np.zeros((1, 3)), np.zeros(2), step=0.0)
    with pytest.raises(ValueError, match="goals"):
        solve_points(sk, pj, po, np.zeros((1, 2, 3)), np.zeros(2))
