"""Posing IK of the viewer (no browser): the model, drags with pins and limits, keys, undo, saving; messages."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

from mocap.errors import SpecificationError
from mocap.io import load
from mocap.kinematics import joint_positions, point_jacobian
from mocap.rigs import load_rig
from retarget.viewer.posing import JointModel, PoseEditor, movable_dofs, solve_drag
from retarget.viewer.protocol import ProtocolError, parse_message
from retarget.viewer.scene import load_scene


@pytest.fixture(scope="module")
def human():
    sk = load_rig("human").skeleton
    return sk, JointModel(sk)


@pytest.mark.parametrize("rig", ["human", "game", "robot_arm", "car"])
def test_joint_model_is_the_projects_fk_and_jacobian(rig):
    sk = load_rig(rig).skeleton
    q = sk.clip_to_limits(np.random.default_rng(2).uniform(-0.6, 0.6, sk.n_dofs))
    x, J = JointModel(sk)(q)
    x_ref, J_ref = point_jacobian(sk, q[None], np.arange(sk.n_joints), np.zeros((sk.n_joints, 3)))
    assert np.abs(x - x_ref[0]).max() < 1e-12
    assert np.abs(J - J_ref[0]).max() < 1e-12
    # and the Jacobian is the derivative of the FK (central differences)
    d = 1e-6
    fd = np.stack([(joint_positions(sk, q + d * e) - joint_positions(sk, q - d * e)) / (2 * d)
                   for e in np.eye(sk.n_dofs)], axis=-1)
    assert np.abs(J - fd).max() < 1e-6


def test_drag_reaches_a_reachable_target_with_feet_pinned(human):
    sk, model = human
    q0 = sk.clip_to_limits(sk.zero_pose()[0])
    x0 = joint_positions(sk, q0)
    hand = sk.joint_index("wrist_r")
    feet = [sk.joint_index(n) for n in ("ankle_l", "toe_l", "ankle_r", "toe_r")]
    target = x0[hand] + np.array([0.2, 0.1, -0.35])
    q = q0
    for t in np.linspace(0, 1, 21)[1:]:  # as the mouse would: small steps, each from the last pose
        q = solve_drag(model, q, hand, x0[hand] + t * (target - x0[hand]), pins=feet, pin_goals=x0[feet]).q
    r = solve_drag(model, q, hand, target, pins=feet, pin_goals=x0[feet], max_iterations=400, tolerance=1e-10)
    x = joint_positions(sk, r.q)
    assert np.linalg.norm(x[hand] - target) < 1e-6
    assert np.linalg.norm(x[feet] - x0[feet], axis=-1).max() < 1e-7
    assert sk.limit_violations(r.q, tol=0.0) == 0
    assert abs(r.distance - np.linalg.norm(x[hand] - target)) < 1e-12
    root = movable_dofs(sk, [hand], move_root=True) & ~movable_dofs(sk, [hand], move_root=False)
    assert np.abs(r.q - q0)[root].max() > 1e-3  # with pins the body moved too, the feet stayed


def test_limits_hold_exactly_when_the_target_pulls_past_them(human):
    sk, model = human
    q0 = sk.clip_to_limits(sk.zero_pose()[0])
    x0 = joint_positions(sk, q0)
    for name, offset in (("wrist_r", [0.0, 0.6, -0.2]), ("toe_l", [0.0, -0.4, 0.8]), ("head", [0.0, 0.0, -0.9])):
        j = sk.joint_index(name)
        r = solve_drag(model, q0, j, x0[j] + np.array(offset), max_iterations=400)
        assert np.all(r.q >= sk.lower) and np.all(r.q <= sk.upper), name
        assert np.any((r.q == sk.lower) | (r.q == sk.upper)), name  # some limit was reached


def test_unreachable_target_gives_the_closest_point_and_is_stable(human):
    sk, model = human
    q0 = sk.clip_to_limits(sk.zero_pose()[0])
    hand = sk.joint_index("wrist_r")
    target = joint_positions(sk, q0)[hand] + np.array([0.5, -2.5, 1.0])
    r = solve_drag(model, q0, hand, target, max_iterations=400)
    dofs = movable_dofs(sk, [hand], move_root=False)

    def residual(z):
        q = q0.copy()
        q[dofs] = z
        return joint_positions(sk, q)[hand] - target

    def jacobian(z):
        q = q0.copy()
        q[dofs] = z
        return point_jacobian(sk, q[None], np.array([hand]), np.zeros((1, 3)))[1][0, 0][:, dofs]

    best = least_squares(residual, q0[dofs], jac=jacobian, bounds=(sk.lower[dofs], sk.upper[dofs]))
    assert r.distance <= np.linalg.norm(best.fun) + 1e-5
    again = solve_drag(model, r.q, hand, target, max_iterations=400)
    assert np.abs(again.q - r.q).max() < 1e-6
    assert abs(again.distance - r.distance) < 1e-8


def test_editor_keys_undo_and_saved_files(viewer_walk, tmp_path):
    actor = load_scene([viewer_walk["bvh"]]).actors[0]
    assert "joint limits of rig 'human'" in actor.note
    ed = PoseEditor(actor.motion)
    sk = ed.skeleton
    original = ed.q
    k, hand = 20, sk.joint_index("wrist_r")
    x0 = joint_positions(sk, original[k])
    ed.begin_drag(k, hand, [sk.joint_index("toe_l"), sk.joint_index("toe_r")])
    res = ed.drag_to(x0[hand] + [0.05, 0.1, 0.1], final=True)
    assert res.distance < 1e-6 and res.pin_error < 1e-7
    assert np.array_equal(ed.q, original)  # not keyed yet
    assert ed.set_key(k) == [k]
    assert np.array_equal(ed.q[k], res.q) and ed.keys == [k]
    for ext in (".bvh", ".gltf"):
        back = load(ed.save(tmp_path / f"edited{ext}"))
        idx = [back.skeleton.joint_index(n) for n in sk.joint_names]
        P = back.joint_positions()[:, idx]
        assert np.abs(P[k] - joint_positions(sk, res.q)).max() < 1e-5, ext
        assert np.abs(P[k + 1] - joint_positions(sk, original[k + 1])).max() < 1e-5, ext
    keyed = ed.q
    changed = ed.set_key(k, blend=3)  # no working pose: keying the shown pose again changes nothing
    assert changed == list(range(k - 3, k + 4)) and np.array_equal(ed.q, keyed)
    assert ed.undo() and ed.undo()
    assert ed.keys == [] and ed.working is not None  # back to the dragged, unkeyed pose
    assert ed.undo() and ed.working is None and np.array_equal(ed.q, original)
    assert not ed.undo()
    with pytest.raises(SpecificationError):
        ed.save(tmp_path / "edited.exe")
    with pytest.raises(SpecificationError):
        ed.set_key(len(original))


def test_blended_key_falls_off_and_keeps_limits(viewer_walk):
    ed = PoseEditor(load_scene([viewer_walk["bvh"]]).actors[0].motion)
    sk, original = ed.skeleton, ed.q
    k = 30
    ed.begin_drag(k, sk.joint_index("elbow_l"), [])
    ed.drag_to(joint_positions(sk, original[k])[sk.joint_index("elbow_l")] + [0.0, 0.1, 0.1], final=True)
    delta = ed.working[1] - original[k]
    ed.set_key(k, blend=4)
    q = ed.q
    w = 0.5 * (1 + np.cos(np.pi * np.arange(-4, 5) / 5))
    expected = sk.clip_to_limits(original[k - 4:k + 5] + w[:, None] * delta)
    expected[4] = original[k] + delta
    assert np.allclose(q[k - 4:k + 5], expected, atol=1e-12)
    assert np.array_equal(q[:k - 4], original[:k - 4]) and np.array_equal(q[k + 5:], original[k + 5:])
    assert sk.limit_violations(q, tol=0.0) == 0


@pytest.mark.parametrize("text", [
    "", "null", "[]", "{}", '{"type": "drag"}', '{"type": "ping"', "\x00", '{"type": "drag", "actor": true}',
    '{"type": "frame", "actor": 0, "frame": -1}',
    '{"type": "drag", "actor": 0, "frame": 0, "joint": 1, "target": [0, 0, NaN], "phase": "begin"}',
    '{"type": "drag", "actor": 0, "frame": 0, "joint": 1, "target": [0, 0, 1], "phase": "jump"}',
    '{"type": "save", "actor": 0, "format": "../../x"}', '[' * 5000 + ']' * 5000,
])
def test_malformed_messages_are_protocol_errors(text):
    with pytest.raises(ProtocolError):
        parse_message(text)


def test_messages_parse_to_typed_fields():
    m = parse_message('{"type": "drag", "actor": 0, "frame": 4, "joint": 15, "target": [1, 2.5, 3],'
                      ' "phase": "begin", "pins": [18, 22], "id": 9}')
    assert m == {"type": "drag", "actor": 0, "frame": 4, "joint": 15, "target": (1.0, 2.5, 3.0),
                 "phase": "begin", "pins": [18, 22], "id": 9}
    assert parse_message('{"type": "key", "actor": 1, "frame": 2}')["blend"] == 0
    with pytest.raises(ProtocolError):
        parse_message(b'{"type": "ping"}')
