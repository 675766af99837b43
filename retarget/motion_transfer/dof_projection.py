"""Express desired joint rotations in a joint's own degrees of freedom, within its limits.

A joint turns by ``R(q) = R(a₁, q₁) · R(a₂, q₂) ⋯`` about its DOF axes in order (``docs/CONVENTIONS.md``).
:func:`project_rotations` finds, for every frame, the ``q`` inside ``[lower, upper]`` whose rotation is
nearest a desired ``R_des``, in the geodesic sense ``min ‖log(R(q) R_desᵀ)‖²``:

* three mutually orthogonal axes: the exact Euler decomposition in the axes' own basis (both
  branches tried, angles shifted by 2π into the limits where possible), then refined under the bounds;
* one axis: the closed-form projection ``q* = atan2(a·v, tr M − aᵀMa)`` with ``v = vee(M − Mᵀ)``,
  clipped to the bound nearer in angle (the objective is a sinusoid in ``q``);
* anything else (two axes, skewed axes): the rotation vector projected on the axes, then refined.

The refinement is a batched, bounded Gauss-Newton on the rotation-vector residual: the Jacobian of
``log(R(q) R_desᵀ)`` is, to first order, the DOF axes in the parent frame ``[a₁, R₁a₂, R₁R₂a₃]``
(the moving-axis formula of :mod:`mocap.kinematics` for orientation), and variables that hit a bound
are held there for the rest of the step (one active-set pass).
"""

from __future__ import annotations

import numpy as np

from mocap.rotations import (
    matrix_and_moving_axes,
    matrix_from_axes_angles,
    rotation_angle_between,
    rotation_vector_from_matrix,
    tait_bryan_angles,
    wrap_angle,
)

__all__ = ["project_rotations", "rotation_from_dofs", "unwrap_within_limits"]

_TWO_PI = 2.0 * np.pi
#: radians of rotation error below which a candidate solves a frame exactly (rounding is ~1e-15)
_EXACT = 1e-12


