"""OpenSim's inverse-kinematics problem, solved frame by frame with compiled CasADi code.

Each frame minimises what OpenSim's ``InverseKinematicsSolver`` (Simbody's ``Assembler``)
minimises, up to a constant factor:

    Σₘ wₘ ‖xₘ(q) − targetₘ‖² / Σₘ wₘ  +  Σₖ wₖ (q_k − value_k)²

over the markers seen in the frame (weights of the marker tasks) and the coordinate tasks; coordinates
that are ``clamped`` stay within their ranges (hard bounds), ``locked`` ones keep their default value,
and a coupled coordinate is exactly its coupler's function of its independent coordinate (OpenSim's
``constraint_weight = Inf``; a finite weight makes the coupler soft in OpenSim, which only matters if
markers pull on the coupled body).

The solver is a box-constrained Levenberg–Marquardt loop in numpy around one compiled function that
returns the weighted residuals and their Jacobian (CasADi's automatic derivatives of the exact
spline pieces), called through ``Function.buffer()`` on arrays bound once. A frame starts from the
previous frame's solution extrapolated at constant velocity (clipped into the bounds); the first from
the model's default pose, as OpenSim's does, after fitting the root joint's coordinates alone to the
root body's markers (a rigid fit: the pelvis where its markers are, whatever the default pose).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from mocap.errors import SpecificationError
from mocap.osim.kinematics import apply_couplers, marker_positions
from mocap.osim.model import OsimModel
from retarget.opensim.compiled import compiled
from retarget.opensim.setup import CoordinateTask
from retarget.opensim.symbolic import full_coordinates_sx, model_sx

__all__ = ["IKResult", "OpenSimIK", "SolverOptions"]

#: Bump when the generated function changes, so cached libraries of the old code are not loaded.
_CODE_VERSION = "osim-ik-step-2"

#: Initial Marquardt damping μ (relative to diag JᵀJ): cautious from a cold start (the first frame,
#: where a Gauss–Newton step from the default pose can fling the pelvis into an equivalent
#: Euler-angle branch), nearly Gauss–Newton from the previous frame's pose.
_COLD_MU, _WARM_MU = 1e-1, 1e-6


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the per-frame solve (lengths in metres, angles in radians).

    max_iterations, first_max_iterations : per frame; the first frame starts far from its answer
    tolerance : stop when an accepted step lowers the cost by less than this fraction of it
    step_tolerance : stop when an accepted step moves no coordinate by more than this
    compile : True (compile, requiring gcc), False (CasADi's virtual machine), None (automatic: a
        cached library when there is one; otherwise compile only for trials of at least
        ``compile_min_frames`` frames, because compiling takes ~10 s per model and the virtual
        machine is only ~2.3× slower — 390 vs 870 frames/s on gait2354 — so it wins below a few
        thousand frames)
    extrapolate : start each frame from the constant-velocity prediction of the last two
    """

    max_iterations: int = 100
    first_max_iterations: int = 2000
    tolerance: float = 1e-9
    step_tolerance: float = 1e-9
    compile: bool | None = None
    compile_min_frames: int = 3000
    extrapolate: bool = True

    def __post_init__(self) -> None:
        if self.max_iterations < 1 or self.first_max_iterations < 1:
            raise SpecificationError("max_iterations must be at least 1")


class IKResult(NamedTuple):
    """A solved trial.

    times : (F,) seconds; q : (F, C) all coordinates in model order (radians, metres)
    coordinate_names : C names; marker_names : the M markers used (weight > 0, in the model and the data)
    errors : (F, M) marker distances (metres), NaN where the marker was not seen
    total_squared_error, rms, max : (F,) OpenSim's marker-error columns (metres², metres)
    iterations : (F,) solver iterations; seconds : time spent in the per-frame solves
    """

    times: np.ndarray
    q: np.ndarray
    coordinate_names: tuple[str, ...]
    marker_names: tuple[str, ...]
    errors: np.ndarray
    total_squared_error: np.ndarray
    rms: np.ndarray
    max: np.ndarray
    iterations: np.ndarray
    seconds: float

    @property
    def frames_per_second(self) -> float:
        return float(len(self.times) / self.seconds) if self.seconds > 0 else float("inf")


