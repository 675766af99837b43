"""CasADi model of a skeleton and its marker set: forward kinematics, marker positions, derivatives.

The same matrix-stack traversal as :func:`mocap.kinematics.forward_kinematics`, written once in CasADi's
scalar graph (``SX``) so that CasADi can differentiate it and generate C for it. Every piece is a named
:class:`casadi.Function` whose input and output names equal the Python names used here::

    marker_positions(q, joint_offsets, marker_offsets) -> (x)
    marker_jacobian(q, joint_offsets, marker_offsets) -> (x, jacobian)
    ik_cost(q, targets, weights, q_prev, damping, loss, scale, joint_offsets, marker_offsets)
        -> (cost, distances)
    ik_step(q, targets, weights, q_prev, damping, loss, scale, mu, lower, upper, joint_offsets,
            marker_offsets) -> (cost, q_trial, predicted, gradient_norm, decrement, step_norm)

Shapes (CasADi is column-major, so a ``(3, M)`` CasADi matrix has the memory layout of a C-ordered
``(M, 3)`` numpy array — the project's layout — and buffers can be shared without copies):

- ``q (D,)`` radians / metres; ``q_prev (D,)``; ``lower``, ``upper (D,)``
- ``joint_offsets (3, J)`` metres (``Skeleton.offsets.T``); ``marker_offsets (3, M)`` metres
  (``MarkerSet.offsets.T``)
- ``x``, ``targets (3, M)`` metres, world frame; ``jacobian (3M, D)``, rows marker-major
  (row ``3m + k`` is coordinate ``k`` of marker ``m``), so it reshapes to ``(M, 3, D)`` like
  :func:`mocap.kinematics.point_jacobian`
- ``weights (M,)`` ≥ 0 (0 for a missing marker; its target must then be finite, e.g. 0)
- ``damping``, ``scale``, ``mu`` scalars; ``loss`` the index of the loss in :data:`LOSSES`
  (0 squared, 1 Huber, 2 Cauchy — an input, so one compiled library serves all three);
  ``distances (M,)`` metres ``‖xₘ − targetₘ‖``

Geometry (offsets) is an *input*, not a constant: the generated code depends only on the structure of
the skeleton (topology, DOF kinds and axes, rest rotations) and of the marker set (which joint each
marker rides on), so a calibrated subject — same rig, new offsets — reuses the compiled library instead
of waiting for gcc again. :func:`structure_key` is the hash the cache is keyed by.

The IK objective (see :mod:`retarget.ik`) is ``Σₘ wₘ ρ(‖xₘ(q) − targetₘ‖) + λ‖q − q_prev‖²`` with
``ρ(e) = e²`` (``"squared"``), the Huber function ``e² (e ≤ δ), 2δe − δ² (e > δ)`` or the Cauchy
function ``δ² log(1 + e²/δ²)``; ``δ`` is ``scale`` in metres. :func:`ik_step_function` is one projected
Levenberg–Marquardt step on it: the Gauss–Newton model with iteratively reweighted least squares
weights ``ω = ρ'(e) / 2e`` (1 for squared loss, ``min(1, δ/e)`` for Huber), its normal equations
built by the composite-rigid-body algorithm (:func:`normal_equations_sx`), Marquardt damping
``μ·diag(H)``, an active set for DOFs that sit on a bound and are pushed outwards, a sparse LDLᵀ
solve (leaves first: no fill-in) and a clip into the bounds.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton

__all__ = [
    "LOSSES",
    "FKSymbols",
    "forward_kinematics_sx",
    "gauss_newton_hessian_sx",
    "geometric_jacobian_sx",
    "ik_cost_function",
    "ik_objective_sx",
    "ik_step_function",
    "loss_code",
    "marker_jacobian_function",
    "marker_positions_function",
    "marker_positions_sx",
    "normal_equations_sx",
]

#: Robust losses ρ understood by the IK functions.
LOSSES = ("squared", "huber", "cauchy")

# --- forward kinematics in SX --------------------------------------------------------------------

def _rotation_about_axis(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' formula ``R = cos θ I + (1 − cos θ) a aᵀ + sin θ [a]×`` for a constant unit axis.

    SX drops the products with the zero entries of a principal axis, so ``R(Z, θ)`` is 5 nonzeros.
    """
    c, s = ca.cos(angle), ca.sin(angle)
    axis = np.asarray(axis, dtype=float)
    nz = np.flatnonzero(axis)
    R = ca.SX(3, 3)
    if nz.size == 1 and abs(abs(axis[nz[0]]) - 1.0) < 1e-15:
        # a principal axis ±e_k: the entry (k, k) is exactly 1, not c + (1 − c)
        k = int(nz[0])
        a, b = (k + 1) % 3, (k + 2) % 3
        sgn = float(np.sign(axis[k]))
        R[k, k] = 1.0
        R[a, a] = c
        R[b, b] = c
        R[a, b] = -sgn * s
        R[b, a] = sgn * s
        return R
    x, y, z = (float(v) for v in axis)
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    A = np.outer(axis, axis)
    for i in range(3):
        for k in range(3):
            e = c if i == k else 0
            if A[i, k] != 0.0:
                e = e + (1 - c) * A[i, k]
            if K[i, k] != 0.0:
                e = e + s * K[i, k]
            if not (isinstance(e, int) and e == 0):
                R[i, k] = e
    return R


