"""Per-frame inverse kinematics that moves a few points (feet, hands, a tool) and little else.

:class:`PointIK` builds one CasADi problem per (skeleton, points, free DOFs) and solves it frame after
frame with new parameters — no rebuilding. With ``q`` the free DOFs and ``Δ = q − q_ref`` the
correction of the pose it starts from::

    minimise   Σᵢ w_refᵢ Δᵢ²  +  w_smooth ‖Δ − Δ_prev‖²  +  Σₚ Σₐ w_targetₚₐ (xₚₐ(q) − targetₚₐ)²
    subject to z_lowerₚ ≤ xₚ(q)_z ≤ z_upperₚ      (the floor: 0 ≤ z for every sole point)
               lower ≤ q ≤ upper                   (the joint limits, hard)

Penalising the *change* of the correction (not of the pose) smooths the corrections without lagging
the motion, and leaves a pose that already meets every target untouched. A target's weight is given
per point or per point and axis (``a`` in x, y, z), so that a contact can be held firmly in its place
on the floor while its height is only a preference. DOFs that do not move any point are not
variables; they stay at ``q_ref``.

``point_positions`` is a named :class:`casadi.Function` (``q`` -> ``x``) of the points' world positions,
built by the same symbolic FK as the marker IK (:mod:`retarget.ik.symbolic`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np
import numpy.typing as npt

from mocap.errors import SpecificationError
from mocap.skeleton import Skeleton
from retarget.ik.point_lm import PointKernel
from retarget.ik.status import CONVERGED
from retarget.ik.symbolic import forward_kinematics_sx

__all__ = [
    "METHODS",
    "IKFrameResult",
    "PointIK",
    "correction_weights",
    "smoothing_weight",
    "solve_frames",
    "symbolic_point_positions",
]


#: ``"lm"``: the compiled, warm-started Levenberg–Marquardt (:mod:`retarget.ik.point_lm`), IPOPT for a
#: frame it leaves below the floor; ``"ipopt"``: IPOPT on every frame (the reference).
METHODS = ("lm", "ipopt")

#: Solves with a corrected active set of floor points before a frame is handed to IPOPT.
_ACTIVE_SET_ROUNDS = 8


class IKFrameResult(NamedTuple):
    """q (D,) full pose; success; iterations; solved (False when the start already met everything)."""

    q: np.ndarray
    success: bool
    iterations: int
    solved: bool


def symbolic_point_positions(skeleton: Skeleton, q: ca.SX, point_joints: np.ndarray,
                             point_offsets: np.ndarray) -> ca.SX:
    """World positions ``(P, 3)`` of points on joints, symbolic in ``q (D, 1)``, by the project's one
    symbolic FK (:func:`retarget.ik.symbolic.forward_kinematics_sx`); CasADi keeps only the joints the
    points hang from when the expression becomes a function."""
    fk = forward_kinematics_sx(skeleton, q)
    rows = [(ca.mtimes(fk.rotations[int(j)], ca.SX(np.asarray(o, float).reshape(3, 1))) + fk.origins[int(j)]).T
            for j, o in zip(point_joints, point_offsets)]
    return ca.vertcat(*rows)


class PointIK:
    """The problem of the module docstring for ``skeleton`` and the points ``(joints, offsets)``.

    Parameters
    ----------
    skeleton : Skeleton
    point_joints : (P,) int
    point_offsets : (P, 3) metres in the joints' frames
    w_ref : (D,) weight of each DOF's correction (rad⁻² or m⁻²); DOFs that move no point are dropped
    w_smooth : weight of the change of the correction between frames
    """

    def __init__(self, skeleton: Skeleton, point_joints: npt.ArrayLike, point_offsets: npt.ArrayLike, *,
                 w_ref: np.ndarray, w_smooth: float = 2.0, max_iter: int = 100, solver_options: dict | None = None,
                 method: str = "lm", floor_tolerance: float = 1e-7):
        if method not in METHODS:
            raise SpecificationError(f"unknown point IK method {method!r}; methods: {', '.join(METHODS)}")
        self.skeleton = skeleton
        pj = np.asarray(point_joints, int).reshape(-1)
        po = np.asarray(point_offsets, float).reshape(-1, 3)
        P, D = pj.size, skeleton.n_dofs
        moves = skeleton.ancestors[pj][:, skeleton.dof_joint].any(axis=0)  # (D,) DOF moves a point
        self.free = np.flatnonzero(moves)
        self.n_points = P
        self.method = method
        self.floor_tolerance = floor_tolerance
        self.fallbacks = 0  # frames the LM path handed to IPOPT
        self._geometry = (pj, po, np.asarray(w_ref, float).reshape(D), float(w_smooth), max_iter,
                          dict(solver_options or {}))
        self.lower = np.asarray(skeleton.lower)[self.free]
        self.upper = np.asarray(skeleton.upper)[self.free]
        self._ipopt: ca.Function | None = None
        self.kernel: PointKernel | None = None
        # the points held at the floor (or at z_upper) when the last frame was solved: the next
        # frame's first guess of its active set
        self._held_low = np.zeros(P, bool)
        self._held_high = np.zeros(P, bool)
        self._shift = np.zeros(P)
        if method == "lm":
            self.kernel = PointKernel(skeleton, pj, po, self.free, w_ref=self._geometry[2][self.free],
                                      w_smooth=float(w_smooth), max_iterations=max_iter)
        else:
            self._build_ipopt()

    def _build_ipopt(self) -> ca.Function:
        """The IPOPT ``nlpsol`` of the problem (the reference; also the LM path's fallback), built once."""
        if self._ipopt is not None:
            return self._ipopt
        pj, po, w_ref, w_smooth, max_iter, solver_options = self._geometry
        sk, P, D, n = self.skeleton, self.n_points, self.skeleton.n_dofs, self.free.size
        q = ca.SX.sym("q", n)
        q_ref = ca.SX.sym("q_ref", D)
        delta_prev = ca.SX.sym("delta_prev", n)
        targets = ca.SX.sym("targets", P * 3)
        w_target = ca.SX.sym("w_target", P * 3)
        full = [q_ref[i] for i in range(D)]
        for k, i in enumerate(self.free):
            full[int(i)] = q[k]
        x = symbolic_point_positions(sk, ca.vertcat(*full), pj, po)  # (P, 3)
        self.point_positions = ca.Function("point_positions", [q, q_ref], [x], ["q", "q_ref"], ["x"])
        w = w_ref[self.free]
        delta = q - q_ref[self.free.tolist()]
        err = x - ca.reshape(targets, 3, P).T
        f = ca.sum1(ca.SX(w) * delta ** 2) + w_smooth * ca.sumsqr(delta - delta_prev) \
            + ca.sum1(ca.sum2(ca.reshape(w_target, 3, P).T * err ** 2))
        p = ca.vertcat(q_ref, delta_prev, targets, w_target)
        self._p_sizes = (D, n, 3 * P, 3 * P)
        opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                "ipopt.max_iter": max_iter,
                "ipopt.tol": 1e-9, "ipopt.acceptable_tol": 1e-6, "error_on_fail": False,
                # a warm start close to the answer: start the barrier small and let it adapt
                "ipopt.mu_strategy": "adaptive", "ipopt.mu_init": 1e-4, "ipopt.warm_start_init_point": "yes"}
        opts.update(solver_options)
        self._ipopt = ca.nlpsol("point_ik", "ipopt", {"x": q, "p": p, "f": f, "g": x[:, 2]}, opts)
        return self._ipopt

    def positions(self, q_full: np.ndarray) -> np.ndarray:
        """World positions ``(P, 3)`` of the points for one full pose ``q (D,)``."""
        if self.kernel is not None:
            k = self.kernel
            k.q_ref[:] = q_full
            k.q[:] = q_full[self.free]
            return k.evaluate().copy()
        return np.asarray(self.point_positions(q_full[self.free], q_full)).reshape(self.n_points, 3)

    def solve(self, q_ref: np.ndarray, *, targets: np.ndarray, w_target: np.ndarray, z_lower: np.ndarray,
              z_upper: np.ndarray, delta_prev: np.ndarray | None = None, x0: np.ndarray | None = None,
              tol: float = 1e-7) -> IKFrameResult:
        """One frame. ``targets (P, 3)``, ``w_target (P,)`` or per axis ``(P, 3)``, ``z_lower``/``z_upper
        (P,)`` (±inf allowed); ``delta_prev (n_free,)`` the previous frame's correction; ``x0`` a start
        for the free DOFs."""
        q_ref = np.asarray(q_ref, float)
        n = self.free.size
        dp = np.zeros(n) if delta_prev is None else np.asarray(delta_prev, float)
        targets = np.asarray(targets, float).reshape(self.n_points, 3)
        w_target = _axis_weights(w_target, self.n_points)
        # ndarray methods, not np.all: this runs for every frame, and numpy's wrappers cost more than the
        # test. The correction carried over first: where there is one it must fade, so the frame is
        # solved whatever the points do, and their positions need not be evaluated
        meets = bool((np.abs(dp) < 1e-12).all())
        if meets:
            x_ref = self.positions(q_ref)
            z = x_ref[:, 2]
            meets = bool((z >= z_lower - tol).all() and (z <= z_upper + tol).all()
                         and ((w_target * (x_ref - targets) ** 2).sum(axis=1) < 1e-12).all())
        if meets:
            return IKFrameResult(q_ref.copy(), True, 0, False)
        # minimum/maximum rather than np.clip: its wrapper costs more than the clip on these sizes
        start = np.minimum(np.maximum(q_ref[self.free] + dp if x0 is None else x0, self.lower), self.upper)
        if self.kernel is not None:
            r = self._solve_lm(q_ref, start, dp, targets, w_target, z_lower, z_upper)
            if r is not None:
                return r
            self.fallbacks += 1
        return self._solve_ipopt(q_ref, start, dp, targets, w_target, z_lower, z_upper)

    def _solve_lm(self, q_ref, start, dp, targets, w_target, z_lower, z_upper) -> IKFrameResult | None:
        """The compiled LM with the band ``z_lower ≤ z ≤ z_upper`` as an active set (:mod:`retarget.ik.point_lm`).

        A held point's quadratic pulls it toward its bound plus a shift; after each solve the shift
        grows by what the point still misses (the augmented-Lagrangian update, so the bound is met to
        ``floor_tolerance`` with a moderate, well-conditioned weight), a held point whose quadratic
        pulls it *into* the band is let go, and a free point outside the band joins. The set and the
        shifts start from the previous frame's. When ``_ACTIVE_SET_ROUNDS`` solves do not settle, the
        last one that met the band is the answer; None when none did (the caller then asks IPOPT)."""
        k = self.kernel
        assert k is not None
        k.q_ref[:] = q_ref
        k.q[:] = start
        k.delta_prev[:] = dp
        k.targets[:] = targets
        k.w_target[:] = w_target
        tol = self.floor_tolerance
        low, high, shift = self._held_low, self._held_high, self._shift
        z = k.evaluate()[:, 2]  # at the start (k.q); read before the next evaluation overwrites it
        low |= z < z_lower
        high |= z > z_upper
        low &= np.isfinite(z_lower)
        high &= np.isfinite(z_upper) & ~low
        bound = np.where(low, z_lower, np.where(high, z_upper, 0.0))
        lo_tol, hi_tol = z_lower - tol, z_upper + tol
        iterations = 0
        q_inside = None
        for _ in range(_ACTIVE_SET_ROUNDS):
            held = low | high
            any_held = bool(held.any())
            shift[~held] = 0.0
            k.active[:] = held
            k.z_bound[:] = bound + shift
            # (a stalled iteration — μ ran away because no step lowers the cost in floating point — is
            # judged like the others: by the band below)
            it, status = k.run()
            iterations += it
            z = k.evaluate()[:, 2]
            inside = bool((z >= lo_tol).all() and (z <= hi_tol).all())
            if inside:
                q_inside = k.q.copy()
                if not any_held:  # nothing on a bound and nothing crossed one: the set is settled
                    break
            holds = (k.z_bound - z) * np.where(high, -1.0, 1.0) > 0  # its quadratic pushes it into the band
            new_low = (low & holds) | (z < lo_tol)
            new_high = (high & holds) | (z > hi_tol)
            miss = np.where(new_low | new_high, np.abs(z - bound), 0.0)
            if not ((new_low ^ low) | (new_high ^ high)).any() and miss.max() <= tol:
                break
            shift += np.where(low & new_low, bound - z, 0.0) + np.where(high & new_high, bound - z, 0.0)
            low[:], high[:] = new_low, new_high
            bound = np.where(low, z_lower, np.where(high, z_upper, 0.0))
        if not inside:
            if q_inside is None:
                return None
            # the set cycled (a contact bearing almost nothing flips in and out): the last solve that
            # met the band
            k.q[:] = q_inside
        q = q_ref.copy()
        q[self.free] = k.q
        return IKFrameResult(q, status == CONVERGED, iterations, True)

    def positions_of_free(self, q_free: np.ndarray) -> np.ndarray:
        """World positions ``(P, 3)`` with the free DOFs at ``q_free`` and the others at the kernel's
        ``q_ref`` (the LM path only)."""
        k = self.kernel
        assert k is not None
        k.q[:] = q_free
        x = k.evaluate().copy()
        return x

    def _solve_ipopt(self, q_ref, start, dp, targets, w_target, z_lower, z_upper) -> IKFrameResult:
        solver = self._build_ipopt()
        p = np.concatenate([q_ref, dp, targets.reshape(-1), w_target.reshape(-1)])
        sol = solver(x0=start, p=p, lbx=self.lower, ubx=self.upper, lbg=z_lower, ubg=z_upper)
        stats = solver.stats()
        q = q_ref.copy()
        q[self.free] = np.clip(np.asarray(sol["x"]).reshape(-1), self.lower, self.upper)
        # IPOPT may stop on a tiny search direction at a solution it cannot improve: accept it when
        # the floor constraints hold
        g = np.asarray(sol["g"]).reshape(-1)
        feasible = bool(np.all(g >= z_lower - 1e-6) and np.all(g <= z_upper + 1e-6))
        ok = bool(stats.get("success", False)) or (
            stats.get("return_status") in ("Search_Direction_Becomes_Too_Small", "Solved_To_Acceptable_Level")
            and feasible)
        return IKFrameResult(q, ok, int(stats.get("iter_count", 0)), True)


