"""The joint calibration problem — poses, segment scales and marker offsets together — and its solvers:
a bounded Levenberg–Marquardt on block normal equations (default) and IPOPT (the reference)."""

from __future__ import annotations

import time
from typing import NamedTuple

import casadi as ca
import numpy as np

from retarget.calibration.model import CalibrationModel, single_threaded_blas
from retarget.calibration.posture import PostureTerms, posture_cost, posture_cost_sx

__all__ = ["JointProblem", "JointSolution", "single_threaded_blas", "solve_joint", "solve_joint_ipopt"]


class JointProblem(NamedTuple):
    """Data and priors of the joint calibration problem (all metres / radians).

    y : (K, M, 3) marker samples, zeros at gaps
    w : (K, M) weights (0 at gaps)
    noise : σ of the data term
    prior_A, prior_b : (R, P), (R,) the priors as the linear residual ``A θ − b`` (already divided by σ)
    pose_prior : (D, D) Λ of the pose prior ``½ Σₖ qₖᵀ Λ qₖ`` (symmetric positive semi-definite)
    q_lower, q_upper : (D,) joint limits; theta_lower, theta_upper : (P,) bounds of θ
    posture : PostureTerms or None: the reference-posture prior (:mod:`retarget.calibration.posture`)
        on the frames where the subject held a stated posture
    """

    y: np.ndarray
    w: np.ndarray
    noise: float
    prior_A: np.ndarray
    prior_b: np.ndarray
    pose_prior: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    theta_lower: np.ndarray
    theta_upper: np.ndarray
    posture: PostureTerms | None = None


def _posture_terms(model: CalibrationModel, pb: JointProblem, q: np.ndarray):
    """Cost, gradient ``(K, D)`` and Hessian ``(K, D, D)`` of the posture prior (zeros without one)."""
    if pb.posture is None:
        return 0.0, 0.0, 0.0
    return posture_cost(model.skeleton, pb.posture, q)


class JointSolution(NamedTuple):
    q: np.ndarray  # (K, D)
    theta: np.ndarray  # (P,) = scale (S), offsets (3M, marker-major)
    cost: float
    iterations: int
    converged: bool
    status: str
    seconds: float


def _cost(model: CalibrationModel, pb: JointProblem, q: np.ndarray, theta: np.ndarray) -> float:
    S, M = model.n_scales, model.marker_set.n_markers
    x = model.marker_positions(q, theta[:S], theta[S:].reshape(M, 3))
    data = np.einsum("km,kmc->", pb.w, (x - pb.y) ** 2) / pb.noise ** 2
    prior = np.sum((pb.prior_A @ theta - pb.prior_b) ** 2)
    return 0.5 * (data + prior + np.einsum("ka,ab,kb->", q, pb.pose_prior, q)) + _posture_terms(model, pb, q)[0]


def _normal_equations(model: CalibrationModel, pb: JointProblem, q: np.ndarray, theta: np.ndarray):
    """Gauss–Newton blocks: H_qq (K, D, D), H_qθ (K, D, P), H_θθ (P, P), g_q (K, D), g_θ (P,).

    θ = (scales (S), offsets (3M)). A marker's position depends on its own offset only, through its
    joint's rotation: the offset columns of a frame's Jacobian are 3×3 blocks on the diagonal, so
    their products are taken block by block (the dense products of 146 columns were most of an
    iteration).
    """
    S, M = model.n_scales, model.marker_set.n_markers
    D = model.skeleton.n_dofs
    K = q.shape[0]
    x, Jq, Js, Jo = model.jacobian_blocks(q, theta[:S], theta[S:].reshape(M, 3))
    sw = np.sqrt(np.repeat(pb.w, 3, axis=1)) / pb.noise  # (K, 3M)
    r = (x - pb.y).reshape(K, -1) * sw
    Jq *= sw[..., None]
    Js *= sw[..., None]
    Jo *= sw.reshape(K, M, 3, 1)  # (K, M, 3, 3)
    JqT = Jq.transpose(0, 2, 1)
    _, g_posture, h_posture = _posture_terms(model, pb, q)
    H_qq = JqT @ Jq + pb.pose_prior[None] + h_posture  # batched BLAS; einsum with these shapes is ~10x slower
    # the 3×3 blocks by batched matmul over (frame, marker): einsum with four indices was slower
    JoT = Jo.swapaxes(-1, -2)
    H_qo = (Jq.reshape(K, M, 3, D).swapaxes(-1, -2) @ Jo).transpose(0, 2, 1, 3).reshape(K, D, 3 * M)
    H_qt = np.concatenate([JqT @ Js, H_qo], axis=2)
    Js2 = Js.reshape(-1, S)
    H_so = (Js.reshape(K, M, 3, S).swapaxes(-1, -2) @ Jo).sum(axis=0).transpose(1, 0, 2).reshape(S, 3 * M)
    H_oo = np.zeros((3 * M, 3 * M))
    blocks = (JoT @ Jo).sum(axis=0)  # (M, 3, 3)
    for m in range(M):
        H_oo[3 * m:3 * m + 3, 3 * m:3 * m + 3] = blocks[m]
    H_tt = np.block([[Js2.T @ Js2, H_so], [H_so.T, H_oo]]) + pb.prior_A.T @ pb.prior_A
    g_q = (JqT @ r[..., None])[..., 0] + q @ pb.pose_prior + g_posture
    g_o = (JoT @ r.reshape(K, M, 3, 1)).sum(axis=0).ravel()
    g_t = np.concatenate([Js2.T @ r.ravel(), g_o])
    g_t = g_t + pb.prior_A.T @ (pb.prior_A @ theta - pb.prior_b)
    return H_qq, H_qt, H_tt, g_q, g_t