def _const(a: np.ndarray) -> ca.SX:
    """A numeric matrix as SX with exact zeros made structural (so products with them vanish)."""
    a = np.asarray(a, dtype=float)
    a2 = a.reshape(a.shape[0], -1) if a.ndim > 1 else a.reshape(-1, 1)
    return ca.SX(ca.DM(ca.sparsify(ca.DM(a2))))


class FKSymbols(NamedTuple):
    """Forward kinematics as SX: per joint ``rotations[j] (3, 3)``, ``origins[j] (3, 1)`` (world), and
    per DOF the world ``dof_axes[i] (3, 1)`` and ``dof_pivots[i] (3, 1)`` that the moving-axis formula
    needs (like :class:`mocap.kinematics.FKResult`)."""

    rotations: list
    origins: list
    dof_axes: list
    dof_pivots: list


def forward_kinematics_sx(skeleton: Skeleton, q: ca.SX, joint_offsets: ca.SX | None = None) -> FKSymbols:
    """World rotation and origin of every joint, and each DOF's world axis and pivot, as SX.

    Parameters
    ----------
    q : SX (D, 1)
    joint_offsets : SX (3, J) or None
        Each joint's offset in its parent frame; the skeleton's numeric offsets if None.

    Same convention as :func:`mocap.kinematics.forward_kinematics_full`:
    ``parent_T_joint = Translate(offset + Σ tᵢ axisᵢ) · R_rest · Π R(axisₖ, qₖ)``.
    """
    if q.shape != (skeleton.n_dofs, 1):
        raise ValueError(f"q must be SX ({skeleton.n_dofs}, 1), got {q.shape}")
    rotations: list[ca.SX] = []
    origins: list[ca.SX] = []
    axes: list[ca.SX] = [None] * skeleton.n_dofs  # type: ignore[list-item]
    pivots: list[ca.SX] = [None] * skeleton.n_dofs  # type: ignore[list-item]
    rot = skeleton.dof_is_rotation
    d0 = 0
    for j in range(skeleton.n_joints):
        n = len(skeleton.joint_dofs[j])
        idx = range(d0, d0 + n)
        d0 += n
        p = int(skeleton.parents[j])
        t_local = _const(skeleton.offsets[j]) if joint_offsets is None else joint_offsets[:, j]
        for i in idx:
            if not rot[i]:
                t_local = t_local + q[i] * _const(skeleton.dof_axis[i])
        rest = skeleton.rest_rotations[j]
        if p < 0:
            R = _const(rest)
            origin = t_local
        else:
            R = rotations[p] if np.array_equal(rest, np.eye(3)) else ca.mtimes(rotations[p], _const(rest))
            origin = ca.mtimes(rotations[p], t_local) + origins[p]
        for i in idx:
            pivots[i] = origin
            if rot[i]:
                axes[i] = ca.mtimes(R, _const(skeleton.dof_axis[i]))
                R = ca.mtimes(R, _rotation_about_axis(skeleton.dof_axis[i], q[i]))
            else:
                a = _const(skeleton.dof_axis[i])
                axes[i] = a if p < 0 else ca.mtimes(rotations[p], a)
        rotations.append(R)
        origins.append(origin)
    return FKSymbols(rotations, origins, axes, pivots)


