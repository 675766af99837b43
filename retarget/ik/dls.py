"""The textbook IK of the seed: iterate the Jacobian pseudo-inverse or damped least squares.

With ``J`` the geometric Jacobian of the moving-axis formula (:func:`mocap.kinematics.point_jacobian`)
and ``Δx = step · (x_goal − x)`` a step towards the goals, each iteration updates the pose by

    pseudo-inverse:          Δθ = J⁺ Δx
    damped least squares:    (JᵀJ + λ²I) Δθ = JᵀΔx            (the seed's ‖JΔθ − Δx‖² + λ²‖Δθ‖²)

then clamps the pose into the joint limits. A DOF clamped at a limit that the step pushes further
out is taken out of the next solve (its Jacobian column zeroed), the "clamping" of Baerlocher and
Boulic, so the other DOFs make up for it instead of the iteration stalling against the limit.

Everything is vectorised over frames (``q (F, D)``, goals ``(F, P, 3)``): a whole capture iterates at
once, frames drop out as they converge. :func:`solve_points` is the reference the CasADi solver of
:mod:`retarget.ik` is checked against; :func:`drag_point` is the interactive-posing operation (move one
site or marker to a target, the rest of the body following as little as possible).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mocap.kinematics import point_jacobian
from mocap.skeleton import Skeleton

__all__ = ["METHODS", "DLSResult", "dls_step", "drag_point", "solve_points"]

#: ``"dls"`` (damped least squares) or ``"pinv"`` (pseudo-inverse with step length).
METHODS = ("dls", "pinv")


class DLSResult(NamedTuple):
    """Result of :func:`solve_points`.

    q : ndarray (F, D), radians / metres, within the limits
    iterations : ndarray (F,) int
    rms : ndarray (F,) metres, weighted RMS distance of the points from their goals at the end
    converged : ndarray (F,) bool
    """

    q: np.ndarray
    iterations: np.ndarray
    rms: np.ndarray
    converged: np.ndarray


def dls_step(J: np.ndarray, dx: np.ndarray, *, damping: float, method: str = "dls",
             rcond: float = 1e-10) -> np.ndarray:
    """One update ``Δθ`` for a batch: ``J (F, R, D)``, ``dx (F, R)`` → ``(F, D)``.

    ``method="dls"`` solves ``(JᵀJ + λ²I) Δθ = JᵀΔx`` with ``λ = damping`` (metres: the error a unit
    of joint motion must be worth before it is used); ``"pinv"`` applies the Moore–Penrose inverse
    (singular values below ``rcond`` × the largest dropped).
    """
    if method == "pinv":
        return np.einsum("fdr,fr->fd", np.linalg.pinv(J, rcond=rcond), dx)
    if method != "dls":
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    D = J.shape[-1]
    JtJ = np.einsum("frd,fre->fde", J, J)
    diag = JtJ[:, np.arange(D), np.arange(D)]
    # a zero column (a DOF held or not allowed to move) gets a unit pivot: its Δθ is then 0, not NaN
    JtJ[:, np.arange(D), np.arange(D)] = diag + damping**2 + (diag == 0.0)
    return np.linalg.solve(JtJ, np.einsum("frd,fr->fd", J, dx)[..., None])[..., 0]


def solve_points(skeleton: Skeleton, point_joints: np.ndarray, point_offsets: np.ndarray,
                 goals: np.ndarray, q0: np.ndarray, *, weights: np.ndarray | None = None,
                 method: str = "dls", damping: float = 1e-3, step: float = 1.0,
                 dofs: Sequence[int] | None = None, max_iterations: int = 200, tolerance: float = 1e-9,
                 clamp: bool = True, max_step: float | None = None) -> DLSResult:
    """Move attached points to their goals by iterating :func:`dls_step`.

    Parameters
    ----------
    skeleton : Skeleton
    point_joints : (P,) int, the joint each point rides on; point_offsets : (P, 3) metres, joint frame
    goals : (F, P, 3) or (P, 3) metres, world frame; NaN where a point has no goal in a frame
    q0 : (F, D) or (D,) starting poses
    weights : (P,) or (F, P) ≥ 0, per point (default 1)
    method : ``"dls"`` or ``"pinv"``; damping : λ in metres (``"dls"`` only)
    step : the step length Δ in ``Δx = Δ (x_goal − x)``, 0 < step ≤ 1
    max_step : if given, each point's ``Δx`` is shortened to at most this many metres (Buss's target
        clamping): far goals are approached in straight, small steps instead of one wild linearisation
    dofs : indices of the DOFs allowed to move (default all)
    max_iterations : per frame; tolerance : stop when no DOF changes by more than this (rad or m)
    clamp : clamp into the joint limits and hold clamped DOFs that push outwards

    Returns
    -------
    DLSResult
    """
    goals = np.asarray(goals, dtype=float)
    single = goals.ndim == 2
    goals = goals[None] if single else goals
    F, P = goals.shape[:2]
    D = skeleton.n_dofs
    q = np.array(np.broadcast_to(np.asarray(q0, dtype=float), (F, D)), dtype=float)
    if goals.shape[2:] != (3,) or len(point_joints) != P:
        raise ValueError(f"goals must have shape (F, {len(point_joints)}, 3), got {goals.shape}")
    if not 0 < step <= 1:
        raise ValueError(f"step must be in (0, 1], got {step}")
    w = np.ones((F, P)) if weights is None else np.broadcast_to(np.asarray(weights, dtype=float), (F, P)).copy()
    w = np.where(np.isnan(goals[..., 0]), 0.0, w)
    goals = np.nan_to_num(goals)
    sw = np.sqrt(w)  # rows of J and Δx scaled by √w: weighted least squares
    movable = np.zeros(D, dtype=bool)
    movable[list(range(D)) if dofs is None else list(dofs)] = True
    lower, upper = skeleton.lower, skeleton.upper
    if clamp:
        q = np.clip(q, lower, upper)
    iterations = np.zeros(F, dtype=np.int64)
    converged = np.zeros(F, dtype=bool)
    active = np.arange(F)
    for _ in range(max_iterations):
        if active.size == 0:
            break
        x, J = point_jacobian(skeleton, q[active], point_joints, point_offsets)  # (A, P, 3), (A, P, 3, D)
        err = (goals[active] - x) * sw[active][..., None]
        Jw = J * sw[active][..., None, None]
        Jw = Jw.reshape(len(active), 3 * P, D) * movable
        if max_step is not None:
            norm = np.linalg.norm(err, axis=-1, keepdims=True)
            err = err * np.minimum(1.0, max_step / np.maximum(norm, 1e-300))
        dx = step * err.reshape(len(active), 3 * P)
        dq = dls_step(Jw, dx, damping=damping, method=method)
        if clamp:
            # DOFs on a limit that the step pushes further out: drop their columns and solve again
            held = ((q[active] <= lower) & (dq < 0)) | ((q[active] >= upper) & (dq > 0))
            if held.any():
                dq = dls_step(Jw * ~held[:, None, :], dx, damping=damping, method=method)
                dq[held] = 0.0
        q_new = q[active] + dq
        if clamp:
            q_new = np.clip(q_new, lower, upper)
        change = np.abs(q_new - q[active]).max(axis=1)
        q[active] = q_new
        iterations[active] += 1
        done = change <= tolerance
        converged[active[done]] = True
        active = active[~done]
    x, _ = point_jacobian(skeleton, q, point_joints, point_offsets)
    d2 = ((x - goals) ** 2).sum(-1)
    wsum = w.sum(1)
    rms = np.sqrt(np.divide((w * d2).sum(1), wsum, out=np.full(F, np.nan), where=wsum > 0))
    if single:
        return DLSResult(q[0], iterations[0], rms[0], converged[0])
    return DLSResult(q, iterations, rms, converged)


def drag_point(skeleton: Skeleton, q: np.ndarray, joint: int | str, offset: np.ndarray, target: np.ndarray,
               *, dofs: Sequence[int] | None = None, method: str = "dls", damping: float = 0.05,
               step: float = 1.0, max_step: float | None = 0.05, max_iterations: int = 200,
               tolerance: float = 1e-6) -> DLSResult:
    """Interactive posing: move the point ``offset`` (metres, in ``joint``'s frame) towards ``target``.

    Only the DOFs on the chain from the root's first child down to ``joint`` move by default (the root
    stays where it is: dragging a hand bends the arm and spine, it does not slide the body). The
    damping and the clamped step (``max_step`` metres per iteration) keep the pose calm when the target
    is far or out of reach — the chain stretches towards it instead of flailing — which is why DLS,
    not the raw pseudo-inverse, is the default.

    Returns a single-frame :class:`DLSResult` (``q (D,)``, ``rms`` = the remaining distance).
    """
    j = skeleton.joint_index(joint) if isinstance(joint, str) else int(joint)
    if dofs is None:
        chain = set(skeleton.chain(j)) - set(skeleton.roots)
        dofs = [i for i in range(skeleton.n_dofs) if int(skeleton.dof_joint[i]) in chain]
    return solve_points(skeleton, np.array([j]), np.asarray(offset, dtype=float).reshape(1, 3),
                        np.asarray(target, dtype=float).reshape(1, 3), np.asarray(q, dtype=float),
                        method=method, damping=damping, step=step, dofs=dofs, max_step=max_step,
                        max_iterations=max_iterations, tolerance=tolerance)