def _free_mask(v: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """False where a variable sits on a bound and the gradient pushes it outwards (the active set)."""
    tol = 1e-10
    return ~(((v <= lo + tol) & (g > 0)) | ((v >= hi - tol) & (g < 0)))


def _reduced_step(blocks, lam: float, fq: np.ndarray, ft: np.ndarray, dq_fix: np.ndarray, dt_fix: np.ndarray):
    """The damped Gauss–Newton step over the free variables, the others moving by the given amounts.

    Solves ``(H + λ D)_FF Δ_F = −(g + H Δ_fix)_F`` with the poses eliminated frame by frame (Schur
    complement); ``D`` is ``diag H`` floored at 10⁻⁶ of its mean so flat directions are damped too.
    """
    H_qq, H_qt, H_tt, g_q, g_t = blocks
    D = fq.shape[1]
    P = ft.size
    # gradient plus the coupling to the prescribed (fixed) moves
    gq = g_q + (H_qq @ dq_fix[..., None])[..., 0] + H_qt @ dt_fix
    gt = g_t + dq_fix.reshape(-1) @ H_qt.reshape(-1, P) + H_tt @ dt_fix
    dqq = np.einsum("kaa->ka", H_qq)
    dtt = np.diag(H_tt)
    floor = 1e-6 * max(float(np.mean(dqq)), float(np.mean(dtt)), 1e-12)
    A = H_qq + (lam * np.maximum(dqq, floor))[..., None] * np.eye(D)
    A = A * (fq[:, :, None] & fq[:, None, :]) + np.eye(D) * ~fq[:, :, None]
    C = H_qt * fq[:, :, None] * ft[None, None, :]
    gq = gq * fq
    Stt = H_tt + np.diag(lam * np.maximum(dtt, floor))
    Stt = Stt * np.outer(ft, ft) + np.diag(~ft)
    gt = gt * ft
    both = np.linalg.solve(A, np.concatenate([C, gq[..., None]], axis=2))  # one factorisation per frame
    AinvC, Ainvg = both[..., :P], both[..., P]  # (K, D, P), (K, D)
    C2 = C.reshape(-1, P)
    Sch = Stt - C2.T @ AinvC.reshape(-1, P)
    rhs = gt - C2.T @ Ainvg.ravel()
    dt = -np.linalg.solve(0.5 * (Sch + Sch.T), rhs) * ft
    dq = -(Ainvg + AinvC @ dt) * fq
    return np.where(fq, dq, dq_fix), np.where(ft, dt, dt_fix)


def _quadratic_decrease(blocks, dq: np.ndarray, dt: np.ndarray) -> float:
    """``−(gᵀd + ½ dᵀHd)``: the decrease the Gauss–Newton model predicts for the step ``d``."""
    H_qq, H_qt, H_tt, g_q, g_t = blocks
    gd = float(np.sum(g_q * dq) + g_t @ dt)
    dHd = float(np.einsum("ka,kab,kb->", dq, H_qq, dq) + 2 * np.einsum("ka,kap,p->", dq, H_qt, dt) + dt @ H_tt @ dt)
    return -(gd + 0.5 * dHd)


def solve_joint(model: CalibrationModel, pb: JointProblem, q0: np.ndarray, theta0: np.ndarray, *,
                max_iter: int = 100, tol: float = 1e-9) -> JointSolution:
    """Bounded Levenberg–Marquardt with the poses eliminated by a Schur complement.

    Each iteration solves the damped Gauss–Newton system over the free variables, eliminating each
    frame's pose block: ``S = H_θθ − Σₖ H_θqₖ H_qqₖ⁻¹ H_qθₖ``. Variables on a bound that the gradient
    pushes outwards are fixed; a variable the step would carry across a bound is moved onto it and fixed,
    and the step is solved again (up to three passes), so the step stays a model minimiser instead of
    being clipped afterwards. The damping follows Nielsen's rule on the gain ratio (actual over
    predicted decrease). Stops when the relative decrease falls below ``tol`` twice in a row.
    """
    with single_threaded_blas():
        return _solve_joint(model, pb, q0, theta0, max_iter, tol)


def _solve_joint(model, pb, q0, theta0, max_iter, tol) -> JointSolution:
    t0 = time.perf_counter()
    lo_q, hi_q = pb.q_lower, pb.q_upper
    lo_t, hi_t = pb.theta_lower, pb.theta_upper
    q = np.clip(q0, lo_q, hi_q)
    theta = np.clip(theta0, lo_t, hi_t)
    cost = _cost(model, pb, q, theta)
    lam, nu = 1e-3, 2.0
    status, converged, it, small = "maximum iterations", False, 0, 0
    blocks = None
    for it in range(1, max_iter + 1):  # noqa: B007 - the count is reported after the loop
        if blocks is None:
            blocks = _normal_equations(model, pb, q, theta)
        g_q, g_t = blocks[3], blocks[4]
        fq = _free_mask(q, g_q, lo_q, hi_q)  # (K, D)
        ft = _free_mask(theta, g_t, lo_t, hi_t)
        dq_fix, dt_fix = np.zeros_like(q), np.zeros_like(theta)
        for _pass in range(3):
            dq, dt = _reduced_step(blocks, lam, fq, ft, dq_fix, dt_fix)
            cq = fq & ((q + dq < lo_q) | (q + dq > hi_q))
            ct = ft & ((theta + dt < lo_t) | (theta + dt > hi_t))
            if not (cq.any() or ct.any()):
                break
            dq_fix = np.where(cq, np.clip(q + dq, lo_q, hi_q) - q, dq_fix)
            dt_fix = np.where(ct, np.clip(theta + dt, lo_t, hi_t) - theta, dt_fix)
            fq, ft = fq & ~cq, ft & ~ct
        q_new = np.clip(q + dq, lo_q, hi_q)
        t_new = np.clip(theta + dt, lo_t, hi_t)
        predicted = _quadratic_decrease(blocks, q_new - q, t_new - theta)
        c_new = _cost(model, pb, q_new, t_new)
        rho = (cost - c_new) / predicted if predicted > 0 else -1.0
        if c_new < cost:
            rel = (cost - c_new) / max(cost, 1e-300)
            q, theta, cost = q_new, t_new, c_new
            lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * min(rho, 1.0) - 1.0) ** 3), 1e-12)
            nu = 2.0
            blocks = None
            if rel < tol:
                small += 1
                if small >= 2 or rel < 1e-3 * tol:
                    status, converged = "converged", True
                    break
            else:
                small = 0
        else:
            lam *= nu
            nu *= 2.0
            if lam > 1e10:
                status, converged = "no further decrease", True
                break
    return JointSolution(q, theta, float(cost), it, converged, status, time.perf_counter() - t0)