def rotation_from_dofs(axes: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``R(a₁, q₁) R(a₂, q₂) ⋯`` for ``axes (D, 3)`` and ``q (F, D)`` radians -> ``(F, 3, 3)``."""
    return matrix_from_axes_angles(axes, np.asarray(q, float).reshape(-1, np.shape(axes)[0]))


def _shift_into(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Add multiples of 2π to bring angles inside their limits where that is possible."""
    q = q.copy()
    for k in (-1, 1, -2, 2):
        out = (q < lower) | (q > upper)
        cand = q + k * _TWO_PI
        ok = out & (cand >= lower) & (cand <= upper)
        q = np.where(ok, cand, q)
    return q


def _violation(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return (np.maximum(lower - q, 0.0) + np.maximum(q - upper, 0.0)).sum(axis=-1)


def _euler_init(axes: np.ndarray, R: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray] | None:
    """Both Tait-Bryan branches (the one within or nearer the limits first), or None if not orthogonal."""
    if np.abs(axes @ axes.T - np.eye(3)).max() > 1e-6:
        return None
    # the project's one decomposition into angles about ordered axes (both branches; at gimbal lock the
    # first angle is 0 and the refinement below takes over)
    branches = tait_bryan_angles(axes, R)  # the axes broadcast over the frames
    a, b = branches[..., 0, :], branches[..., 1, :]
    a, b = _shift_into(a, lower, upper), _shift_into(b, lower, upper)
    va, vb = _violation(a, lower, upper), _violation(b, lower, upper)
    use_b = vb < va - 1e-12
    return [np.where(use_b[:, None], b, a), np.where(use_b[:, None], a, b)]


def _single_axis(axis: np.ndarray, R: np.ndarray, lower: float, upper: float) -> np.ndarray:
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    tr = np.trace(R, axis1=1, axis2=2)
    q = np.arctan2(v @ axis, tr - np.einsum("a,fab,b->f", axis, R, axis))
    return _clip_angle(q, lower, upper)


def _clip_angle(q: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """Clip an angle whose objective is periodic to the nearer bound (in angular distance)."""
    q = _shift_into(q[:, None], np.array([lower]), np.array([upper]))[:, 0]
    inside = (q >= lower) & (q <= upper)
    if np.all(inside):
        return q

    to_lo, to_hi = np.abs(wrap_angle(q - lower)), np.abs(wrap_angle(q - upper))
    return np.where(inside, q, np.where(to_lo <= to_hi, lower, upper))


def project_rotations(axes: np.ndarray, R_des: np.ndarray, lower: np.ndarray, upper: np.ndarray, *,
                      iterations: int = 12, q_init: np.ndarray | None = None,
                      hint: np.ndarray | None = None) -> np.ndarray:
    """The DOF values ``q (F, D)`` nearest ``R_des (F, 3, 3)`` (module docstring).

    Parameters
    ----------
    axes : (D, 3) unit rotation axes, in application order
    R_des : (F, 3, 3) desired rotation of the joint frame relative to its rest orientation
    lower, upper : (D,) radians; hard bounds (±inf allowed)
    q_init : (F, D), optional start instead of the analytic one
    hint : (F, D), optional; preferred wherever it is as good as the best (e.g. the source joint's own
        angles when both joints have the same DOFs, so that a motion retargeted to its own skeleton
        keeps its Euler branch)
    """
    axes = np.asarray(axes, float).reshape(-1, 3)
    R_des = np.asarray(R_des, float)
    F, D = R_des.shape[0], axes.shape[0]
    lower = np.asarray(lower, float).reshape(D)
    upper = np.asarray(upper, float).reshape(D)
    if D == 0:
        return np.zeros((F, 0))
    if D == 1 and q_init is None and hint is None:
        return _single_axis(axes[0], R_des, float(lower[0]), float(upper[0]))[:, None]
    starts = [] if q_init is None else [np.array(q_init, float)]
    if hint is not None:
        starts.insert(0, np.array(hint, float))
    if q_init is None and D == 3:
        starts.extend(_euler_init(axes, R_des, lower, upper) or [])
    cands: list[np.ndarray] = []
    costs: list[np.ndarray] = []
    best = np.full(F, np.inf)

    def add(q0: np.ndarray) -> None:
        # a start is refined only on the frames it does not solve exactly and no earlier start did:
        # where one is exact, a start that is not only adds a worse candidate (ties need exactness)
        q = np.clip(q0, lower, upper)
        cost = _cost(axes, q, R_des)
        todo = np.flatnonzero((cost > _EXACT) & (best > _EXACT))
        if todo.size:
            q[todo] = _refine(axes, R_des[todo], q[todo], lower, upper, iterations)
            cost[todo] = _cost(axes, q[todo], R_des[todo])
        cands.append(q)
        costs.append(cost)
        np.minimum(best, cost, out=best)

    for q0 in starts:
        add(q0)
    if q_init is None and best.max() > _EXACT:
        rv = rotation_vector_from_matrix(R_des)
        for q0 in (np.linalg.lstsq(axes.T, rv.T, rcond=None)[0].T, np.zeros((F, D))):
            add(q0)
    C, K = np.stack(cands), np.stack(costs)  # (S, F, D), (S, F)
    best_cost = K.min(axis=0)
    choice = _continuous_choice(C, K <= best_cost + 1e-9, preferred=0 if hint is not None else None)
    best_q = C[choice, np.arange(F)]
    # frames a limit keeps from the exact rotation: the bounded problem has local minima, so also
    # start from the corners of the inner half of the box and keep the best
    hard = np.flatnonzero(best_cost > 1e-6)
    if hard.size and q_init is None:
        lo_f = np.where(np.isfinite(lower), lower, -np.pi)
        hi_f = np.where(np.isfinite(upper), upper, np.pi)
        corners = np.array(np.meshgrid(*[[0.25, 0.75]] * D, indexing="ij")).reshape(D, -1).T
        for c in corners:
            q0 = np.broadcast_to(lo_f + c * (hi_f - lo_f), (hard.size, D)).copy()
            q = _refine(axes, R_des[hard], q0, lower, upper, iterations)
            cost = _cost(axes, q, R_des[hard])
            better = cost < best_cost[hard] - 1e-12
            best_q[hard] = np.where(better[:, None], q, best_q[hard])
            best_cost[hard] = np.minimum(cost, best_cost[hard])
    return best_q


def _continuous_choice(C: np.ndarray, ok: np.ndarray, preferred: int | None = None) -> np.ndarray:
    """Index ``(F,)`` of the candidate per frame: among the equally good ones (``ok (S, F)``) the
    smallest rotation at the first frame, then the one nearest the previous frame's choice (two
    Euler branches give the same rotation; switching between them would flip angles by π)."""
    choice = np.argmax(ok, axis=0)
    ties = ok.sum(axis=0) > 1
    if preferred is not None:
        ties &= ~ok[preferred]
        choice = np.where(ok[preferred], preferred, choice)
    if not ties.any():
        return choice
    # only the tied frames need a decision, each against the frame before it (decided by then):
    # the distances between every candidate and every candidate of the frame before, all at once
    far = np.where(ok, 0.0, np.inf).T  # (F, S): candidates not as good as the best never win
    first = np.abs(wrap_angle(C[:, 0])).sum(axis=1) + far[0]
    dist = np.abs(wrap_angle(C[:, None, 1:] - C[None, :, :-1])).sum(axis=-1)  # (S_now, S_before, F-1)
    dist = np.transpose(dist, (2, 0, 1)) + far[1:, :, None]  # (F-1, S_now, S_before)
    # for every frame and every choice at the frame before, the nearest candidate (the first of
    # equals, as argmin); only the walk along the chosen ones is sequential, on plain ints
    nearest = np.argmin(dist, axis=1).tolist()  # (F-1, S_before)
    out = choice.tolist()
    for f in np.flatnonzero(ties).tolist():
        out[f] = int(np.argmin(first)) if f == 0 else nearest[f - 1][out[f - 1]]
    return np.asarray(out, dtype=choice.dtype)


def _cost(axes: np.ndarray, q: np.ndarray, R_des: np.ndarray) -> np.ndarray:
    """Angle ``(F,)`` radians between the rotation of ``q`` and ``R_des``."""
    return rotation_angle_between(rotation_from_dofs(axes, q), R_des)


def _refine(axes: np.ndarray, R_des: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
            iterations: int) -> np.ndarray:
    """Bounded Gauss–Newton steps on the frames that still move (a frame whose error vanished or
    whose step stopped changing it is left where it is)."""
    q = np.array(q, float)
    todo = np.arange(q.shape[0])
    for _ in range(iterations):
        R_cur, J = _with_jacobian(axes, q[todo])
        err = rotation_vector_from_matrix(R_cur @ np.swapaxes(R_des[todo], -1, -2))  # log(R Rdᵀ)
        moving = np.abs(err).max(axis=1) >= 1e-13
        if not moving.any():
            break
        todo, J, err = todo[moving], J[moving], err[moving]
        new = _bounded_step(q[todo], J, err, lower, upper)
        changed = np.abs(new - q[todo]).max(axis=1) > 1e-15
        q[todo] = new
        todo = todo[changed]
        if not todo.size:
            break
    return q


def _with_jacobian(axes: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``R(q) (F, 3, 3)`` and its orientation Jacobian, the moving axes ``(F, 3, D)``."""
    return matrix_and_moving_axes(axes, q)


def _bounded_step(q: np.ndarray, J: np.ndarray, err: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray) -> np.ndarray:
    """One Gauss-Newton step ``min ‖J δ + err‖²`` with the bounds as an active set (one pass)."""
    D = J.shape[2]
    H = np.einsum("fai,faj->fij", J, J) + 1e-9 * np.eye(D)
    g = -np.einsum("fai,fa->fi", J, err)
    delta = np.linalg.solve(H, g[..., None])[..., 0]
    step = np.abs(delta).max(axis=1, keepdims=True)
    delta = delta * np.minimum(1.0, 0.7 / np.maximum(step, 1e-12))
    trial = q + delta
    active = (trial < lower) | (trial > upper) | ((q <= lower) & (g < 0)) | ((q >= upper) & (g > 0))
    if active.any():
        fixed = np.clip(trial, lower, upper)
        free = ~active
        Hf = np.where(free[:, :, None] & free[:, None, :], H, 0.0) + np.where(active, 1.0, 0.0)[:, :, None] * np.eye(D)
        # the held variables move to their bound; the others solve the reduced system
        d_fixed = np.where(active, fixed - q, 0.0)
        rhs = np.where(free, g - np.einsum("fij,fj->fi", H, d_fixed), d_fixed)
        delta = np.linalg.solve(Hf, rhs[..., None])[..., 0]
        trial = np.clip(q + delta, lower, upper)
    return trial


def unwrap_within_limits(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Remove 2π jumps between consecutive frames where the shifted value stays inside the limits.

    q : (F, D) radians; returns a copy.
    """
    q = np.array(q, float)
    lower = np.broadcast_to(np.asarray(lower, float), q.shape[1:])
    upper = np.broadcast_to(np.asarray(upper, float), q.shape[1:])
    # a column without a jump of more than π between its raw frames keeps every value (each frame is
    # compared with the one before, which is then unchanged too); the others are walked in order
    steps = np.round(np.diff(q, axis=0) / _TWO_PI)  # (F - 1, D); empty for one frame
    jumps = np.flatnonzero(np.any(steps != 0, axis=0))
    for d in jumps:
        col, lo, hi = q[:, d].tolist(), float(lower[d]), float(upper[d])
        for f in range(1, len(col)):
            k = round((col[f] - col[f - 1]) / _TWO_PI)
            cand = col[f] - k * _TWO_PI
            if k != 0 and lo <= cand <= hi:
                col[f] = cand
        q[:, d] = col
    return q
