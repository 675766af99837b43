"""The compiled Levenberg–Marquardt path of the point IK (:class:`~retarget.ik.point_ik.PointIK`).

The problem of :mod:`retarget.ik.point_ik` over the free DOFs ``q (n,)``, with ``Δ = q − q_ref[free]``::

    cost(q) = Σᵢ w_refᵢ Δᵢ² + w_smooth ‖Δ − Δ_prev‖² + Σₚₐ w_targetₚₐ (xₚₐ − targetₚₐ)²
              + w_floor Σₚ activeₚ (zₚ − z_boundₚ)²
    subject to lower ≤ q ≤ upper   (hard: the projected LM keeps every iterate inside)

The band ``z_lower ≤ z ≤ z_upper`` (the floor) is an active set kept by the caller
(:class:`~retarget.ik.point_ik.PointIK`): a point on it is held at its bound (plus a shift that the
caller's augmented-Lagrangian update grows until the point meets the bound itself) by a quadratic of
weight ``FLOOR_WEIGHT``, the others are free. A one-sided penalty would be
simpler, but its kink at the bound spoils the Gauss–Newton model of every step that crosses it (the
LM then crawls with a huge μ); with the active set fixed each solve is smooth, and the set is
corrected between solves (a point that went through the floor joins, one that the quadratic pulls
down leaves).

Named CasADi functions, generated once per structure (skeleton topology, DOF axes, rest rotations,
the joints the points ride on, the free DOFs: :func:`point_structure_key`) and compiled with gcc like
the marker IK's (:mod:`retarget.ik.codegen`); lengths and offsets are inputs, so a calibrated or
scaled skeleton of the same rig reuses the library::

    point_step(q, q_ref, delta_prev, targets, w_target, z_bound, active, w_ref, w_smooth, w_floor,
               mu, lower, upper, joint_offsets, point_offsets)
        -> (cost, q_trial, predicted, gradient_norm, decrement, step_norm)
    point_cost(q, q_ref, delta_prev, targets, w_target, z_bound, active, w_ref, w_smooth, w_floor,
               joint_offsets, point_offsets) -> (cost, x)

Shapes: ``q``, ``delta_prev``, ``w_ref``, ``lower``, ``upper (n,)``; ``q_ref (D,)``; ``targets``,
``w_target``, ``x (3, P)`` (the memory layout of a C-ordered ``(P, 3)`` array); ``z_bound (P,)``
metres (finite), ``active (P,)`` 1 where the point is held at its bound, else 0;
``joint_offsets (3, J)``; ``point_offsets (3, P)`` metres; the rest scalars. The step is the marker
IK's (:func:`retarget.ik.symbolic.ik_step_function`): Marquardt damping ``μ·diag(H)``, an active set
for variables on a bound pushed outwards, LDLᵀ leaves first, a clip into the bounds.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from mocap.skeleton import Skeleton
from retarget.ik import codegen
from retarget.ik.lm_kernel import Slot, lm_minimise
from retarget.ik.symbolic import forward_kinematics_sx

__all__ = ["FLOOR_WEIGHT", "PointKernel", "point_functions", "point_structure_key", "point_symbolic_functions"]

#: Weight per m² of a held point's quadratic (the transfer's heaviest target weight is 10⁶ per m²):
#: stiffer makes the curved floor manifold spoil the Gauss–Newton model of every long step.
FLOOR_WEIGHT = 1e8

_IN = ["q", "q_ref", "delta_prev", "targets", "w_target", "z_bound", "active", "w_ref", "w_smooth", "w_floor"]
_GEOMETRY = ["joint_offsets", "point_offsets"]
_FUNCTION_CACHE: dict[tuple, codegen.CompiledFunctions] = {}


def point_structure_key(skeleton: Skeleton, point_joints: np.ndarray, free: np.ndarray) -> str:
    """The disk-cache key of the point IK functions: the skeleton's structure, the points' joints, the
    free DOFs."""
    return codegen.skeleton_structure_key(skeleton, [int(j) for j in point_joints], "point-lm-2",
                                          ",".join(str(int(i)) for i in free))


def point_symbolic_functions(skeleton: Skeleton, point_joints: np.ndarray, free: np.ndarray) -> list[ca.Function]:
    """``[point_step, point_cost]`` as SX functions (see the module docstring)."""
    pj = [int(j) for j in point_joints]
    dofs = [int(i) for i in free]
    P, D, n = len(pj), skeleton.n_dofs, len(dofs)
    sym = ca.SX.sym
    q, q_ref, delta_prev = sym("q", n), sym("q_ref", D), sym("delta_prev", n)
    targets, w_target = sym("targets", 3, P), sym("w_target", 3, P)
    z_bound, active = sym("z_bound", P), sym("active", P)
    w_ref, w_smooth, w_floor = sym("w_ref", n), sym("w_smooth"), sym("w_floor")
    mu, lower, upper = sym("mu"), sym("lower", n), sym("upper", n)
    joint_offsets, point_offsets = sym("joint_offsets", 3, skeleton.n_joints), sym("point_offsets", 3, P)

    full = [q_ref[i] for i in range(D)]
    for k, i in enumerate(dofs):
        full[i] = q[k]
    fk = forward_kinematics_sx(skeleton, ca.vertcat(*full), joint_offsets)
    x = ca.horzcat(*[ca.mtimes(fk.rotations[j], point_offsets[:, p]) + fk.origins[j] for p, j in enumerate(pj)])
    # the moving-axis Jacobian (3P, n), point-major rows like vec(x)
    jac = ca.SX(3 * P, n)
    for p, j in enumerate(pj):
        for k, i in enumerate(dofs):
            if skeleton.ancestors[j, skeleton.dof_joint[i]]:
                axis = fk.dof_axes[i]
                jac[3 * p:3 * p + 3, k] = ca.cross(axis, x[:, p] - fk.dof_pivots[i]) \
                    if skeleton.dof_is_rotation[i] else axis
    violation = active * (x[2, :].T - z_bound)  # (P,)
    held = ca.vec(ca.vertcat(ca.SX.zeros(2, P), active.T))  # (3P,): the z rows of the held points
    residual = ca.vec(x - targets)
    w = ca.vec(w_target)
    delta = q - q_ref[dofs]
    change = delta - delta_prev
    cost = ca.dot(w_ref, delta ** 2) + w_smooth * ca.sumsqr(change) + ca.dot(w, residual ** 2) \
        + w_floor * ca.sumsqr(violation)
    pull = w * residual + w_floor * ca.vec(ca.vertcat(ca.SX.zeros(2, P), violation.T))
    g = 2 * (w_ref * delta + w_smooth * change + ca.mtimes(jac.T, pull))
    H = 2 * (ca.diag(w_ref + w_smooth) + ca.mtimes(jac.T, ca.mtimes(ca.diag(w + w_floor * held), jac)))
    q_trial, predicted, gradient_norm, decrement, step_norm = _projected_lm_step(q, g, H, mu, lower, upper)
    common = [q, q_ref, delta_prev, targets, w_target, z_bound, active, w_ref, w_smooth, w_floor]
    step = ca.Function("point_step", [*common, mu, lower, upper, joint_offsets, point_offsets],
                       [cost, q_trial, predicted, gradient_norm, decrement, step_norm],
                       _IN + ["mu", "lower", "upper"] + _GEOMETRY,
                       ["cost", "q_trial", "predicted", "gradient_norm", "decrement", "step_norm"])
    cost_fn = ca.Function("point_cost", [*common, joint_offsets, point_offsets], [cost, x], _IN + _GEOMETRY,
                          ["cost", "x"])
    return [step, cost_fn]


def _projected_lm_step(q, g, H, mu, lower, upper):
    """The bounded LM step of :func:`retarget.ik.symbolic.ik_step_function` for gradient ``g`` and
    Gauss–Newton matrix ``H`` (variables in topological order, so reversed is leaves first)."""
    n = q.shape[0]
    eps_bound = 1e-12
    fixed = ca.logic_or(ca.logic_and(q <= lower + eps_bound, g > 0), ca.logic_and(q >= upper - eps_bound, g < 0))
    free = 1 - fixed
    H_lm = H + ca.diag(mu * (ca.diag(H) + 1e-12))
    H_red = H_lm * ca.mtimes(free, free.T) + ca.diag(fixed)
    g_red = g * free
    order = list(range(n))[::-1]
    Dl, LT, perm = ca.ldl(H_red[order, order], False)
    dq = (-ca.ldl_solve(g_red[order], Dl, LT, perm))[[order.index(i) for i in range(n)]]
    q_trial = ca.fmin(ca.fmax(q + dq, lower), upper)
    d = q_trial - q
    predicted = -(ca.dot(g, d) + 0.5 * ca.dot(d, ca.mtimes(H, d)))
    return q_trial, predicted, ca.mmax(ca.fabs(g_red)), -ca.dot(g_red, dq), ca.mmax(ca.fabs(d))


def point_functions(skeleton: Skeleton, point_joints: np.ndarray, free: np.ndarray, *, compile: bool | None = None,
                    cache_dir: str | None = None, log=None) -> codegen.CompiledFunctions:
    """The compiled ``point_step`` and ``point_cost`` for this structure: from this process's cache,
    else the disk cache, else generated and compiled now (once per structure)."""
    key = point_structure_key(skeleton, point_joints, free)
    cache_key = (key, compile, cache_dir)
    if cache_key not in _FUNCTION_CACHE:
        directory = None if cache_dir is None else Path(cache_dir)
        _FUNCTION_CACHE[cache_key] = codegen.compile_functions(
            lambda: point_symbolic_functions(skeleton, point_joints, free), key, names=["point_step", "point_cost"],
            compile=compile, directory=directory, log=log)
    return _FUNCTION_CACHE[cache_key]


class PointKernel:
    """The per-frame LM loop of the point IK over buffer-bound compiled functions.

    Set ``q`` (the start), ``q_ref``, ``delta_prev``, ``targets``, ``w_target``, ``z_bound`` and
    ``active`` in place, call :meth:`run`; ``q`` then holds the solution. ``w_ref``, ``w_smooth``,
    the bounds and the geometry are fixed for the kernel's life.
    """

    def __init__(self, skeleton: Skeleton, point_joints: np.ndarray, point_offsets: np.ndarray, free: np.ndarray, *,
                 w_ref: np.ndarray, w_smooth: float, max_iterations: int = 100, rel_tolerance: float = 1e-6,
                 abs_tolerance: float = 1e-12, step_tolerance: float = 1e-7, compile: bool | None = None,
                 cache_dir: str | None = None, log=None):
        P, D, n = len(point_joints), skeleton.n_dofs, len(free)
        cf = point_functions(skeleton, point_joints, free, compile=compile, cache_dir=cache_dir, log=log)
        self.compiled = cf
        self.q = np.zeros(n)
        self.q_ref = np.zeros(D)
        self.delta_prev = np.zeros(n)
        self.targets = np.zeros((P, 3))
        self.w_target = np.zeros((P, 3))
        self.z_bound = np.zeros(P)
        self.active = np.zeros(P)
        self.w_ref = np.ascontiguousarray(w_ref, dtype=float).reshape(n)
        self.w_smooth = np.array([float(w_smooth)])
        self.w_floor = np.array([FLOOR_WEIGHT])
        self.mu = np.array([1e-3])
        self.lower = np.ascontiguousarray(skeleton.lower[free], dtype=float)
        self.upper = np.ascontiguousarray(skeleton.upper[free], dtype=float)
        self.joint_offsets = np.ascontiguousarray(skeleton.offsets, dtype=float)
        self.point_offsets = np.ascontiguousarray(point_offsets, dtype=float).reshape(P, 3)
        self.cost = np.zeros(1)
        self.x = np.zeros((P, 3))
        self.tolerances = (rel_tolerance, abs_tolerance, step_tolerance, max_iterations)
        self._buffers: list = []  # the buffers hold raw pointers into the arrays: keep both alive
        common = [self.q_ref, self.delta_prev, self.targets, self.w_target, self.z_bound, self.active, self.w_ref,
                  self.w_smooth, self.w_floor]
        geometry = [self.joint_offsets, self.point_offsets]
        self._slots = (Slot(n), Slot(n))
        for slot in self._slots:
            slot.step = self._bind(cf.functions["point_step"], [slot.q, *common, self.mu, self.lower, self.upper,
                                                                *geometry],
                                   [slot.cost, slot.q_trial, slot.predicted, slot.gradient_norm, slot.decrement,
                                    slot.step_norm])
        self._here = self._bind(cf.functions["point_cost"], [self.q, *common, *geometry], [self.cost, self.x])

    def _bind(self, fn: ca.Function, args: list, results: list):
        buf, ev = fn.buffer()
        for i, arr in enumerate(args):
            buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg]  # the memoryview typemap gives the size
        for i, arr in enumerate(results):
            buf.set_res(i, memoryview(arr))  # type: ignore[call-arg]  # (as in lm_kernel)
        self._buffers.append(buf)
        return ev

    def evaluate(self) -> np.ndarray:
        """The points' world positions ``(P, 3)`` at ``self.q`` (``self.cost`` updated too)."""
        self._here()
        return self.x

    def run(self, mu0: float = 1e-9) -> tuple[int, int]:
        """Minimise from ``self.q`` in place; returns ``(iterations, status)`` (:mod:`retarget.ik.status`)."""
        rel, floor, step_tol, max_it = self.tolerances
        cur, nxt = self._slots
        cur.q[:] = self.q
        done, it, status = lm_minimise(cur, nxt, self.mu, mu0, rel=rel, floor=floor, step_tol=step_tol,
                                       max_it=max_it)
        self.q[:] = done.q
        return it, status