def _axis_weights(w: np.ndarray, n_points: int) -> np.ndarray:
    """``(P, 3)`` weights from ``(P,)`` (the same on every axis) or ``(P, 3)``."""
    w = np.asarray(w, float)
    if w.size == n_points:
        return np.repeat(w.reshape(n_points, 1), 3, axis=1)
    return w.reshape(n_points, 3)


def correction_weights(skeleton: Skeleton, size: float) -> np.ndarray:
    """``w_ref (D,)`` for :class:`PointIK`: 1 per rad² for joints, 10 for the root's rotations, and
    ``100 / size²`` per m² for translations (a correction of 10 % of ``size`` costs like 1 rad)."""
    w = np.ones(skeleton.n_dofs)
    root_joints = skeleton.dof_joint == skeleton.roots[0]
    w[root_joints & skeleton.dof_is_rotation] = 10.0
    w[~skeleton.dof_is_rotation] = 100.0 / max(size, 1e-3) ** 2
    return w


def smoothing_weight(rate: float, time_constant: float) -> float:
    """``w_smooth`` that makes an unheld correction fade as ``exp(-t / time_constant)``: with nothing
    else acting, the correction is multiplied by ``w / (1 + w) = exp(-1 / (rate · time_constant))``
    each frame."""
    r = float(np.exp(-1.0 / max(rate * time_constant, 1e-9)))
    return r / max(1.0 - r, 1e-9)


def solve_frames(ik: PointIK, q_ref: np.ndarray, *, targets: np.ndarray, w_target: np.ndarray,
                 z_lower: np.ndarray, z_upper: np.ndarray) -> tuple[np.ndarray, dict]:
    """Solve every frame in order, each correction smoothed toward the previous frame's.

    q_ref : (F, D); targets : (F, P, 3); w_target : (F, P) or per axis (F, P, 3); z_lower, z_upper :
    (F, P). Returns ``q (F, D)`` and ``{"frames_solved", "failures", "mean_iterations"}``.
    """
    out = np.array(q_ref, float)
    delta = np.zeros(ik.free.size)
    solved = failures = iters = 0
    for f in range(out.shape[0]):
        r = ik.solve(q_ref[f], targets=targets[f], w_target=w_target[f], z_lower=z_lower[f],
                     z_upper=z_upper[f], delta_prev=delta)
        out[f] = r.q
        delta = r.q[ik.free] - q_ref[f, ik.free]
        solved += r.solved
        failures += r.solved and not r.success
        iters += r.iterations
    return out, {"frames_solved": solved, "failures": failures, "mean_iterations": iters / max(solved, 1)}
