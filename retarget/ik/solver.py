"""Marker-based inverse kinematics: joint angles ``q (F, D)`` from marker trajectories ``(F, M, 3)``.

Each frame solves

    minimise   Σₘ wₘ ρ(‖xₘ(q) − targetₘ‖) + λ ‖q − q_prev‖²
    subject to lower ≤ q ≤ upper                    (hard bounds: the skeleton's joint limits)

where ``xₘ(q)`` is the forward kinematics of marker m (:mod:`retarget.ik.symbolic`), ``wₘ`` the marker
set's weight times 0/1 for missing samples (and any per-frame weights the caller passes), ``ρ`` squared
distance or a robust loss (Huber, Cauchy; iteratively reweighted) and ``λ`` a damping towards the
neighbouring frame's pose, which keeps DOFs that no marker determines (hidden markers) where they were
and steadies the weakly determined ones. The problem is built once per skeleton structure and marker
set and reused for every frame with new parameters. A frame starts from its neighbour's pose
(extrapolated at constant velocity); the first frame — and the first after a long gap of the root
segment's markers — from a rigid (Kabsch) fit of the root segment (:mod:`retarget.ik.initial_pose`).

By default the capture is solved twice, forward in time (damped towards the previous frame) and
backward (towards the next), and the two are averaged: each pass lags the motion in its own direction,
the average does not (see ``IKOptions.passes``). For the compiled solver the backward pass runs in a
second thread (CasADi releases the GIL while compiled code runs).

Methods (``IKOptions.method``):

``"lm"`` (default)
    A box-constrained Levenberg–Marquardt loop in Python around two CasADi functions compiled with
    gcc: ``ik_step`` (FK, Jacobian, Gauss–Newton/IRLS normal equations, active set, sparse LDLᵀ solve
    and clip into the bounds — one call per iteration) and ``ik_cost`` (to accept or reject the step;
    Nielsen's update of μ). They are called through ``Function.buffer()`` on numpy arrays bound once,
    because converting arguments on every call costs more than the maths. Without a compiler the same
    functions run on CasADi's virtual machine, about 6× slower.
``"ipopt"``
    The same objective and bounds handed to IPOPT (exact Hessian by CasADi), warm-started from the
    previous frame: the reference.
``"sqp"``
    CasADi's ``sqpmethod`` with a Gauss–Newton Hessian (``hess_lag``) and the ``qrqp`` QP solver.

``bench/ik.py`` measures them; the table is in ``docs/ik.md``. A :class:`MarkerIK`
holds solver state: use one per thread.
"""

from __future__ import annotations

import math
import time

import numpy as np

from mocap.errors import SpecificationError
from mocap.frame_guess import upright_problem
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.markers import MarkerSet, Trajectories
from mocap.motion import Motion
from retarget import metrics
from retarget.ik.initial_pose import rigid_fit, root_dofs_from_transform
from retarget.ik.lm_kernel import LMKernel
from retarget.ik.matching import match_marker_names
from retarget.ik.nlp import NLPKernel
from retarget.ik.options import IKOptions
from retarget.ik.result import FrameSolution, IKResult
from retarget.ik.status import (
    STATUS_NAMES,
    TOO_FEW_MARKERS,
)

__all__ = ["MarkerIK"]

#: On frames started from the rigid fit there is no previous pose to stay near; the damping is kept
#: (scaled down by this factor) only so that DOFs no marker determines stay put.
_INIT_DAMPING_FACTOR = 1e-3

#: Initial Marquardt damping μ (relative to diag H): cautious from a cold start, nearly Gauss–Newton
#: from the previous frame's pose.
_COLD_MU, _WARM_MU = 1e-1, 1e-5

#: Noise assumed for the automatic damping of a single frame (solve_frame), metres.
_SINGLE_FRAME_NOISE = 1e-3

#: Frames over which the damping ramps up at both ends of a two-pass fit.
_EDGE_FRAMES = 10.0

