"""The CasADi model: FK equals mocap's, derivatives equal the moving-axis Jacobian, named functions."""

import casadi as ca
import numpy as np
import pytest

from mocap import Dof, Skeleton, load_rig
from mocap.kinematics import (
    point_jacobian,
)
from mocap.markers import MarkerSet, MarkerSpec
from retarget.ik import codegen, symbolic


def random_poses(sk, n, rng):
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    return rng.uniform(lo, hi, (n, sk.n_dofs))


def geometry(ms):
    return ms.skeleton.offsets.T, ms.offsets.T


def tilted_rig() -> MarkerSet:
    """A small chain with a rest rotation, a non-principal axis and a translation below the root."""
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    a = np.array([1.0, 2.0, 2.0]) / 3.0
    rows = [
        ("base", None, [0.1, 0.0, 1.0], None,
         [Dof("bx", "translation", (1, 0, 0)), Dof("byaw", "rotation", (0, 0, 1))]),
        ("arm", "base", [0.3, 0.0, 0.0], R, [Dof("a1", "rotation", tuple(a)), Dof("slide", "translation", (0, 1, 0))]),
        ("hand", "arm", [0.0, 0.25, 0.0], None, [Dof("h1", "rotation", (0, -1, 0)), Dof("h2", "rotation", (1, 0, 0))]),
    ]
    sk = Skeleton.from_parent_names(rows, name="tilted")
    markers = (MarkerSpec("m0", "base", (0.05, 0.02, 0.0)), MarkerSpec("m1", "arm", (0.1, 0.0, 0.03)),
               MarkerSpec("m2", "hand", (0.0, 0.1, 0.02)), MarkerSpec("m3", "hand", (0.04, 0.0, -0.02)))
    return MarkerSet(sk, markers)


@pytest.fixture(scope="module")
def human():
    return load_rig("human").markers


@pytest.mark.parametrize("which", ["human", "tilted"])
def test_marker_positions_equal_numpy_fk(which, human):
    ms = human if which == "human" else tilted_rig()
    sk = ms.skeleton
    f = symbolic.marker_positions_function(ms)
    q = random_poses(sk, 20, np.random.default_rng(0))
    for qq in q:
        x = f(qq, *geometry(ms)).full().T  # (M, 3)
        np.testing.assert_allclose(x, ms.positions(qq)[0], atol=1e-12)


@pytest.mark.parametrize("which", ["human", "tilted"])
def test_casadi_derivative_equals_geometric_jacobian(which, human):
    """CasADi's algorithmic derivative of the marker FK = mocap's moving-axis Jacobian, to 1e-9."""
    ms = human if which == "human" else tilted_rig()
    sk = ms.skeleton
    ad = symbolic.marker_jacobian_function(ms, jacobian="ad")
    geo = symbolic.marker_jacobian_function(ms, jacobian="geometric")
    q = random_poses(sk, 50, np.random.default_rng(1))
    _, J_ref = point_jacobian(sk, q, ms.joints, ms.offsets)  # (F, M, 3, D)
    worst_ad = worst_geo = 0.0
    for f, qq in enumerate(q):
        J_ad = ad(qq, *geometry(ms))[1].full().reshape(ms.n_markers, 3, sk.n_dofs)
        J_geo = geo(qq, *geometry(ms))[1].full().reshape(ms.n_markers, 3, sk.n_dofs)
        worst_ad = max(worst_ad, np.abs(J_ad - J_ref[f]).max())
        worst_geo = max(worst_geo, np.abs(J_geo - J_ref[f]).max())
    assert worst_ad < 1e-9
    assert worst_geo < 1e-9


def test_jacobian_sparsity_is_the_ancestor_structure(human):
    """A marker depends on exactly the DOFs of its joint's ancestors (structural zeros elsewhere)."""
    ms, sk = human, human.skeleton
    J = symbolic.marker_jacobian_function(ms, jacobian="ad").sparsity_out(1)
    pattern = np.array(ca.DM(J, 1)).astype(bool).reshape(ms.n_markers, 3, sk.n_dofs).any(axis=1)
    expected = sk.ancestors[ms.joints][:, sk.dof_joint]
    assert np.array_equal(pattern, expected)