def marker_positions_sx(marker_set: MarkerSet, q: ca.SX, joint_offsets: ca.SX | None = None,
                        marker_offsets: ca.SX | None = None, *, fk: FKSymbols | None = None) -> ca.SX:
    """World marker positions ``x (3, M)`` as an SX expression of ``q (D, 1)``."""
    if fk is None:
        fk = forward_kinematics_sx(marker_set.skeleton, q, joint_offsets)
    cols = []
    for m in range(marker_set.n_markers):
        j = int(marker_set.joints[m])
        off = _const(marker_set.offsets[m]) if marker_offsets is None else marker_offsets[:, m]
        cols.append(ca.mtimes(fk.rotations[j], off) + fk.origins[j])
    return ca.horzcat(*cols) if cols else ca.SX(3, 0)


def geometric_jacobian_sx(marker_set: MarkerSet, fk: FKSymbols, x: ca.SX) -> ca.SX:
    """The seed's moving-axis formula in SX: ``∂xₘ/∂θᵢ = wᵢ × (xₘ − pᵢ)`` for a rotation DOF,
    ``axisᵢ`` for a translation DOF, structurally zero where DOF i does not move marker m.

    Returns ``(3M, D)`` with marker-major rows. It is the same matrix as CasADi's algorithmic
    derivative ``jacobian(vec(x), q)`` (checked in the tests), in about a fifth of the operations:
    AD sweeps the whole chain once per colour of the sparsity pattern, the formula needs one cross
    product per (marker, DOF) pair.
    """
    sk = marker_set.skeleton
    M, D = marker_set.n_markers, sk.n_dofs
    J = ca.SX(3 * M, D)
    for m in range(M):
        affects = np.flatnonzero(sk.ancestors[int(marker_set.joints[m])][sk.dof_joint])
        xm = x[:, m]
        for i in affects:
            col = ca.cross(fk.dof_axes[i], xm - fk.dof_pivots[i]) if sk.dof_is_rotation[i] else fk.dof_axes[i]
            J[3 * m:3 * m + 3, int(i)] = col
    return J


class _Symbols(NamedTuple):
    q: ca.SX
    joint_offsets: ca.SX
    marker_offsets: ca.SX
    x: ca.SX
    jacobian: ca.SX
    fk: FKSymbols


def _symbols(marker_set: MarkerSet, jacobian: str = "geometric") -> _Symbols:
    sk = marker_set.skeleton
    q = ca.SX.sym("q", sk.n_dofs)
    joint_offsets = ca.SX.sym("joint_offsets", 3, sk.n_joints)
    marker_offsets = ca.SX.sym("marker_offsets", 3, marker_set.n_markers)
    fk = forward_kinematics_sx(sk, q, joint_offsets)
    x = marker_positions_sx(marker_set, q, joint_offsets, marker_offsets, fk=fk)
    if jacobian not in ("ad", "geometric"):
        raise ValueError(f"jacobian must be 'ad' or 'geometric', got {jacobian!r}")
    if jacobian == "ad":
        J = ca.jacobian(ca.vec(x), q)  # (3M, D), marker-major rows because vec is column-major
    else:
        J = geometric_jacobian_sx(marker_set, fk, x)
    return _Symbols(q, joint_offsets, marker_offsets, x, J, fk)


def marker_positions_function(marker_set: MarkerSet) -> ca.Function:
    """``marker_positions(q, joint_offsets, marker_offsets) -> (x)``; see the module docstring for shapes."""
    s = _symbols(marker_set)
    return ca.Function("marker_positions", [s.q, s.joint_offsets, s.marker_offsets], [s.x],
                       ["q", "joint_offsets", "marker_offsets"], ["x"])


def marker_jacobian_function(marker_set: MarkerSet, *, jacobian: str = "ad") -> ca.Function:
    """``marker_jacobian(q, joint_offsets, marker_offsets) -> (x, jacobian)``, ``jacobian (3M, D)``.

    ``jacobian="ad"``: CasADi's algorithmic derivative of the FK; ``"geometric"``: the moving-axis
    formula (:func:`geometric_jacobian_sx`). They agree to rounding.
    """
    s = _symbols(marker_set, jacobian)
    return ca.Function("marker_jacobian", [s.q, s.joint_offsets, s.marker_offsets], [s.x, s.jacobian],
                       ["q", "joint_offsets", "marker_offsets"], ["x", "jacobian"])


# --- the IK objective ----------------------------------------------------------------------------

def loss_code(loss: str) -> int:
    """The number the ``loss`` input of the IK functions takes for a loss name (see :data:`LOSSES`)."""
    if loss not in LOSSES:

        raise SpecificationError(f"unknown loss {loss!r}; available: {', '.join(LOSSES)}")
    return LOSSES.index(loss)