class OpenSimIK:
    """OpenSim's IK problem for one model, marker-task weights and coordinate tasks.

    Parameters
    ----------
    model : OsimModel
    marker_weights : marker name -> weight (markers absent from the model are ignored; OpenSim's
        marker tasks). Markers with weight 0 are not used.
    coordinate_tasks : CoordinateTask sequence (tasks on locked or coupled coordinates are ignored)
    frames : how many frames will be solved, if known (for ``SolverOptions.compile=None``)
    """

    def __init__(self, model: OsimModel, marker_weights: Mapping[str, float],
                 coordinate_tasks: Sequence[CoordinateTask] = (), *, options: SolverOptions | None = None,
                 frames: int | None = None, log=None):
        self.model = model
        self.options = options or SolverOptions()
        used = [m for m in model.markers if marker_weights.get(m.name, 0.0) > 0.0]
        if len(used) < 3:
            raise SpecificationError(f"only {len(used)} of the model's markers have a task with a weight > 0")
        self.marker_names = tuple(m.name for m in used)
        self._marker_bodies = tuple(m.body for m in used)
        self.weights = np.array([float(marker_weights[m.name]) for m in used])
        dependent = {cc.dependent for cc in model.couplers}
        self.free = [i for i, c in enumerate(model.coordinates) if not c.locked and c.name not in dependent]
        index = {c.name: i for i, c in enumerate(model.coordinates)}
        unknown = [t.name for t in coordinate_tasks if t.name not in index]
        if unknown:
            raise SpecificationError(f"coordinate tasks name coordinates not in the model: {', '.join(unknown)}")
        position = {i: j for j, i in enumerate(self.free)}
        self.tasks = [t for t in coordinate_tasks if index[t.name] in position and t.weight > 0]
        self.task_columns = np.array([position[index[t.name]] for t in self.tasks], dtype=int)
        coords = [model.coordinates[i] for i in self.free]
        self.lower = np.array([c.range[0] if c.clamped else -np.inf for c in coords])
        self.upper = np.array([c.range[1] if c.clamped else np.inf for c in coords])
        self.fixed = np.array([c.default for c in model.coordinates])
        used_model = dataclasses.replace(model, markers=tuple(used))
        worth = frames is None or frames >= self.options.compile_min_frames
        self._function, self.compiled = compiled(lambda: self._build(used_model), self._key(used_model),
                                                 "osim_ik_step", compile=self.options.compile,
                                                 build_library=worth, log=log)
        self._bind()

    def _key(self, model: OsimModel) -> str:
        """Everything the generated code depends on, as text (see :func:`retarget.opensim.compiled.compiled`)."""

        def fn(f) -> list:
            return [f.breaks.tolist(), f.origins.tolist(), f.coefs.tolist()]

        desc = {
            "code": _CODE_VERSION,
            "coordinates": list(model.coordinate_names),
            "joints": [[j.parent, j.child, j.parent_T_frame.tolist(), j.child_T_frame.tolist(),
                        [[a.coordinate, a.axis.tolist(), a.is_rotation, fn(a.function)] for a in j.axes]]
                       for j in model.joints],
            "couplers": [[c.dependent, c.independent, c.scale, fn(c.function)] for c in model.couplers],
            "markers": [[m.body, m.location.tolist()] for m in model.markers],
            "free": list(self.free),
            "tasks": self.task_columns.tolist(),
        }
        return json.dumps(desc, sort_keys=True)

    def _build(self, model: OsimModel) -> ca.Function:
        """``osim_ik_step``: the cost at ``x`` and the box-constrained Levenberg–Marquardt trial point.

        The Gauss–Newton system ``(JᵀJ + μ·diag(JᵀJ)) dx = −Jᵀr`` is solved inside the compiled code
        (CasADi's LDLᵀ) over the coordinates not held at a bound by the gradient (the active set);
        the trial point is clipped into the bounds. One call per iteration, no numpy linear algebra.
        """
        D, C, M, K = len(self.free), len(model.coordinates), len(model.markers), len(self.tasks)
        x = ca.SX.sym("x", D)
        fixed = ca.SX.sym("fixed", C)
        targets = ca.SX.sym("targets", 3, M)
        sw = ca.SX.sym("sw", M)  # √(wₘ / Σw), 0 for a marker not seen
        cref = ca.SX.sym("cref", K)
        csw = ca.SX.sym("csw", K)  # √wₖ
        q = full_coordinates_sx(model, self.free, x, fixed)
        e = (model_sx(model, q).markers - targets) @ ca.diag(sw)
        parts = [ca.reshape(e, 3 * M, 1)]
        if K:
            parts.append(csw * (ca.vertcat(*[x[int(j)] for j in self.task_columns]) - cref))
        r = ca.vertcat(*parts)
        J = ca.jacobian(r, x)
        residual = ca.Function("osim_ik_residual", [x, fixed, targets, sw, cref, csw], [r, J])

        X = ca.MX.sym("x", D)
        ins = [X, ca.MX.sym("fixed", C), ca.MX.sym("targets", 3, M), ca.MX.sym("sw", M), ca.MX.sym("cref", K),
               ca.MX.sym("csw", K)]
        mu, lo, hi = ca.MX.sym("mu"), ca.MX.sym("lo", D), ca.MX.sym("hi", D)
        rr, JJ = residual(*ins)
        g = JJ.T @ rr
        H = JJ.T @ JJ
        free = 1 - ((X <= lo) * (g > 0) + (X >= hi) * (g < 0))  # 0 where the gradient pushes onto a bound
        Fm = ca.diag(free)
        A = Fm @ (H + mu * ca.diag(ca.diag(H) + 1e-9)) @ Fm + ca.diag(1 - free)
        dx = ca.solve(A, -free * g, "ldl")
        x_trial = ca.fmin(ca.fmax(X + dx, lo), hi)
        cost = ca.dot(rr, rr)
        d = x_trial - X
        Jd = JJ @ d
        predicted = -(2 * ca.dot(rr, Jd) + ca.dot(Jd, Jd))  # the Gauss–Newton model's decrease of the cost
        return ca.Function("osim_ik_step", [*ins, mu, lo, hi], [cost, x_trial, predicted],
                           ["x", "fixed", "targets", "sw", "cref", "csw", "mu", "lo", "hi"],
                           ["cost", "x_trial", "predicted"])

    def _bind(self) -> None:
        D, M, K = len(self.free), len(self.marker_names), len(self.tasks)
        self.targets = np.zeros((M, 3))  # C order (M, 3) is CasADi's column-major (3, M)
        self.sw = np.zeros(M)
        self.cref = np.zeros(K)
        self.csw = np.sqrt(np.array([t.weight for t in self.tasks], dtype=float))
        self.mu = np.zeros(1)
        self._buffers = []  # keep the buffers (which hold raw pointers into the arrays) alive
        self._slots = []
        for _ in range(2):  # two points take turns: the current one and the trial
            slot = (np.zeros(D), np.zeros(1), np.zeros(D), np.zeros(1))  # x, cost(x), trial from x, its predicted decrease
            buf, ev = self._function.buffer()
            for i, arr in enumerate([slot[0], self.fixed, self.targets, self.sw, self.cref, self.csw, self.mu,
                                     self.lower, self.upper]):
                buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg]  # CasADi's stub wants a byte size
            buf.set_res(0, memoryview(slot[1]))  # type: ignore[call-arg, arg-type]
            buf.set_res(1, memoryview(slot[2]))  # type: ignore[call-arg, arg-type]
            buf.set_res(2, memoryview(slot[3]))  # type: ignore[call-arg, arg-type]
            self._buffers.append(buf)
            self._slots.append((slot, ev))

    def _solve_frame(self, x0: np.ndarray, max_iterations: int, mu0: float = _WARM_MU) -> tuple[np.ndarray, int]:
        """Box-constrained Levenberg–Marquardt from ``x0``; returns ``(x, iterations)``."""
        o = self.options
        (cur, cur_ev), (nxt, nxt_ev) = self._slots
        np.clip(x0, self.lower, self.upper, out=cur[0])
        self.mu[0] = mu0
        cur_ev()
        it = 1
        while it < max_iterations:
            if 0.0 <= cur[3][0] <= o.tolerance * cur[1][0]:
                break  # the model predicts no worthwhile decrease: converged without evaluating the trial
            nxt[0][:] = cur[2]
            nxt_ev()  # the cost at the trial point, and the trial point from there
            it += 1
            decrease = cur[1][0] - nxt[1][0]
            if decrease > 0:
                moved = float(np.max(np.abs(nxt[0] - cur[0])))
                (cur, cur_ev), (nxt, nxt_ev) = (nxt, nxt_ev), (cur, cur_ev)
                self.mu[0] = max(self.mu[0] / 3.0, 1e-12)
                if decrease <= o.tolerance * cur[1][0] or moved <= o.step_tolerance:
                    break
            else:
                self.mu[0] *= 4.0
                if self.mu[0] > 1e8 or float(np.max(np.abs(cur[2] - cur[0]), initial=0.0)) <= o.step_tolerance:
                    break
                cur_ev()  # the same point, a shorter step
                it += 1
        self._slots = [(cur, cur_ev), (nxt, nxt_ev)]
        return cur[0].copy(), it

    def solve(self, names: Sequence[str], positions: np.ndarray, times: np.ndarray,
              coordinate_values: Mapping[str, np.ndarray] | None = None) -> IKResult:
        """Solve every frame.

        Parameters
        ----------
        names : N marker names of the data
        positions : (F, N, 3) metres in the model's ground frame, NaN where missing
        times : (F,) seconds
        coordinate_values : name -> (F,) values for coordinate tasks with ``value_type="from_file"``
        """
        positions = np.asarray(positions, dtype=float)
        F = positions.shape[0]
        if positions.ndim != 3 or positions.shape[1:] != (len(names), 3):
            raise SpecificationError(f"positions must have shape (F, {len(names)}, 3), got {positions.shape}")
        column = {n: i for i, n in enumerate(names)}
        present = [n for n in self.marker_names if n in column]
        if len(present) < 3:
            raise SpecificationError(f"only {len(present)} of the IK markers are in the data; IK markers: "
                                     f"{', '.join(self.marker_names)}")
        M = len(self.marker_names)
        data = np.full((F, M, 3), np.nan)
        for j, n in enumerate(self.marker_names):
            if n in column:
                data[:, j] = positions[:, column[n]]
        refs = self._task_values(F, coordinate_values)
        X = np.zeros((F, len(self.free)))
        iterations = np.zeros(F, dtype=int)
        x = self.fixed[self.free].copy()
        t0 = time.perf_counter()
        for k in range(F):
            seen = ~np.isnan(data[k]).any(axis=1)
            w = np.where(seen, self.weights, 0.0)
            total = w.sum()
            self.sw[:] = np.sqrt(w / total) if total > 0 else 0.0
            self.targets[:] = np.where(seen[:, None], data[k], 0.0)
            self.cref[:] = refs[k]
            start = x
            if k == 0:
                start, iterations[k] = self._root_first(x, seen)
            elif k >= 2 and self.options.extrapolate:
                start = 2.0 * X[k - 1] - X[k - 2]
            if k == 0:
                x, it = self._solve_frame(start, self.options.first_max_iterations, _COLD_MU)
            else:
                x, it = self._solve_frame(start, self.options.max_iterations)
            iterations[k] += it
            X[k] = x
        seconds = time.perf_counter() - t0
        return self._result(np.asarray(times, dtype=float), X, data, iterations, seconds)

    def _root_first(self, x: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, int]:
        """The first frame's start: the default pose with the root joint's coordinates fitted to the
        root body's markers alone (the rest held by bounds pinned at their values), so that the full
        solve starts with the body where the markers are. Skipped with fewer than 3 root markers."""
        root = self.model.joints[0]
        on_root = np.array([m == root.child for m in self._marker_bodies]) & seen
        columns = [j for j, i in enumerate(self.free) if self.model.coordinates[i].joint == root.name]
        if on_root.sum() < 3 or not columns:
            return x, 0
        sw, lower, upper = self.sw.copy(), self.lower.copy(), self.upper.copy()
        pinned = np.ones(x.size, dtype=bool)
        pinned[columns] = False
        self.sw[~on_root] = 0.0
        self.sw[on_root] = np.sqrt(1.0 / on_root.sum())
        self.lower[pinned] = self.upper[pinned] = np.clip(x[pinned], lower[pinned], upper[pinned])
        try:
            start, it = self._solve_frame(x, self.options.first_max_iterations, _COLD_MU)
        finally:
            self.sw[:], self.lower[:], self.upper[:] = sw, lower, upper
        return start, it

    def _task_values(self, F: int, coordinate_values: Mapping[str, np.ndarray] | None) -> np.ndarray:
        refs = np.zeros((F, len(self.tasks)))
        for k, t in enumerate(self.tasks):
            if t.value_type == "default_value":
                refs[:, k] = self.model.coordinates[self.model.coordinate_index(t.name)].default
            elif t.value_type == "manual_value":
                refs[:, k] = t.value
            else:
                if coordinate_values is None or t.name not in coordinate_values:
                    raise SpecificationError(f"coordinate task {t.name!r} takes its values from the coordinate "
                                             "file, but none were given")
                refs[:, k] = np.asarray(coordinate_values[t.name], dtype=float).reshape(F)
        return refs

    def full_q(self, X: np.ndarray) -> np.ndarray:
        """All coordinates ``(F, C)`` from the free ones ``(F, D)``: fixed values, then couplers."""
        Q = np.tile(self.fixed, (X.shape[0], 1))
        Q[:, self.free] = X
        return apply_couplers(self.model, Q)

    def _result(self, times, X, data, iterations, seconds) -> IKResult:
        Q = self.full_q(X)
        used = dataclasses.replace(self.model, markers=tuple(m for m in self.model.markers
                                                             if m.name in set(self.marker_names)))
        order = [used.marker_names.index(n) for n in self.marker_names]
        predicted = marker_positions(used, Q)[:, order]
        errors = np.linalg.norm(predicted - data, axis=-1)  # NaN where not seen
        with np.errstate(invalid="ignore"):
            total = np.nansum(errors ** 2, axis=1)
            n = np.sum(~np.isnan(errors), axis=1)
            rms = np.sqrt(total / np.maximum(n, 1))
            worst = np.nanmax(np.where(np.isnan(errors), -np.inf, errors), axis=1)
        return IKResult(times, Q, self.model.coordinate_names, self.marker_names, errors, total, rms, worst,
                        iterations, seconds)