def test_functions_are_named_and_symbols_match_python_names(human):
    fns = [symbolic.marker_positions_function(human), symbolic.marker_jacobian_function(human),
           symbolic.ik_cost_function(human), symbolic.ik_step_function(human)]
    assert [f.name() for f in fns] == ["marker_positions", "marker_jacobian", "ik_cost", "ik_step"]
    step = fns[3]
    assert step.name_in() == ["q", "targets", "weights", "q_prev", "damping", "loss", "scale", "mu", "lower",
                              "upper", "joint_offsets", "marker_offsets"]
    assert step.name_out() == ["cost", "q_trial", "predicted", "gradient_norm", "decrement", "step_norm"]
    for f in fns:  # the symbols inside carry the same names as the inputs (q_0, q_1, …; damping)
        for i, name in enumerate(f.name_in()):
            first = f.sx_in(i)[0].name()
            assert first == name or first.startswith(name + "_"), (f.name(), name, first)
    M, D, J = human.n_markers, human.skeleton.n_dofs, human.skeleton.n_joints
    assert step.size_in("targets") == (3, M) and step.size_in("q") == (D, 1)
    assert step.size_in("joint_offsets") == (3, J) and step.size_in("marker_offsets") == (3, M)


def test_structure_key_ignores_geometry_but_not_structure(human):
    sk = human.skeleton
    scaled = human.on_skeleton(sk.scaled(1.1)).with_offsets(np.asarray(human.offsets) * 0.9)
    assert codegen.structure_key(human) == codegen.structure_key(scaled)
    fewer = MarkerSet(sk, human.markers[:-1])
    assert codegen.structure_key(fewer) != codegen.structure_key(human)
    assert codegen.structure_key(human, "a") != codegen.structure_key(human, "b")


@pytest.mark.parametrize("loss", symbolic.LOSSES)
def test_cost_matches_the_formula(loss, human):
    """ρ: squared e², Huber e² / 2δe − δ², Cauchy δ² log(1 + e²/δ²); plus λ‖q − q_prev‖²."""
    ms, sk = human, human.skeleton
    rng = np.random.default_rng(3)
    q = random_poses(sk, 1, rng)[0]
    q_prev = q + rng.normal(0, 0.05, q.shape)
    targets = ms.positions(q)[0] + rng.normal(0, 0.02, (ms.n_markers, 3))
    w = rng.uniform(0.5, 2.0, ms.n_markers)
    lam, delta = 1e-3, 0.015
    cost, dist = symbolic.ik_cost_function(ms)(q, targets.T, w, q_prev, lam, symbolic.loss_code(loss), delta,
                                               *geometry(ms))
    e = np.linalg.norm(ms.positions(q)[0] - targets, axis=1)
    rho = {"squared": e**2, "huber": np.where(e <= delta, e**2, 2 * delta * e - delta**2),
           "cauchy": delta**2 * np.log1p(e**2 / delta**2)}[loss]
    np.testing.assert_allclose(float(cost), w @ rho + lam * np.sum((q - q_prev) ** 2), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(dist).ravel(), e, atol=1e-14)


def test_unknown_loss_lists_the_choices():
    from mocap.errors import SpecificationError

    with pytest.raises(SpecificationError, match="squared, huber, cauchy"):
        symbolic.loss_code("hubber")


def test_step_keeps_bounds_and_solves_a_reachable_pose_in_a_few_steps():
    """Repeated ik_step calls on the small rig: within the bounds at every step, converge to the truth."""
    ms = tilted_rig()
    lower = np.array([-1.0, -np.pi, -0.5, -0.05, -0.3, -0.4])
    upper = np.array([1.0, np.pi, 0.5, 0.05, 0.3, 0.4])
    q_true = np.array([0.2, 0.4, 0.3, 0.02, -0.1, 0.25])
    targets = ms.positions(q_true)[0]
    step = symbolic.ik_step_function(ms)
    q = np.zeros(6)
    for _ in range(30):
        out = step(q, targets.T, np.ones(4), q, 0.0, 0, 0.01, 1e-6, lower, upper, *geometry(ms))
        q_new = np.asarray(out[1]).ravel()
        assert np.all(q_new >= lower) and np.all(q_new <= upper)
        q = q_new
    np.testing.assert_allclose(q, q_true, atol=1e-8)


def test_step_holds_a_dof_pushed_against_its_bound():
    """A target beyond a limit: that DOF sits on the bound, the others still fit what they can."""
    ms = tilted_rig()
    lower = np.array([-1.0, -np.pi, -0.5, -0.05, -0.3, -0.4])
    upper = np.array([1.0, np.pi, 0.5, 0.05, 0.3, 0.4])
    q_true = np.array([0.2, 0.4, 0.3, 0.2, -0.1, 0.25])  # slide 0.2 is beyond its 0.05 limit
    targets = ms.positions(q_true)[0]
    step = symbolic.ik_step_function(ms)
    q = np.zeros(6)
    for _ in range(60):
        out = step(q, targets.T, np.ones(4), q, 0.0, 0, 0.01, 1e-4, lower, upper, *geometry(ms))
        q = np.asarray(out[1]).ravel()
    assert q[3] == pytest.approx(0.05, abs=1e-12)
    assert float(out[3]) < 1e-8  # projected gradient ~ 0: a constrained minimum