def solve_joint_ipopt(model: CalibrationModel, pb: JointProblem, q0: np.ndarray, theta0: np.ndarray, *,
                      max_iter: int = 300) -> JointSolution:
    """The same problem through ``casadi.nlpsol('ipopt')`` with the exact Hessian (slow to build)."""
    t0 = time.perf_counter()
    K, D = q0.shape
    S, M = model.n_scales, model.marker_set.n_markers
    P = S + 3 * M
    Q = ca.SX.sym("q", D, K)
    theta = ca.SX.sym("theta", P)
    s, offsets = theta[:S], ca.reshape(theta[S:], 3, M)
    X = model.markers.map(K)(Q, ca.repmat(s, 1, K), ca.repmat(offsets, 1, K))  # (3, M K)
    E = X - ca.DM(pb.y.reshape(K * M, 3).T)
    data = 0.5 * ca.dot(ca.sum1(E * E).T, ca.DM(pb.w.ravel())) / pb.noise ** 2
    pr = ca.mtimes(ca.DM(pb.prior_A), theta) - ca.DM(pb.prior_b)
    f = data + 0.5 * ca.sumsqr(pr) + 0.5 * ca.sum2(ca.sum1(Q * ca.mtimes(ca.DM(pb.pose_prior), Q)))
    if pb.posture is not None:
        f += posture_cost_sx(model.skeleton, pb.posture, Q)
    solver = ca.nlpsol("calibration_ipopt", "ipopt", {"x": ca.vertcat(ca.vec(Q), theta), "f": f}, {
        "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
        "ipopt.tol": 1e-10, "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8})
    big = 1e20
    lbx = np.concatenate([np.tile(np.where(np.isfinite(pb.q_lower), pb.q_lower, -big), K), pb.theta_lower])
    ubx = np.concatenate([np.tile(np.where(np.isfinite(pb.q_upper), pb.q_upper, big), K), pb.theta_upper])
    x0 = np.concatenate([np.clip(q0, pb.q_lower, pb.q_upper).ravel(), theta0])
    sol = solver(x0=x0, lbx=lbx, ubx=ubx)
    st = solver.stats()
    xs = np.asarray(sol["x"]).ravel()
    return JointSolution(xs[:K * D].reshape(K, D), xs[K * D:], float(sol["f"]), int(st.get("iter_count", -1)),
                         bool(st.get("success", False)), str(st.get("return_status", "")),
                         time.perf_counter() - t0)
