"""The compiled LM path of the point IK against IPOPT (the reference): one frame with the floor in the
way, a whole transfer, and the rotation log map of the projection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap.rigs import load_rig
from mocap.rotations import rotation_angle_from_matrix, rotation_vector_from_matrix
from mocap.synth import MotionSpec, make_motion
from retarget.foot_points import foot_points
from retarget.ik.point_ik import PointIK, correction_weights
from retarget.motion_transfer import TransferOptions, transfer
from retarget.motion_transfer.mapping import label_joints


def _foot_ik(method: str):
    sk = load_rig("human").skeleton
    pts = foot_points(sk, label_joints(sk), load_rig("human").sites)
    return sk, pts, PointIK(sk, [p.joint for p in pts], [p.offset for p in pts], w_ref=correction_weights(sk, 0.85),
                            w_smooth=0.0, method=method)


def test_lm_meets_the_floor_and_matches_ipopt():
    """Every sole point asked 2 cm below the floor and 3 cm forward: the floor holds them (z >= 0 within
    1e-6 m), the limits hold, and the LM lands where IPOPT does."""
    sk, pts, lm = _foot_ik("lm")
    _, _, ref = _foot_ik("ipopt")
    q0 = sk.zero_pose()[0]
    x0 = lm.positions(q0)
    q0[sk.dof_names.index("pelvis_tz")] -= float(x0[:, 2].min())  # soles on the floor
    targets = lm.positions(q0) + np.array([0.03, 0.0, -0.02])
    P = len(pts)
    kw = {"targets": targets, "w_target": np.full(P, 1e6), "z_lower": np.zeros(P), "z_upper": np.full(P, np.inf)}
    a, b = lm.solve(q0, **kw), ref.solve(q0, **kw)
    assert a.solved and a.success and lm.fallbacks == 0
    xa, xb = lm.positions(a.q), lm.positions(b.q)
    assert xa[:, 2].min() >= -1e-6
    assert np.all(a.q >= sk.lower - 1e-12) and np.all(a.q <= sk.upper + 1e-12)
    assert np.abs(xa - xb).max() < 1e-4  # metres: the same answer as IPOPT's
    assert np.linalg.norm(xa - targets, axis=1).mean() < np.linalg.norm(lm.positions(q0) - targets, axis=1).mean()


@pytest.mark.slow
def test_transfer_lm_matches_ipopt_figures():
    """A 2 s walk to game: the LM path's skating, penetration and limit violations are IPOPT's or better."""
    walk = make_motion(MotionSpec("walk", seconds=2.0, rate=60.0), rng=0, subject=load_rig("human"))
    reps = {m: transfer(walk, "game", options=TransferOptions(ik_method=m)).report for m in ("lm", "ipopt")}
    lm, ref = reps["lm"], reps["ipopt"]
    assert lm["ik"]["method"] == "lm" and ref["ik"]["method"] == "ipopt"
    assert lm["floor_penetration_mm"] <= 1e-3  # 1e-6 m
    assert lm["limit_violations"] <= ref["limit_violations"]
    assert lm["foot_skating_mm"] <= ref["foot_skating_mm"] + 0.01


def test_rotation_vector_and_angle_match_scipy_at_every_angle():
    rng = np.random.default_rng(3)
    rv = rng.normal(size=(500, 3))
    rv *= (rng.uniform(0, np.pi, 500) / np.linalg.norm(rv, axis=1))[:, None]
    rv[:5] *= 1e-9  # near the identity
    rv[5:10] *= (np.pi - 1e-9) / np.linalg.norm(rv[5:10], axis=1, keepdims=True)  # near π
    mine = rotation_vector_from_matrix(R := Rotation.from_rotvec(rv).as_matrix())
    ref = Rotation.from_matrix(R).as_rotvec()
    # near π the sign of the axis is a free choice: compare the rotations
    assert np.allclose(Rotation.from_rotvec(mine).as_matrix(), R, atol=1e-10)
    ok = np.linalg.norm(ref, axis=1) < 3.0
    assert np.abs(mine[ok] - ref[ok]).max() < 1e-12
    assert np.abs(rotation_angle_from_matrix(R) - np.linalg.norm(ref, axis=1)).max() < 1e-7


def test_rotation_angle_between_is_the_angle_of_the_product():
    from mocap.rotations import rotation_angle_between

    A = Rotation.random(300, random_state=4).as_matrix()
    B = Rotation.random(300, random_state=5).as_matrix()
    B[:3] = A[:3]  # the same rotation: angle 0
    B[3:6] = A[3:6] @ Rotation.from_rotvec([[1e-9, 0, 0], [0, 2e-7, 0], [0, 0, np.pi - 1e-6]]).as_matrix()
    ref = np.linalg.norm(Rotation.from_matrix(A @ np.swapaxes(B, 1, 2)).as_rotvec(), axis=1)
    got = rotation_angle_between(A, B)
    assert np.abs(got - ref).max() < 1e-12
    assert np.all(got[:3] < 1e-15) and abs(got[3] - 1e-9) < 1e-15 and abs(got[5] - (np.pi - 1e-6)) < 1e-9