def test_compiled_and_virtual_machine_functions_agree(human, tmp_path):
    """The gcc-compiled library gives the virtual machine's numbers; the cache is reused."""
    if codegen.find_compiler() is None:
        pytest.skip("no C compiler on this machine: the compiled path cannot be checked")
    from retarget.ik import IKOptions
    from retarget.ik.lm_kernel import lm_functions as _lm_functions

    cf = _lm_functions(human, IKOptions(), None)  # the shared cache (compiled once per machine)
    assert cf.compiled and cf.library.exists()
    vm = symbolic.ik_step_function(human)
    sk = human.skeleton
    rng = np.random.default_rng(5)
    q = random_poses(sk, 1, rng)[0]
    targets = human.positions(q + 0.02)[0]
    args = (q, targets.T, np.ones(human.n_markers), q, 1e-3, 1, 0.01, 1e-3, sk.lower, sk.upper, *geometry(human))
    a = [np.asarray(v) for v in cf.functions["ik_step"](*args)]
    b = [np.asarray(v) for v in vm(*args)]
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-10, atol=1e-14)
    again = codegen.compile_functions([vm, symbolic.ik_cost_function(human)], cf.library.parent.name,
                                       directory=cf.library.parent.parent)
    assert again.compiled and again.seconds < 1.0  # found in the cache, not rebuilt


def test_compile_false_uses_the_virtual_machine(human, tmp_path):
    cf = codegen.compile_functions([symbolic.ik_cost_function(human)], "k", compile=False, directory=tmp_path)
    assert not cf.compiled and "switched off" in cf.note and not any(tmp_path.iterdir())


@pytest.mark.parametrize("which", ["human", "tilted"])
@pytest.mark.parametrize("loss", symbolic.LOSSES)
def test_composite_rigid_body_normal_equations_equal_the_jacobian_products(which, loss, human):
    """The step's g and H (composite-rigid-body form) = 2Jᵀ diag(wω) r + 2λΔq and 2Jᵀ diag(wω) J + 2λI."""
    ms = human if which == "human" else tilted_rig()
    sk = ms.skeleton
    o = symbolic._objective(ms)
    g, H = symbolic.normal_equations_sx(ms, o)
    c = o.weights * symbolic._irls_weight(o.e2, o.scale, o.loss)
    c3 = ca.vec(ca.repmat(c.T, 3, 1))
    g_ref = 2 * ca.mtimes(o.s.jacobian.T, c3 * ca.vec(o.residual)) + 2 * o.damping * (o.s.q - o.q_prev)
    H_ref = symbolic.gauss_newton_hessian_sx(o)
    ins = [o.s.q, o.targets, o.weights, o.q_prev, o.damping, o.loss, o.scale, o.s.joint_offsets, o.s.marker_offsets]
    f = ca.Function("f", ins, [g, ca.densify(H), g_ref, ca.densify(H_ref)])
    rng = np.random.default_rng(9)
    for qq in random_poses(sk, 5, rng):
        targets = ms.positions(qq)[0] + rng.normal(0, 0.02, (ms.n_markers, 3))
        out = [v.full() for v in f(qq, targets.T, rng.uniform(0.0, 2.0, ms.n_markers), qq + 0.01, 1e-3,
                                   symbolic.loss_code(loss), 0.01, *geometry(ms))]
        np.testing.assert_allclose(out[0], out[2], atol=1e-12)
        np.testing.assert_allclose(out[1], out[3], atol=1e-12)


def test_a_cached_library_is_loaded_without_building_the_graphs(human):
    if codegen.find_compiler() is None:
        pytest.skip("no C compiler on this machine: nothing is cached")
    from retarget.ik import IKOptions
    from retarget.ik.lm_kernel import lm_functions as _lm_functions

    cf = _lm_functions(human, IKOptions(), None)

    def must_not_build():
        raise AssertionError("the graphs were built although the library is cached")

    again = codegen.compile_functions(must_not_build, cf.library.parent.name, names=["ik_step", "ik_cost"],
                                       directory=cf.library.parent.parent)
    assert again.compiled and set(again.functions) == {"ik_step", "ik_cost"}