def _rho(e2: ca.SX, scale: ca.SX, loss: ca.SX) -> ca.SX:
    """ρ of the distance, from the squared distance ``e2``; ``loss`` is the code of :func:`loss_code`.

    All three are evaluated and one selected, so one compiled library serves every loss.
    """
    e = ca.sqrt(e2 + 1e-24)  # + tiny² keeps the derivative of the unselected linear branch finite at 0
    huber = ca.if_else(e2 <= scale**2, e2, 2 * scale * e - scale**2)
    cauchy = scale**2 * ca.log1p(e2 / scale**2)
    return ca.if_else(loss == 1, huber, ca.if_else(loss == 2, cauchy, e2))


def _irls_weight(e2: ca.SX, scale: ca.SX, loss: ca.SX) -> ca.SX:
    """``ω = ρ'(e) / 2e``: the weight that makes the quadratic model touch ρ at the current residual."""
    huber = ca.if_else(e2 <= scale**2, 1.0, scale / ca.sqrt(e2 + 1e-24))
    cauchy = 1.0 / (1.0 + e2 / scale**2)
    return ca.if_else(loss == 1, huber, ca.if_else(loss == 2, cauchy, 1.0))


class _ObjectiveSymbols(NamedTuple):
    s: _Symbols
    targets: ca.SX
    weights: ca.SX
    q_prev: ca.SX
    damping: ca.SX
    loss: ca.SX
    scale: ca.SX
    residual: ca.SX  # (3, M)
    e2: ca.SX  # (M, 1)
    cost: ca.SX


def _objective(marker_set: MarkerSet, jacobian: str = "geometric") -> _ObjectiveSymbols:
    s = _symbols(marker_set, jacobian)
    M, D = marker_set.n_markers, marker_set.skeleton.n_dofs
    targets = ca.SX.sym("targets", 3, M)
    weights = ca.SX.sym("weights", M)
    q_prev = ca.SX.sym("q_prev", D)
    damping = ca.SX.sym("damping")
    loss = ca.SX.sym("loss")
    scale = ca.SX.sym("scale")
    residual = s.x - targets
    e2 = ca.sum1(residual**2).T
    cost = ca.dot(weights, _rho(e2, scale, loss)) + damping * ca.sumsqr(s.q - q_prev)
    return _ObjectiveSymbols(s, targets, weights, q_prev, damping, loss, scale, residual, e2, cost)


_COMMON_IN = ["q", "targets", "weights", "q_prev", "damping", "loss", "scale"]
_GEOMETRY_IN = ["joint_offsets", "marker_offsets"]


def ik_objective_sx(marker_set: MarkerSet) -> dict:
    """The IK objective as SX for a general NLP solver (``nlpsol``).

    Returns a dict with ``q`` (the decision variable), ``p`` (all parameters stacked, in the order
    ``targets (3M, column-major), weights (M), q_prev (D), damping, loss, scale, joint_offsets (3J),
    marker_offsets (3M)``), ``f`` (the cost), ``p_names``/``p_sizes`` describing ``p``, and the
    intermediate symbols (``symbols``) for building Gauss–Newton Hessians.
    """
    o = _objective(marker_set)
    parts = [("targets", o.targets), ("weights", o.weights), ("q_prev", o.q_prev), ("damping", o.damping),
             ("loss", o.loss), ("scale", o.scale), ("joint_offsets", o.s.joint_offsets),
             ("marker_offsets", o.s.marker_offsets)]
    p = ca.vertcat(*[ca.vec(v) for _, v in parts])
    return {"q": o.s.q, "p": p, "f": o.cost, "p_names": [n for n, _ in parts],
            "p_sizes": [int(v.numel()) for _, v in parts], "symbols": o}


