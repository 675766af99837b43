"""The compiled Levenberg–Marquardt kernel of the marker IK: the ``ik_step`` and ``ik_cost`` CasADi
functions (built once per skeleton and marker-set structure, compiled with gcc and cached), called
through ``Function.buffer()`` on numpy arrays bound once, and the bounded LM loop around them."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocap.markers import MarkerSet
from retarget.ik import codegen, symbolic
from retarget.ik.options import IKOptions
from retarget.ik.status import CONVERGED, MAX_ITERATIONS, STALLED

__all__ = ["LMKernel", "Slot", "lm_functions", "lm_minimise"]


_FUNCTION_CACHE: dict[tuple, codegen.CompiledFunctions] = {}


def lm_functions(marker_set: MarkerSet, options: IKOptions, log) -> codegen.CompiledFunctions:
    key = codegen.structure_key(marker_set, "lm")
    cache_key = (key, options.compile, options.cache_dir)
    if cache_key not in _FUNCTION_CACHE:
        def build() -> list:
            return [symbolic.ik_step_function(marker_set), symbolic.ik_cost_function(marker_set)]

        directory = None if options.cache_dir is None else Path(options.cache_dir)
        _FUNCTION_CACHE[cache_key] = codegen.compile_functions(build, key, names=["ik_step", "ik_cost"],
                                                                compile=options.compile, directory=directory,
                                                                log=log)
    return _FUNCTION_CACHE[cache_key]


def _unbound() -> None:
    raise RuntimeError("ik_step is not bound to this slot yet")


class Slot:
    """One point of the LM iteration: its pose ``q`` and what ``ik_step`` computed there."""

    def __init__(self, D: int):
        self.q = np.zeros(D)
        self.cost = np.zeros(1)
        self.q_trial = np.zeros(D)
        self.predicted = np.zeros(1)
        self.gradient_norm = np.zeros(1)
        self.decrement = np.zeros(1)
        self.step_norm = np.zeros(1)
        self.step: Callable[[], object] = _unbound  # the bound evaluation of ik_step at self.q


class LMKernel:
    """The per-frame Levenberg–Marquardt loop over buffer-bound compiled functions.

    All arrays are allocated once and bound to the CasADi buffers; a frame only copies its targets,
    weights and previous pose in. Two slots take turns: ``ik_step`` is evaluated at the trial point
    straight away, which gives both its cost (accept or reject) and, when it is accepted — nearly
    always, from a warm start — the next step, so an iteration is one call of compiled code.
    """

    def __init__(self, marker_set: MarkerSet, options: IKOptions, log=None):
        sk = marker_set.skeleton
        D, M = sk.n_dofs, marker_set.n_markers
        cf = lm_functions(marker_set, options, log)
        self.compiled = cf
        self.options = options
        self.targets = np.zeros((M, 3))  # C order (M, 3) == CasADi (3, M)
        self.weights = np.zeros(M)
        self.q_prev = np.zeros(D)
        self.damping = np.zeros(1)  # set per frame
        self.loss = np.array([float(symbolic.loss_code(options.loss))])
        self.scale = np.array([options.robust_scale])
        self.mu = np.array([1e-3])
        self.mu0 = 1e-3  # initial Marquardt damping; larger for a cold start
        self.lower = np.ascontiguousarray(sk.lower, dtype=float)
        self.upper = np.ascontiguousarray(sk.upper, dtype=float)
        self.joint_offsets = np.ascontiguousarray(sk.offsets, dtype=float)
        self.marker_offsets = np.ascontiguousarray(marker_set.offsets, dtype=float)
        self.q = np.zeros(D)  # the start on entry, the solution on exit
        self.c_cost = np.zeros(1)
        self.distances = np.zeros(M)
        step, cost = cf.functions["ik_step"], cf.functions["ik_cost"]
        self._buffers: list[Any] = []  # keep the buffers (which hold raw pointers into the arrays) alive

        def bind(fn, args, results):
            buf, ev = fn.buffer()
            for i, arr in enumerate(args):
                buf.set_arg(i, memoryview(arr))
            for i, arr in enumerate(results):
                buf.set_res(i, memoryview(arr))
            self._buffers.append(buf)
            return ev

        common = [self.targets, self.weights, self.q_prev, self.damping, self.loss, self.scale]
        geometry = [self.joint_offsets, self.marker_offsets]
        self._slots = (Slot(D), Slot(D))
        for slot in self._slots:
            slot.step = bind(step, [slot.q, *common, self.mu, self.lower, self.upper, *geometry],
                             [slot.cost, slot.q_trial, slot.predicted, slot.gradient_norm, slot.decrement,
                              slot.step_norm])
        self._cost_here = bind(cost, [self.q, *common, *geometry], [self.c_cost, self.distances])

    def final_distances(self) -> np.ndarray:
        """Marker distances ``(M,)`` at ``self.q`` (metres)."""
        self._cost_here()
        return self.distances

    def run(self) -> tuple[int, int]:
        """Minimise from ``self.q`` (the start) in place; returns ``(iterations, status)``."""
        o = self.options
        cur, nxt = self._slots
        cur.q[:] = self.q
        done, it, status = lm_minimise(cur, nxt, self.mu, self.mu0, rel=o.rel_tolerance,
                                       floor=o.abs_tolerance * float(self.weights.sum()),
                                       step_tol=o.step_tolerance, max_it=o.max_iterations)
        self.q[:] = done.q
        return it, status


def lm_minimise(cur: Slot, nxt: Slot, mu: np.ndarray, mu0: float, *, rel: float, floor: float,
                step_tol: float, max_it: int) -> tuple[Slot, int, int]:
    """The bounded Levenberg–Marquardt loop over two slots whose ``step`` evaluates a compiled
    ``*_step`` function (cost, clipped trial point, predicted decrease, projected gradient, decrement,
    step size) at the slot's ``q``; ``mu`` is the bound one-element damping array.

    Starts from ``cur.q``; stops when the model predicts a decrease below ``max(rel · cost, floor)``,
    an accepted step moves no variable by more than ``step_tol``, μ runs away (stalled) or after
    ``max_it`` evaluations. Returns ``(slot holding the solution, iterations, status)``.
    """
    mu[0] = mu0
    nu = 2.0
    status = MAX_ITERATIONS
    cur.step()
    it = 1
    while True:
        f = cur.cost[0]
        enough = max(rel * f, floor)
        if cur.gradient_norm[0] <= 1e-15 or 0.5 * cur.decrement[0] <= enough:
            status = CONVERGED
            break
        if it >= max_it:
            break
        predicted = cur.predicted[0]
        if predicted > 0.0:
            nxt.q[:] = cur.q_trial
            nxt.step()  # the cost at the trial point, and the step from there
            it += 1
            decrease = f - nxt.cost[0]
        else:  # the clip into the bounds spoilt the step: shorten it
            decrease = -1.0
        if decrease >= 0.0:
            cur, nxt = nxt, cur  # (nxt now holds the step just taken)
            if nxt.step_norm[0] <= step_tol or decrease <= enough:
                status = CONVERGED
                break
            # Nielsen's update: shrink μ when the model predicted the decrease well, grow it when not
            rho = decrease / predicted
            mu[0] = max(mu[0] * max(1 / 3, 1 - (2 * rho - 1) ** 3), 1e-9)
            nu = 2.0
        else:
            mu[0] *= nu
            nu *= 2.0
            if mu[0] > 1e10:
                status = STALLED
                break
            if it >= max_it:
                break
            cur.step()  # the same point, a shorter step
            it += 1
    return cur, it, status
