"""Posing by dragging: a bounded damped least-squares solve with pinned effectors, keys and undo.

A drag moves one joint towards a target while other joints stay where they were when the drag began
(pins: e.g. both feet planted). Each mouse event solves, with ``J`` the geometric Jacobian of the
moving-axis formula and ``W`` the point weights, the seed's damped least-squares step

    (JᵀWJ + λ²I) Δθ = JᵀW Δx          Δx clamped to ``max_step`` metres per point (Buss)

in two stages:

    stage 1   the dragged joint and the pins, the pins weighted ``pin_weight`` times the joint
    stage 2   the pins alone, from stage 1's pose, with almost no damping

Stage 1 makes the body follow the hand as far as the pins let it; stage 2 takes out the pull that
stage 1's finite weight leaves on the pins (pins first, then the hand), so planted feet stay within
micrometres even when the target is out of reach. Unlike :func:`retarget.dls.solve_points` a step is
kept only if it lowers the weighted error (otherwise λ grows, as in Levenberg–Marquardt): at an
unreachable target the iteration settles on the closest point it can reach and stays there instead
of chattering against the joint limits. The limits are hard bounds: every iterate is clipped into
``[lo, hi]`` and a DOF on a bound that the step pushes outwards is held (its column dropped).
Each solve starts from the previous one (the mouse moves little between events).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.io import save
from mocap.markers import MarkerSet, MarkerSpec
from mocap.motion import Motion
from mocap.skeleton import Skeleton
from retarget.ik.symbolic import marker_jacobian_function

__all__ = ["DragResult", "JointModel", "PoseEditor", "movable_dofs", "solve_drag"]

#: formats :meth:`PoseEditor.save` writes, by extension
SAVE_FORMATS = (".bvh", ".gltf", ".glb")


class DragResult(NamedTuple):
    """One drag solve.

    q : (D,) the pose, radians / metres, within the limits
    distance : metres from the dragged joint to its target
    pin_error : metres, the largest distance of a pin from its place (0 without pins)
    iterations : accepted and rejected steps of both stages
    positions : (J, 3) metres, the joint origins of ``q``
    """

    q: np.ndarray
    distance: float
    pin_error: float
    iterations: int
    positions: np.ndarray


class JointModel:
    """Joint origins and their Jacobian for one skeleton: ``q (D,)`` → ``x (J, 3)``, ``J (J, 3, D)``.

    The CasADi graph of the seed's matrix stack and moving-axis Jacobian, evaluated on CasADi's
    virtual machine through preallocated buffers (no conversions: about 50 µs for the 24-joint
    ``human`` rig, where the numpy FK of one pose takes 1.5 ms of per-call overhead). Not thread-safe:
    one model per editor.
    """

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        specs = tuple(MarkerSpec(n, n, (0.0, 0.0, 0.0)) for n in skeleton.joint_names)
        f = marker_jacobian_function(MarkerSet(skeleton, specs), jacobian="geometric")
        J, D = skeleton.n_joints, skeleton.n_dofs
        # CasADi matrices are column-major: its (3, J) is numpy's C-ordered (J, 3)
        self._q = np.zeros(D)
        self._joint_offsets = np.ascontiguousarray(skeleton.offsets, dtype=float)
        self._point_offsets = np.zeros((J, 3))
        self._x = np.zeros((J, 3))
        sparsity = f.sparsity_out(1)
        self._values = np.zeros(sparsity.nnz())
        rows, cols = sparsity.get_triplet()
        self._rows, self._cols = np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)
        self._buffer, self._evaluate = f.buffer()
        # the buffers hold pointers into these arrays: they are only ever written in place
        buffer: Any = self._buffer  # casadi's stubs do not know the one-argument memoryview form
        for i, a in enumerate((self._q, self._joint_offsets, self._point_offsets)):
            buffer.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        buffer.set_res(0, memoryview(self._x))  # type: ignore[arg-type]
        buffer.set_res(1, memoryview(self._values))  # type: ignore[arg-type]
        self._f = f

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self._q[:] = q
        self._evaluate()
        J, D = self.skeleton.n_joints, self.skeleton.n_dofs
        jac = np.zeros((3 * J, D))
        jac[self._rows, self._cols] = self._values
        return self._x.copy(), jac.reshape(J, 3, D)


def movable_dofs(skeleton: Skeleton, joints: Sequence[int], *, move_root: bool) -> np.ndarray:
    """(D,) bool: the DOFs on the chains from the root down to ``joints`` (the root's own if ``move_root``).

    Dragging a hand with nothing pinned bends the arm and spine and leaves the body where it is; with
    the feet pinned the root may move too (the body leans and the legs bend to keep the feet).
    """
    chain: set[int] = set()
    for j in joints:
        chain.update(skeleton.chain(int(j)))
    if not move_root:
        chain -= set(skeleton.roots)
    return np.isin(skeleton.dof_joint, sorted(chain))


def _bounded_dls(model: JointModel, q: np.ndarray, points: np.ndarray, goals: np.ndarray, weights: np.ndarray,
                 movable: np.ndarray, *, damping: float, max_step: float | None, max_iterations: int,
                 tolerance: float, reached: float = 1e-7) -> tuple[np.ndarray, np.ndarray, int]:
    """Monotone damped least squares for joint origins ``points (P,)`` to ``goals (P, 3)``.

    Returns the pose, its joint origins ``(J, 3)`` and the number of steps tried.

    Stops when no DOF moves more than ``tolerance``, when every point is within ``reached`` metres
    of its goal, or when no step lowers the error.
    """
    lower, upper = model.skeleton.lower, model.skeleton.upper
    sw = np.sqrt(weights)[:, None]
    x, jac = model(q)

    def error(x: np.ndarray) -> tuple[np.ndarray, float]:
        e = (goals - x[points]) * sw
        return e, float((e * e).sum())

    e, cost = error(x)
    lam = damping
    D = q.size
    steps = 0
    for steps in range(1, max_iterations + 1):  # noqa: B007 - the count is returned after the loop
        Jw = (jac[points] * sw[..., None]).reshape(-1, D) * movable
        ec = e
        if max_step is not None:
            norm = np.linalg.norm(e / sw, axis=-1, keepdims=True)
            ec = e * np.minimum(1.0, max_step / np.maximum(norm, 1e-300))
        g = Jw.T @ e.ravel()
        held = ((q <= lower) & (g < 0)) | ((q >= upper) & (g > 0))
        Jf = Jw * ~held
        A = Jf.T @ Jf
        diag = np.diagonal(A).copy()
        A[np.diag_indices(D)] = diag + lam**2 + (diag == 0.0)  # a DOF that cannot move gets Δθ = 0
        dq = np.linalg.solve(A, Jf.T @ ec.ravel())
        q_new = np.clip(q + dq, lower, upper)
        x_new, jac_new = model(q_new)
        e_new, cost_new = error(x_new)
        if cost_new < cost:
            change = float(np.abs(q_new - q).max())
            q, x, jac, e, cost = q_new, x_new, jac_new, e_new, cost_new
            lam = max(damping, lam * 0.5)
            if change <= tolerance or float(np.abs(e / sw).max()) <= reached:
                break
        else:
            lam *= 4.0  # the linearisation overshot: shorter, more damped steps
            if lam > 1e3:  # no step lowers the error: a stationary point within the bounds
                break
    return q, x, steps


def solve_drag(model: JointModel, q: np.ndarray, joint: int, target: np.ndarray, *,
               pins: Sequence[int] = (), pin_goals: np.ndarray | None = None, damping: float = 0.05,
               max_step: float = 0.05, max_iterations: int = 60, pin_weight: float = 1e4,
               movable: np.ndarray | None = None, tolerance: float = 1e-7) -> DragResult:
    """Move joint ``joint``'s origin towards ``target``, the ``pins`` held at ``pin_goals``.

    Parameters
    ----------
    model : the skeleton's :class:`JointModel`
    q : (D,) starting pose, radians / metres
    target : (3,) metres, world frame
    pins : joint indices whose origins stay at ``pin_goals`` ((P, 3) metres; default: where ``q`` has them)
    damping : λ of the damped least squares, metres; max_step : metres per iteration (target clamping)
    max_iterations : per stage; tolerance : stop when no DOF moves more than this (rad or m)
    movable : (D,) bool, the DOFs that may move (default :func:`movable_dofs` of the joint and pins)

    Returns
    -------
    DragResult
    """
    sk = model.skeleton
    q = sk.clip_to_limits(np.asarray(q, dtype=float))
    target = np.asarray(target, dtype=float).reshape(3)
    pins = [int(p) for p in pins if int(p) != joint]
    x0, _ = model(q)
    goals_p = x0[pins] if pin_goals is None else np.asarray(pin_goals, dtype=float).reshape(len(pins), 3)
    if movable is None:
        movable = movable_dofs(sk, [joint, *pins], move_root=bool(pins))
    points = np.array([joint, *pins], dtype=int)
    goals = np.vstack([target[None], goals_p])
    weights = np.array([1.0] + [pin_weight] * len(pins))
    q, x, steps = _bounded_dls(model, q, points, goals, weights, movable, damping=damping, max_step=max_step,
                               max_iterations=max_iterations, tolerance=tolerance)

    def pin_error(x: np.ndarray) -> float:
        return float(np.linalg.norm(x[pins] - goals_p, axis=-1).max()) if pins else 0.0

    if pin_error(x) > 1e-9:  # stage 2 only when stage 1 left the pins off by more than a nanometre
        q, x, more = _bounded_dls(model, q, points[1:], goals_p, np.ones(len(pins)), movable, damping=1e-5,
                                  max_step=None, max_iterations=20, tolerance=1e-10, reached=1e-10)
        steps += more
    return DragResult(q, float(np.linalg.norm(x[joint] - target)), pin_error(x), steps, x)


class _State(NamedTuple):
    q: np.ndarray            # (F, D) the motion
    working: tuple[int, np.ndarray] | None   # (frame, pose) edited but not keyed
    keys: frozenset[int]


class PoseEditor:
    """The editable copy of one motion: drags, keys at frames, undo, save.

    Holds the motion ``q (F, D)``, a working pose (the frame being posed, not yet keyed), the set of
    keyed frames and an undo stack of earlier states (at most ``undo_depth``).
    """

    def __init__(self, motion: Motion, *, undo_depth: int = 100) -> None:
        self.motion = motion
        self.skeleton = motion.skeleton
        self.model = JointModel(motion.skeleton)
        self._state = _State(np.array(motion.q), None, frozenset())
        self._undo: list[_State] = []
        self._undo_depth = undo_depth
        self._drag: tuple[int, int, list[int], np.ndarray, np.ndarray] | None = None

    # -- reading -------------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """(F, D) the edited motion (a copy)."""
        return self._state.q.copy()

    @property
    def keys(self) -> list[int]:
        return sorted(self._state.keys)

    @property
    def working(self) -> tuple[int, np.ndarray] | None:
        """``(frame, q (D,))`` of the pose being edited and not yet keyed, or None."""
        w = self._state.working
        return None if w is None else (w[0], w[1].copy())

    def pose(self, frame: int) -> np.ndarray:
        """(D,) the pose shown at ``frame``: the working pose if it is that frame's, else the motion's."""
        self.check_frame(frame)
        w = self._state.working
        return w[1].copy() if w is not None and w[0] == frame else self._state.q[frame].copy()

    def check_frame(self, frame: int) -> None:
        """Raise :class:`SpecificationError` unless ``frame`` is one of the motion's."""
        if not 0 <= frame < self._state.q.shape[0]:
            raise SpecificationError(f"frame {frame} is outside 0..{self._state.q.shape[0] - 1}")

    def _push(self, new: _State) -> None:
        self._undo.append(self._state)
        del self._undo[:-self._undo_depth]
        self._state = new

    # -- dragging ------------------------------------------------------------------------------
    def begin_drag(self, frame: int, joint: int, pins: Sequence[int]) -> None:
        """Start a drag of ``joint`` at ``frame``; the pins stay where they are now."""
        self.check_frame(frame)
        if not 0 <= joint < self.skeleton.n_joints:
            raise SpecificationError(f"joint {joint} is outside 0..{self.skeleton.n_joints - 1}")
        pins = sorted({int(p) for p in pins if int(p) != joint})
        if any(not 0 <= p < self.skeleton.n_joints for p in pins):
            raise SpecificationError(f"pins must be joints 0..{self.skeleton.n_joints - 1}, got {pins}")
        x, _ = self.model(self.pose(frame))
        self._push(self._state)  # one undo step per drag, whatever the number of mouse events
        movable = movable_dofs(self.skeleton, [joint, *pins], move_root=bool(pins))
        self._drag = (frame, joint, pins, x[pins].copy(), movable)

    def drag_to(self, target: np.ndarray, *, final: bool = False) -> DragResult:
        """Solve for the current drag's target (world, metres) and make it the working pose."""
        if self._drag is None:
            raise SpecificationError("no drag in progress (send a drag with 'begin' first)")
        frame, joint, pins, goals, movable = self._drag
        result = solve_drag(self.model, self.pose(frame), joint, target, pins=pins, pin_goals=goals,
                            movable=movable, max_iterations=400 if final else 60,
                            tolerance=1e-10 if final else 1e-7)
        self._state = self._state._replace(working=(frame, result.q))
        if final:
            self._drag = None
        return result

    # -- keys, undo, save ------------------------------------------------------------------------
    def set_key(self, frame: int, *, blend: int = 0) -> list[int]:
        """Key ``frame`` with the pose shown there; returns the frames that changed.

        ``blend`` > 0 spreads the change over ``frame ± blend`` with a cosine falloff (clipped to the
        limits), so the edit does not pop; 0 changes that frame alone.
        """
        self.check_frame(frame)
        if blend < 0:
            raise SpecificationError(f"blend must be >= 0 frames, got {blend}")
        q = self._state.q.copy()
        delta = self.pose(frame) - q[frame]
        F = q.shape[0]
        lo, hi = max(0, frame - blend), min(F, frame + blend + 1)
        frames = np.arange(lo, hi)
        w = 0.5 * (1.0 + np.cos(np.pi * (frames - frame) / (blend + 1)))
        q[lo:hi] = self.skeleton.clip_to_limits(q[lo:hi] + w[:, None] * delta)
        q[frame] = self.pose(frame)
        self._push(_State(q, None, self._state.keys | {frame}))
        return [int(f) for f in frames]

    def undo(self) -> bool:
        """Go back one step (a drag or a key); False when there is nothing to undo."""
        if not self._undo:
            return False
        self._state = self._undo.pop()
        self._drag = None
        return True

    def discard_working(self) -> None:
        """Drop the unkeyed pose (the frame changed), as animation tools do; undo brings it back."""
        if self._state.working is not None:
            self._push(self._state._replace(working=None))

    def edited_motion(self) -> Motion:
        meta = dict(self.motion.meta, viewer_keys=self.keys)
        return Motion(self.skeleton, self._state.q, self.motion.rate, meta)

    def save(self, path: Path) -> Path:
        """Write the edited motion (keys included) to ``path`` (``.bvh``, ``.gltf``, ``.glb``), atomically."""
        if path.suffix.lower() not in SAVE_FORMATS:
            raise SpecificationError(f"cannot save {path.name}: use one of {', '.join(SAVE_FORMATS)}")
        save(self.edited_motion(), path)
        return path