def gauss_newton_hessian_sx(o: _ObjectiveSymbols) -> ca.SX:
    """``H = 2 Jᵀ diag(w ω) J + 2λI`` (D, D) of the objective symbols, with IRLS weights ω, by the
    matrix product (the reference :func:`normal_equations_sx` is checked against)."""
    D = o.q_prev.shape[0]
    c = o.weights * _irls_weight(o.e2, o.scale, o.loss)
    c3 = ca.vec(ca.repmat(c.T, 3, 1))  # (3M, 1), marker-major like J's rows
    J = o.s.jacobian
    upper = ca.triu(ca.mtimes(J.T, ca.mtimes(ca.diag(c3), J)))
    return 2 * (upper + ca.triu(upper, False).T) + 2 * o.damping * ca.SX.eye(D)


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def normal_equations_sx(marker_set: MarkerSet, o: _ObjectiveSymbols) -> tuple[ca.SX, ca.SX]:
    """Gradient ``g (D,)`` and Gauss–Newton matrix ``H (D, D)`` of the objective, without forming J.

    ``JᵀCJ`` is the joint-space inertia matrix of point masses ``cₘ = wₘωₘ`` sitting at the markers
    (the kinetic energy ``½ Σ cₘ‖ẋₘ‖²`` written in ``q̇``), so the composite-rigid-body algorithm builds
    it: every subtree's composite "inertia" (mass ``m = Σc``, first moment ``h = Σ c x``, rotational
    inertia ``Ī = tr(S) I − S`` with ``S = Σ c x xᵀ``, about the world origin) is summed leaves first;
    DOF k's motion ``sₖ = (ωₖ, vₖ)`` — ``(aₖ, pₖ × aₖ)`` for a rotation about ``aₖ`` through ``pₖ``,
    ``(0, axisₖ)`` for a translation — gives the spatial force ``Fₖ = (Ī ωₖ + h × vₖ, m vₖ + ωₖ × h)``
    of its joint's subtree, and ``Hᵢₖ = 2 sᵢ · Fₖ`` for every DOF i on the chain above. The gradient is
    ``gᵢ = 2 (ωᵢ · n + vᵢ · f)`` with the subtree's ``f = Σ c r`` and ``n = Σ c x × r``. About a fifth of
    the operations of ``Jᵀ diag(c) J`` for the ``human`` rig (each pair of DOFs costs one 6-vector dot
    product instead of a sum over markers), and the same numbers (checked in the tests).
    """
    sk = marker_set.skeleton
    fk = o.s.fk
    x = o.s.x
    D, Jn = sk.n_dofs, sk.n_joints
    c = o.weights * _irls_weight(o.e2, o.scale, o.loss)
    zero3 = ca.SX.zeros(3, 1)
    mass = [ca.SX(0)] * Jn
    first = [zero3] * Jn
    second = [ca.SX.zeros(3, 3)] * Jn
    force = [zero3] * Jn
    torque = [zero3] * Jn
    for m in range(marker_set.n_markers):
        j = int(marker_set.joints[m])
        xm, cm = x[:, m], c[m]
        cx = cm * xm
        cr = cm * o.residual[:, m]
        mass[j] = mass[j] + cm
        first[j] = first[j] + cx
        second[j] = second[j] + ca.mtimes(cx, xm.T)
        force[j] = force[j] + cr
        torque[j] = torque[j] + _cross(xm, cr)
    for j in range(Jn - 1, 0, -1):  # leaves first: parents come before children
        p = int(sk.parents[j])
        if p >= 0:
            mass[p] = mass[p] + mass[j]
            first[p] = first[p] + first[j]
            second[p] = second[p] + second[j]
            force[p] = force[p] + force[j]
            torque[p] = torque[p] + torque[j]
    omega, vel = [], []
    for i in range(D):
        if sk.dof_is_rotation[i]:
            omega.append(fk.dof_axes[i])
            vel.append(_cross(fk.dof_pivots[i], fk.dof_axes[i]))
        else:
            omega.append(zero3)
            vel.append(fk.dof_axes[i])
    g = ca.SX.zeros(D, 1)
    H = ca.SX(D, D)
    anc = sk.ancestors
    for k in range(D):
        jk = int(sk.dof_joint[k])
        inertia = ca.trace(second[jk]) * ca.SX.eye(3) - second[jk]
        f_top = ca.mtimes(inertia, omega[k]) + _cross(first[jk], vel[k])
        f_bottom = mass[jk] * vel[k] + _cross(omega[k], first[jk])
        g[k] = 2 * (ca.dot(omega[k], torque[jk]) + ca.dot(vel[k], force[jk])) + 2 * o.damping * (o.s.q[k] - o.q_prev[k])
        for i in range(k + 1):
            if not anc[jk, int(sk.dof_joint[i])]:
                continue
            h_ik = 2 * (ca.dot(omega[i], f_top) + ca.dot(vel[i], f_bottom))
            if i == k:
                h_ik = h_ik + 2 * o.damping
            if h_ik.is_zero():
                continue
            H[i, k] = h_ik
            H[k, i] = h_ik
    return g, H


