"""IPOPT and sqpmethod back ends of the marker IK: the same objective and bounds as the default
Levenberg–Marquardt solver of :mod:`retarget.ik`, kept as references and options
(``IKOptions(method="ipopt" | "sqp")``)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from mocap.markers import MarkerSet
from retarget.ik import symbolic
from retarget.ik.options import IKOptions
from retarget.ik.status import CONVERGED, FAILED

__all__ = ["NLPKernel"]

#: NLP return statuses that mean the solution is as good as the tolerances allow.
_NLP_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Search_Direction_Becomes_Too_Small")

#: The NLP back ends minimise the objective in cm² rather than m², so IPOPT's tolerances mean something.
_NLP_OBJECTIVE_SCALE = 1e4


class NLPKernel:
    """IPOPT or sqpmethod on the same objective and bounds (reference back ends)."""

    def __init__(self, marker_set: MarkerSet, options: IKOptions):

        sk = marker_set.skeleton
        self.options = options
        obj = symbolic.ik_objective_sx(marker_set)
        q, p = obj["q"], obj["p"]
        nlp = {"x": q, "p": p, "f": obj["f"] * _NLP_OBJECTIVE_SCALE}
        if options.method == "ipopt":
            # IPOPT's own defaults, except silence and hard bounds (no relaxation of lbx/ubx)
            opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.bound_relax_factor": 0.0, "ipopt.max_iter": options.max_iterations * 10}
            opts.update(options.nlp_options)
            self.solver = ca.nlpsol("ik_ipopt", "ipopt", nlp, opts)
        else:
            lam_f = ca.SX.sym("lam_f")
            lam_g = ca.SX.sym("lam_g", 0)
            H = symbolic.gauss_newton_hessian_sx(obj["symbols"])
            hess = ca.Function("hess_lag", [q, p, lam_f, lam_g], [lam_f * _NLP_OBJECTIVE_SCALE * H],
                               ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
            opts = {"qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False,
                                                       "error_on_fail": False},
                    "hess_lag": hess, "print_time": False, "print_header": False, "print_iteration": False,
                    "print_status": False, "tol_du": 1e-6, "tol_pr": 1e-9,
                    "max_iter": options.max_iterations, "error_on_fail": False}
            opts.update(options.nlp_options)
            self.solver = ca.nlpsol("ik_sqp", "sqpmethod", nlp, opts)
        self.lower = np.asarray(sk.lower, dtype=float)
        self.upper = np.asarray(sk.upper, dtype=float)
        # p stacks matrices column-major: a (3, J) CasADi matrix is numpy (J, 3) in C order
        self._geometry = np.concatenate([sk.offsets.ravel(), marker_set.offsets.ravel()])
        self._joint_offsets_T = np.asarray(sk.offsets, dtype=float).T
        self._marker_offsets_T = np.asarray(marker_set.offsets, dtype=float).T
        self._cost = symbolic.ik_cost_function(marker_set)
        self._loss = float(symbolic.loss_code(options.loss))
        self._lam_x: np.ndarray | None = None  # the last multipliers, to warm-start the next frame
        self.q = np.zeros(sk.n_dofs)
        self.distances = np.zeros(marker_set.n_markers)
        self.targets = np.zeros((marker_set.n_markers, 3))
        self.weights = np.zeros(marker_set.n_markers)
        self.q_prev = np.zeros(sk.n_dofs)
        self.damping = np.zeros(1)  # set per frame
        self.mu0 = 0.0  # unused (the LM kernel's initial Marquardt damping)

    def final_distances(self) -> np.ndarray:
        return self.distances

    def run(self) -> tuple[int, int]:
        o = self.options
        p = np.concatenate([self.targets.ravel(), self.weights, self.q_prev,
                            [self.damping[0], self._loss, o.robust_scale],
                            self._geometry])
        args = {"x0": self.q, "p": p, "lbx": self.lower, "ubx": self.upper}
        if self._lam_x is not None:
            args["lam_x0"] = self._lam_x
        try:
            sol = self.solver(**args)
        except RuntimeError:
            return 0, FAILED
        stats = self.solver.stats()
        x = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(x)):
            return int(stats.get("iter_count", 0)), FAILED
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        self.q[:] = np.clip(x, self.lower, self.upper)
        res = self._cost(self.q, self.targets.T, self.weights, self.q_prev, self.damping[0], self._loss,
                         o.robust_scale,
                         self._joint_offsets_T, self._marker_offsets_T)
        self.distances[:] = np.asarray(res[1]).ravel()
        # a step too small to matter is sqpmethod's way of saying it has converged
        ok = bool(stats.get("success", False)) or stats.get("return_status") in _NLP_CONVERGED
        return int(stats.get("iter_count", 0)), CONVERGED if ok else FAILED