#: Largest difference (rad or m) between the forward and the backward pass that is averaged.
_PASS_AGREEMENT = 0.2



class MarkerIK:
    """Marker-based IK for one marker set (on its skeleton); build once, solve many captures.

    >>> from mocap import load_rig
    >>> rig = load_rig("human")
    >>> ik = MarkerIK(rig.markers)                                # doctest: +SKIP
    >>> result = ik.solve(trajectories)                           # doctest: +SKIP
    >>> result.q.shape, result.residuals.shape, result.report()["marker_rms_mm"][:3]  # doctest: +SKIP

    Parameters
    ----------
    marker_set : MarkerSet (its ``skeleton`` is the one fitted; weights come from it)
    options : IKOptions
    log : callable taking a message, told about a one-off compilation (e.g. ``print``)
    """

    def __init__(self, marker_set: MarkerSet, *, options: IKOptions | None = None, log=None):
        self.marker_set = marker_set
        self.skeleton = marker_set.skeleton
        self.options = options or IKOptions()
        if marker_set.n_markers < 3:
            raise SpecificationError(f"a marker set needs at least 3 markers for IK, got {marker_set.n_markers}")
        t0 = time.perf_counter()
        if self.options.method == "lm":
            self._kernel: LMKernel | NLPKernel = LMKernel(marker_set, self.options, log)
            cf = self._kernel.compiled
            self.solver_info = {"method": "lm", "compiled": cf.compiled,
                                "library": None if cf.library is None else str(cf.library),
                                "compile_seconds": round(cf.seconds, 3), "note": cf.note}
        else:
            self._kernel = NLPKernel(marker_set, self.options)
            self.solver_info = {"method": self.options.method, "compiled": False, "library": None,
                                "compile_seconds": 0.0, "note": ""}
        self.solver_info.update(loss=self.options.loss, robust_scale=self.options.robust_scale,
                                build_seconds=round(time.perf_counter() - t0, 3))
        self._backward_kernel = None  # made on the first two-pass solve
        root = self.skeleton.roots[0]
        self._root = root
        self._root_markers = np.flatnonzero(marker_set.joints == root)

    # -- initial poses -------------------------------------------------------------------------------
    def initial_pose(self, targets: np.ndarray, weights: np.ndarray, template: np.ndarray | None = None
                     ) -> np.ndarray | None:
        """The template pose (zero pose if None) with its root DOFs set by a rigid fit.

        Fits the root segment's markers when at least 3 of them are present, otherwise all present
        markers as posed by the template. ``targets (M, 3)`` metres, ``weights (M,)``; returns
        ``q (D,)``, or None when fewer than 3 markers are usable.
        """
        sk, ms = self.skeleton, self.marker_set
        q_t = sk.zero_pose()[0] if template is None else np.array(template, dtype=float)
        present = weights > 0
        idx = self._root_markers[present[self._root_markers]]
        if idx.size < 3:
            idx = np.flatnonzero(present)
        if idx.size < 3:
            return None
        T = forward_kinematics(sk, q_t[None])  # (1, J, 4, 4)
        x = attached_point_positions(T, ms.joints[idx], ms.offsets[idx])[0]  # (P, 3) world, template pose
        world_T_root = T[0, self._root]
        root_T_world = np.linalg.inv(world_T_root)
        model = x @ root_T_world[:3, :3].T + root_T_world[:3, 3]  # (P, 3) in the root frame
        R, t, _ = rigid_fit(model, targets[idx], weights[idx])
        fitted = np.eye(4)
        fitted[:3, :3], fitted[:3, 3] = R, t
        return root_dofs_from_transform(sk, fitted, q_t, root=self._root)

    # -- solving ---------------------------------------------------------------------------------------
    def solve_frame(self, targets: np.ndarray, *, q_start: np.ndarray | None = None,
                    q_prev: np.ndarray | None = None, weights: np.ndarray | None = None) -> FrameSolution:
        """Solve one frame. ``targets (M, 3)`` metres in marker-set order, NaN where missing;
        ``q_start`` defaults to the rigid-fit initial pose, ``q_prev`` (the damping's anchor) to ``q_start``."""
        ms = self.marker_set
        tg = np.asarray(targets, dtype=float)
        if tg.shape != (ms.n_markers, 3):
            raise ValueError(f"targets must have shape ({ms.n_markers}, 3), got {tg.shape}")
        present = ~np.isnan(tg).any(axis=1)
        w = ms.weights * present * (1.0 if weights is None else np.asarray(weights, dtype=float))
        tg = np.where(present[:, None], tg, 0.0)
        if np.count_nonzero(w > 0) < self.options.min_markers:
            q = self.skeleton.zero_pose()[0] if q_start is None else np.asarray(q_start, float)
            return FrameSolution(q.copy(), np.full(ms.n_markers, np.nan), 0, STATUS_NAMES[TOO_FEW_MARKERS])
        if q_start is None:
            q_start = self.initial_pose(tg, w)
            assert q_start is not None  # min_markers >= 3 usable markers: a rigid fit exists
        k = self._kernel
        k.q[:] = np.clip(q_start, self.skeleton.lower, self.skeleton.upper)
        k.q_prev[:] = k.q if q_prev is None else q_prev
        o = self.options
        lam = o.damping if o.damping is not None else float(np.clip(o.damping_gain * _SINGLE_FRAME_NOISE**2,
                                                                    o.min_damping, o.max_damping))
        k.damping[0] = lam * (_INIT_DAMPING_FACTOR if q_prev is None else 1.0)
        k.mu0 = _COLD_MU if q_prev is None else _WARM_MU
        k.targets[:] = tg
        k.weights[:] = w
        it, st = k.run()
        d = np.where(w > 0, k.final_distances(), np.nan)
        return FrameSolution(k.q.copy(), d, it, STATUS_NAMES[st])

    def _new_kernel(self):
        if self.options.method == "lm":
            return LMKernel(self.marker_set, self.options)
        return NLPKernel(self.marker_set, self.options)

    def _pass(self, k, frames: np.ndarray, targets: np.ndarray, W: np.ndarray, usable: np.ndarray,
              root_ok: np.ndarray, edge: np.ndarray, lam: float, q_init: np.ndarray | None, bar=None) -> tuple:
        """One pass over ``frames`` (in that order): each frame damped towards the one solved before it.

        Returns ``(q (F, D), iterations (F,), status (F,), reinitialised (F,))`` indexed by frame.
        """
        o, sk = self.options, self.skeleton
        F, D = targets.shape[0], sk.n_dofs
        q_out = np.empty((F, D))
        iterations = np.zeros(F, dtype=np.int64)
        status = np.zeros(F, dtype=np.int8)
        reinit = np.zeros(F, dtype=bool)
        lower, upper = sk.lower, sk.upper
        zero = sk.zero_pose()[0]
        prev: np.ndarray | None = None
        prev2: np.ndarray | None = None  # the frame solved before prev, when there was one
        gap = 0  # consecutive frames without the root markers (or not solved)
        for n, f in enumerate(frames):
            if bar is not None and n % 50 == 0 and n:
                bar.update(50)
            if usable[f] < o.min_markers:
                q_out[f] = zero if prev is None else prev
                status[f] = TOO_FEW_MARKERS
                prev2 = None
                gap += 1
                continue
            if prev is None or (gap >= o.reinit_gap and root_ok[f]):
                start = q_init if (prev is None and q_init is not None) else self.initial_pose(
                    targets[f], W[f], template=prev)
                reinit[f] = True
                k.q[:] = np.clip(zero if start is None else start, lower, upper)
                k.q_prev[:] = k.q
                k.damping[0] = lam * _INIT_DAMPING_FACTOR
                k.mu0 = _COLD_MU
                prev2 = None
            else:
                k.q_prev[:] = prev
                if prev2 is not None:  # start from the constant-velocity prediction (damping stays on prev)
                    np.clip(2 * prev - prev2, lower, upper, out=k.q)
                else:
                    k.q[:] = prev
                k.damping[0] = lam * edge[f]
                k.mu0 = _WARM_MU
            gap = 0 if root_ok[f] else gap + 1
            k.targets[:] = targets[f]
            k.weights[:] = W[f]
            it, st = k.run()
            iterations[f] = it
            status[f] = st
            q_out[f] = k.q
            prev2 = None if reinit[f] else prev
            prev = q_out[f]
        return q_out, iterations, status, reinit

    def solve(self, trajectories: Trajectories, *, weights: np.ndarray | None = None,
              q_init: np.ndarray | None = None, progress: bool = False, source: str | None = None) -> IKResult:
        """Fit every frame of ``trajectories``.

        Parameters
        ----------
        trajectories : Trajectories, metres, Z up; names matched by :func:`match_marker_names`
        weights : ndarray (F, M) ≥ 0 in marker-set order, multiplied into the marker set's weights
        q_init : ndarray (D,), start of the first frame instead of the rigid fit of the root
        progress : show a tqdm progress bar
        source : a name (file) for error messages
        """
        ms, sk, o = self.marker_set, self.skeleton, self.options
        if trajectories.n_frames == 0:
            raise SpecificationError(f"{source or 'the capture'}: no frames to fit")
        match = match_marker_names(trajectories.names, ms.names, source=source)
        problem = upright_problem(trajectories.positions, trajectories.names, read_up=trajectories.source_up)
        if problem is not None:  # a fit on a figure lying on its side is garbage that looks converged
            raise SpecificationError(f"{source or 'the capture'}: {problem}")
        F, M = trajectories.n_frames, ms.n_markers
        pos = np.full((F, M, 3), np.nan)
        have = match.indices >= 0
        pos[:, have] = trajectories.positions[:, match.indices[have]]
        present = ~np.isnan(pos[..., 0])
        W = np.broadcast_to(ms.weights, (F, M)) * present
        if weights is not None:
            wx = np.asarray(weights, dtype=float)
            if wx.shape != (F, M):
                raise SpecificationError(f"weights must have shape ({F}, {M}), got {wx.shape}")
            if np.any(~(wx >= 0)):
                raise SpecificationError("weights must be finite and >= 0")
            W = W * wx
        W = np.ascontiguousarray(W)
        targets = np.ascontiguousarray(np.where(present[..., None], pos, 0.0))
        usable = np.count_nonzero(W > 0, axis=1)
        root_ok = np.count_nonzero(W[:, self._root_markers] > 0, axis=1) >= 3
        if self._root_markers.size < 3:
            root_ok = usable >= 3
        noise = metrics.marker_noise_sigma(pos)
        if o.damping is not None:
            lam = o.damping
        else:
            sigma = 0.0 if not math.isfinite(noise) else noise
            lam = float(np.clip(o.damping_gain * sigma**2, o.min_damping, o.max_damping))
        # With two passes the lags cancel except near the ends, where one pass has only just started;
        # the damping ramps up over the first and last frames so that neither end is left lagging.
        if o.passes == 2:
            ends = np.minimum(np.arange(F), np.arange(F)[::-1]) + 1
            edge = np.minimum(1.0, ends / _EDGE_FRAMES) ** 2
        else:
            edge = np.ones(F)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=F, unit="frame", desc="fit", leave=False, mininterval=0.25)
        frames = np.arange(F)
        t0 = time.perf_counter()
        try:
            if o.passes == 1:
                q_out, iterations, status, reinit = self._pass(self._kernel, frames, targets, W, usable, root_ok,
                                                               edge, lam, q_init, bar)
            else:
                q_out, iterations, status, reinit = self._two_passes(frames, targets, W, usable, root_ok, edge,
                                                                     lam, q_init, bar)
        finally:
            if bar is not None:
                bar.update(F - bar.n)
                bar.close()
        # Frames that could not be solved carry the previous frame's final pose (leading ones the first
        # solved pose); with two passes that is the averaged pose, not either pass's own carry.
        unsolved = status == TOO_FEW_MARKERS
        if unsolved.any() and not unsolved.all():
            first = int(np.argmax(~unsolved))
            q_out[:first] = q_out[first]
            for f in np.flatnonzero(unsolved):
                if f > first:
                    q_out[f] = q_out[f - 1]
        seconds = time.perf_counter() - t0
        # Residuals from the returned poses with the numpy FK: the report does not repeat the solver's claim.
        model = ms.positions(q_out)  # (F, M, 3)
        residuals = np.linalg.norm(model - pos, axis=-1)
        residuals[:, ms.weights == 0] = np.nan  # a marker the user switched off is not judged either
        motion = Motion(sk, q_out, trajectories.rate, {"source": source or "", "ik_method": o.method})
        info = dict(self.solver_info, damping=lam, damping_automatic=o.damping is None,
                    noise_estimate_mm=round(noise * 1e3, 4) if math.isfinite(noise) else None)
        return IKResult(motion, residuals, iterations, np.array(STATUS_NAMES, dtype=object)[status].astype(str),
                        reinit, ms.names, match, o, seconds, info)

    def _two_passes(self, frames, targets, W, usable, root_ok, edge, lam, q_init, bar) -> tuple:
        """Forward and backward passes (the backward one in a second thread for the compiled LM: CasADi
        releases the GIL while a compiled function runs) and their average.

        Where the passes disagree by more than :data:`_PASS_AGREEMENT` on some DOF (they started in
        different basins) the frame keeps the pass whose markers fit better instead of the average.
        """
        o = self.options
        results: dict = {}
        if self._backward_kernel is None:
            self._backward_kernel = self._new_kernel()

        def backward() -> None:
            try:
                results["b"] = self._pass(self._backward_kernel, frames[::-1], targets, W, usable, root_ok,
                                          edge, lam, None)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                results["error"] = exc

        if o.method == "lm":
            import threading

            worker = threading.Thread(target=backward, name="ik-backward", daemon=True)
            worker.start()
            fwd = self._pass(self._kernel, frames, targets, W, usable, root_ok, edge, lam, q_init, bar)
            worker.join()
        else:  # IPOPT and its linear solver are not known to be thread-safe: one after the other
            fwd = self._pass(self._kernel, frames, targets, W, usable, root_ok, edge, lam, q_init, bar)
            backward()
        if "error" in results:
            raise results["error"]
        qf, itf, stf, rif = fwd
        qb, itb, stb, _ = results["b"]
        # a DOF with more than a turn of range (a root's yaw) may sit a whole turn apart in the two passes
        sk = self.skeleton
        for i in np.flatnonzero(sk.dof_is_rotation & (sk.upper - sk.lower > 2 * np.pi)):
            turns = np.round(np.median(qf[:, i] - qb[:, i]) / (2 * np.pi))
            if turns:
                qb[:, i] += 2 * np.pi * turns
        q = 0.5 * (qf + qb)
        differ = np.abs(qf - qb).max(axis=1) > _PASS_AGREEMENT
        if differ.any():
            ms = self.marker_set
            cost = []
            for qq in (qf[differ], qb[differ]):
                d2 = ((ms.positions(qq) - targets[differ]) ** 2).sum(-1)
                cost.append((W[differ] * d2).sum(1))
            q[differ] = np.where((cost[0] <= cost[1])[:, None], qf[differ], qb[differ])
        np.clip(q, self.skeleton.lower, self.skeleton.upper, out=q)
        return q, itf + itb, np.maximum(stf, stb), rif