def ik_cost_function(marker_set: MarkerSet) -> ca.Function:
    """``ik_cost(q, targets, weights, q_prev, damping, loss, scale, joint_offsets, marker_offsets)
    -> (cost, distances)``: the objective and each marker's distance to its target (metres)."""
    o = _objective(marker_set)
    distances = ca.sqrt(o.e2)
    return ca.Function("ik_cost",
                       [o.s.q, o.targets, o.weights, o.q_prev, o.damping, o.loss, o.scale,
                        o.s.joint_offsets, o.s.marker_offsets],
                       [o.cost, distances], _COMMON_IN + _GEOMETRY_IN, ["cost", "distances"])


def ik_step_function(marker_set: MarkerSet, *, jacobian: str = "geometric") -> ca.Function:
    """One projected Levenberg–Marquardt step (see the module docstring).

    ``ik_step(q, targets, weights, q_prev, damping, loss, scale, mu, lower, upper, joint_offsets,
    marker_offsets) -> (cost, q_trial, predicted, gradient_norm, decrement, step_norm)``:

    - ``cost``: the objective at ``q``;
    - ``q_trial (D,)``: ``clip(q + Δq, lower, upper)`` where
      ``(H + μ diag(H))_FF Δq_F = −g_F`` over the free DOFs ``F`` (a DOF is fixed when it sits on a
      bound and the gradient pushes it outwards); ``H = 2 Jᵀ diag(w ω) J + 2λI`` and
      ``g = 2 Jᵀ diag(w ω) r + 2λ(q − q_prev)``;
    - ``predicted``: the decrease the quadratic model predicts for the clipped step,
      ``−(gᵀd + ½ dᵀ H d)`` with ``d = q_trial − q``;
    - ``gradient_norm``: ``max |g_F|``, the projected gradient's ∞-norm;
    - ``decrement``: ``g_Fᵀ (H + μ diag H)_FF⁻¹ g_F`` (≥ 0), twice the decrease the model predicts for
      the step before clipping — the convergence measure (``predicted`` can be negative when the clip
      spoils a long step, which calls for a larger μ, not for stopping);
    - ``step_norm``: ``max |d|``.

    The LDLᵀ factorisation eliminates the DOFs leaves first (reverse topological order): a DOF's
    Hessian row only couples it to DOFs on its own chain, so that order creates no fill-in.
    """
    o = _objective(marker_set, jacobian)
    D = marker_set.skeleton.n_dofs
    q = o.s.q
    mu = ca.SX.sym("mu")
    lower = ca.SX.sym("lower", D)
    upper = ca.SX.sym("upper", D)
    g, H = normal_equations_sx(marker_set, o)
    eps_bound = 1e-12
    fixed = ca.logic_or(ca.logic_and(q <= lower + eps_bound, g > 0),
                        ca.logic_and(q >= upper - eps_bound, g < 0))
    free = 1 - fixed
    H_lm = H + ca.diag(mu * (ca.diag(H) + 1e-12))
    H_red = H_lm * ca.mtimes(free, free.T) + ca.diag(fixed)
    g_red = g * free
    order = list(range(D))[::-1]
    Dl, LT, perm = ca.ldl(H_red[order, order], False)
    dq_ordered = -ca.ldl_solve(g_red[order], Dl, LT, perm)
    dq = dq_ordered[[order.index(i) for i in range(D)]]
    q_trial = ca.fmin(ca.fmax(q + dq, lower), upper)
    d = q_trial - q
    predicted = -(ca.dot(g, d) + 0.5 * ca.dot(d, ca.mtimes(H, d)))
    gradient_norm = ca.mmax(ca.fabs(g_red))
    decrement = -ca.dot(g_red, dq)  # Newton decrement² gᵀ(H + μ diag H)⁻¹g over the free DOFs, ≥ 0
    step_norm = ca.mmax(ca.fabs(d))
    return ca.Function("ik_step",
                       [q, o.targets, o.weights, o.q_prev, o.damping, o.loss, o.scale, mu, lower, upper,
                        o.s.joint_offsets, o.s.marker_offsets],
                       [o.cost, q_trial, predicted, gradient_norm, decrement, step_norm],
                       _COMMON_IN + ["mu", "lower", "upper"] + _GEOMETRY_IN,
                       ["cost", "q_trial", "predicted", "gradient_norm", "decrement", "step_norm"])
