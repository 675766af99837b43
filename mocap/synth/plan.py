"""From a motion plan to joint angles: pose curves by DOF name, foot targets, pelvis height, leg IK.

A procedural motion is a :data:`Plan`: a closed-form function of time that writes the curves it
animates directly (pelvis, spine, arms, toes) into a :class:`Poser`, says where each planted foot
must be (a :class:`~mocap.synth.leg_ik.FootTarget`), which stretches a leg is free (a swing, a flight)
and how high it would like the pelvis to be. :func:`realize` lowers the pelvis where a leg could not
reach, solves the planted legs by IK, finds the exact instants where each free stretch begins and
ends (the plan can be asked about any time, not just the frames), bridges the free legs in joint
space C¹ between the solved poses there, lifts them off the floor where needed, and returns the
:class:`GeneratedMotion`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.skeleton import Skeleton
from mocap.synth.curves import hermite
from mocap.synth.foot import Foot
from mocap.synth.leg_ik import (
    REACH_FRACTION,
    FootTarget,
    ankle_transforms,
    hips_parent_transform,
    pelvis_height_limit,
    smooth_below,
    solve_feet,
)
from mocap.synth.subject import Subject

__all__ = [
    "CONTACT_SITES",
    "BridgeEnd",
    "GeneratedMotion",
    "Plan",
    "PlanFrames",
    "Poser",
    "bridge",
    "keyed_hermite",
    "peak_shape",
    "realize",
    "stretch_shape",
]

#: Sites whose contacts :attr:`GeneratedMotion.site_contacts` reports, in its column order.
CONTACT_SITES = ("heel_sole_l", "ball_sole_l", "toe_tip_l", "heel_sole_r", "ball_sole_r", "toe_tip_r")


class GeneratedMotion(NamedTuple):
    """A procedural motion of a subject.

    q : (F, D) radians / metres, inside the joint limits
    contacts : (F, 2) bool, left and right foot planted flat (heel and ball sole sites on the floor
        and not moving)
    site_contacts : (F, 6) bool, per :data:`CONTACT_SITES`: the site is on the floor and not moving
        (the heel during the heel rocker, the toe tip during push-off, all three when flat)
    foot_residual : (F, 2) metres, how far the IK is from each foot's target (NaN where free)
    """

    q: np.ndarray
    contacts: np.ndarray
    site_contacts: np.ndarray
    foot_residual: np.ndarray


class PlanFrames(NamedTuple):
    """What a motion plan wants at some times (``n`` of them).

    q : (n, D) every DOF but the legs' hip/knee/ankle and the pelvis height (toes included)
    pelvis_z : (n,) metres, the wished world height of the pelvis origin (lowered where a leg cannot reach)
    targets : one :class:`~mocap.synth.leg_ik.FootTarget` per foot
    contacts : (n, 2) bool; site_contacts : (n, 6) bool (see :class:`GeneratedMotion`)
    swing_keys : per foot, key poses inside each bridged stretch: ``(σ (K,), values (K, 6)[, relative (K,)])``
        with σ in (0, 1) and values in radians for the leg DOFs (hip ×3, knee, ankle ×2, in the
        skeleton's order), NaN where a DOF has no key, and optionally which keys are offsets from the
        pose at the start of the stretch — the anatomy of a swing (the knee is most flexed early, the
        hip late) — or None for plain Hermite bridges
    rest_at_keys : the bridged legs pause at their keys (range-of-motion poses) instead of passing through
    land_at_rest : the legs arrive at the end of a bridged stretch with zero joint velocity: a landing is
        an impact (the foot falls with the body and stops on contact), not a smooth touch-down
    """

    q: np.ndarray
    pelvis_z: np.ndarray
    targets: tuple[FootTarget, ...]
    contacts: np.ndarray
    site_contacts: np.ndarray
    swing_keys: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None
    rest_at_keys: bool = False
    land_at_rest: bool = False


#: A motion plan: closed-form in time, so that it can be asked about any instant. A plan may also have
#: an attribute ``free_mask(t) -> (n, feet) bool`` (the position-only frames), a cheap way for
#: :func:`realize` to find the instants where free stretches begin and end.
Plan = Callable[[np.ndarray], PlanFrames]


class Poser:
    """Columns of ``q (F, D)`` by DOF name; ``{}`` in a name stands for the side (``"hip_{}_flex"``)."""

    def __init__(self, skeleton: Skeleton, frames: int):
        self.skeleton = skeleton
        self.q = skeleton.zero_pose(frames)
        self._index = {n: i for i, n in enumerate(skeleton.dof_names)}

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise SpecificationError(
                f"skeleton {self.skeleton.name!r} has no DOF {name!r}, which the synthetic motions need") from None

    def set(self, name: str, value) -> None:
        self.q[:, self.index(name)] = value

    def add(self, name: str, value) -> None:
        self.q[:, self.index(name)] += value

    def get(self, name: str) -> np.ndarray:
        return self.q[:, self.index(name)]

    def both(self, pattern: str, left, right=None) -> None:
        """Set ``pattern`` on both sides; ``right`` defaults to ``left`` (the rig mirrors its axes)."""
        self.set(pattern.format("l"), left)
        self.set(pattern.format("r"), left if right is None else right)

    def clip(self) -> None:
        self.q = self.skeleton.clip_to_limits(self.q)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop), …]`` of the runs of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def stretch_shape(sigma: np.ndarray) -> np.ndarray:
    """``16 σ² (1 − σ)²``: 0 with zero slope at both ends of a stretch, 1 in its middle."""
    sigma = np.clip(sigma, 0.0, 1.0)
    return 16.0 * sigma * sigma * (1.0 - sigma) ** 2


def peak_shape(sigma: np.ndarray, peak: float) -> np.ndarray:
    """``σ^a (1 − σ)^b`` scaled to 1 at ``σ = peak``, with ``a, b ≥ 2`` (zero slope, finite curvature at the ends)."""
    peak = float(np.clip(peak, 0.2, 0.8))
    a, b = (2.0, 2.0 * (1.0 - peak) / peak) if peak <= 0.5 else (2.0 * peak / (1.0 - peak), 2.0)
    sigma = np.clip(sigma, 0.0, 1.0)
    return (sigma / peak) ** a * ((1.0 - sigma) / (1.0 - peak)) ** b


class BridgeEnd(NamedTuple):
    """One end of a bridged stretch: the instant (s) it starts or stops, the values and rates (per s) there."""

    time: float
    value: np.ndarray
    rate: np.ndarray


Ends = dict[tuple[int, int], tuple[BridgeEnd | None, BridgeEnd | None]]


def keyed_hermite(sigma: np.ndarray, v0, m0, v1, m1, key_sigma: np.ndarray, key_values: np.ndarray, *,
                  rest_at_keys: bool = False) -> np.ndarray:
    """A C¹ piecewise cubic on ``σ ∈ [0, 1]`` from ``(v0, m0)`` to ``(v1, m1)`` through interior keys.

    ``v*, m* (C,)`` are end values and slopes (per unit σ); ``key_sigma (K,)`` increasing in (0, 1),
    ``key_values (K, C)`` with NaN where a column has no key. Slopes at the keys are Catmull–Rom
    (the chord between the neighbouring knots), or zero with ``rest_at_keys`` (the curve then stays
    between neighbouring keys: a range-of-motion pose held at its extremes). Returns ``(n, C)``.
    """
    sigma = np.asarray(sigma, dtype=float)
    C = len(v0)
    out = np.empty((sigma.size, C))
    for c in range(C):
        has = np.isfinite(key_values[:, c]) if key_values.size else np.zeros(0, dtype=bool)
        xs = np.concatenate([[0.0], key_sigma[has], [1.0]])
        ys = np.concatenate([[v0[c]], key_values[has, c], [v1[c]]])
        ms = np.empty_like(xs)
        ms[0], ms[-1] = m0[c], m1[c]
        ms[1:-1] = 0.0 if rest_at_keys else (ys[2:] - ys[:-2]) / (xs[2:] - xs[:-2])
        k = np.clip(np.searchsorted(xs, sigma, side="right") - 1, 0, len(xs) - 2)
        h = xs[k + 1] - xs[k]
        u = (sigma - xs[k]) / h
        out[:, c] = hermite(u, ys[k], ms[k] * h, ys[k + 1], ms[k + 1] * h)
    return out


def bridge(q: np.ndarray, times: np.ndarray, cols: np.ndarray, ends: Ends, keys=None, bias=None, *,
           rest_at_keys: bool = False) -> np.ndarray:
    """Fill ``q[:, cols]`` over each run ``(a, b)`` with a C¹ curve in time between its ends.

    ``ends[(a, b)]`` gives the state where the stretch begins and where it ends (the solved pose at the
    exact toe-off and heel-strike instants, with its joint velocities), so the joint curves are C¹
    with the solved frames whatever the sampling. ``keys = (σ (K,), values (K, len(cols))[, relative (K,)])``
    are interior key poses (:func:`keyed_hermite`), a relative key being an offset from the start pose;
    ``bias(sigma (n,), run) -> (n, len(cols))`` is added (it must vanish with zero slope at σ = 0 and 1).
    A missing end holds the other end's value.
    """
    q = q.copy()
    if keys is None:
        ks, kv, rel = np.zeros(0), np.zeros((0, len(cols))), np.zeros(0, dtype=bool)
    else:
        ks, kv = np.asarray(keys[0], float), np.asarray(keys[1], float)
        rel = np.asarray(keys[2], dtype=bool) if len(keys) > 2 else np.zeros(ks.size, dtype=bool)
    for run, (e0, e1) in ends.items():
        a, b = run
        if e0 is None or e1 is None:
            held = e1 if e0 is None else e0  # a missing end holds the other end's value
            if held is not None:
                q[a:b, cols] = held.value
            continue
        span = e1.time - e0.time
        sigma = (times[a:b] - e0.time) / span
        kvals = np.where(rel[:, None], e0.value[None, :] + kv, kv) if ks.size else kv
        q[a:b, cols] = keyed_hermite(sigma, e0.value, e0.rate * span, e1.value, e1.rate * span, ks, kvals,
                                     rest_at_keys=rest_at_keys)
        if bias is not None:
            q[a:b, cols] += bias(sigma, run)
    return q


def _lowest_points(subject: Subject, q: np.ndarray, feet: tuple[Foot, ...],
                   world_T_pelvis: np.ndarray) -> list[np.ndarray]:
    """Per foot, ``(F,)`` the lowest world z of its sites and markers."""
    T = ankle_transforms(subject.skeleton, q, feet, world_T_pelvis)
    return [foot.lowest(T[:, i, :3, 3], T[:, i, :3, :3], q[:, foot.toe_dof]) for i, foot in enumerate(feet)]


def _bridge_ends(subject: Subject, feet: tuple[Foot, ...], plan: Plan, times: np.ndarray, tz_values: np.ndarray,
                 q: np.ndarray, bridged: list[np.ndarray], rate: float, reach: float) -> list[Ends]:
    """The solved state at the exact ends of every bridged stretch (see :func:`bridge`).

    Each end instant (a toe-off, a heel strike) lies between two frames; it is found by bisection on
    the plan's free mask, and the legs are solved there and a fiftieth of a frame inside the solved
    side, which gives the joint values and velocities the bridge must match — far better than a
    finite difference across a heel rocker a few frames long.
    """
    sk = subject.skeleton
    F = times.size
    ends: list[tuple[int, tuple[int, int], int, float, float, int]] = []  # foot, run, side, t_solved, t_free, frame
    out: list[dict] = [{} for _ in feet]
    for i, m in enumerate(bridged):
        for a, b in _runs(m):
            out[i][(a, b)] = [None, None]
            if a - 1 >= 0:
                ends.append((i, (a, b), 0, times[a - 1], times[a], a - 1))
            if b < F:
                ends.append((i, (a, b), 1, times[b], times[b - 1], b))
    if ends:
        foot_of = np.array([e[0] for e in ends])
        solved = np.array([e[3] for e in ends])
        loose = np.array([e[4] for e in ends])
        free_mask = getattr(plan, "free_mask", None)
        if free_mask is None:
            def free_mask(t):
                return np.stack([tg.bridged for tg in plan(t).targets], axis=1)
        rows = np.arange(len(ends))
        for _ in range(40):  # bisection to ~1e-12 of a frame
            mid = 0.5 * (solved + loose)
            is_free = free_mask(mid)[rows, foot_of]
            loose = np.where(is_free, mid, loose)
            solved = np.where(is_free, solved, mid)
        dt = 0.02 / rate
        inward = np.sign(solved - loose)  # from the end instant into the solved side
        t_probe = np.concatenate([solved, solved + inward * dt])
        pf = plan(t_probe)
        qp = np.array(pf.q, dtype=float, copy=True)
        tz = sk.dof_index("pelvis_tz")
        qp[:, tz] = np.interp(t_probe, times, tz_values)
        # between frames the interpolated pelvis may be a hair too high for a stretched leg
        qp[:, tz] = np.minimum(qp[:, tz], pelvis_height_limit(sk, qp, feet, pf.targets, tz, reach=reach) - 1e-9)
        start = np.tile([e[5] for e in ends], 2)  # start each probe from the solved frame at its end
        for foot in feet:
            qp[:, foot.leg_dofs] = q[start][:, foot.leg_dofs]
        qp, _ = solve_feet(sk, qp, feet, pf.targets, seed_knees=False)
        n = len(ends)
        for k, (i, run, side, _, _, _) in enumerate(ends):
            cols = feet[i].leg_dofs
            value = qp[k, cols]
            out[i][run][side] = BridgeEnd(float(solved[k]), value, (qp[n + k, cols] - value) / (inward[k] * dt))
    return [{run: tuple(v) for run, v in d.items()} for d in out]


#: Folds (hip ×3, knee, ankle ×2) that lift a swinging foot off the floor, and where in the stretch
#: each peaks: early in the swing the knee lifts the foot; late, the leg is nearly straight and only
#: hip flexion and dorsiflexion lift it.
_FOLDS = ((np.array([0.3, 0.0, 0.0, 1.0, 0.3, 0.0]), 0.25), (np.array([1.0, 0.0, 0.0, 0.5, 0.5, 0.0]), 0.6))
_FOLD_MAX = 0.4  # radians of each fold at most


def realize(subject: Subject, feet: tuple[Foot, ...], plan: Plan, times: np.ndarray, *, rate: float,
            smoothing_s: float = 0.06, clearance: float = 0.0, reach: float = REACH_FRACTION,
            crop: slice = slice(None)) -> GeneratedMotion:
    """Turn a plan into joint angles: pelvis height, leg IK, bridged swings, floor clearance.

    1. The pelvis height DOF is set from the plan's ``pelvis_z`` and lowered smoothly wherever a
       planted leg could not reach (``reach`` × (thigh + shank)).
    2. Frames with a foot target get all six leg DOFs by IK.
    3. Each free stretch of a leg (a swing, a flight) is bridged in joint space by C¹ piecewise cubics
       from the solved pose at its exact start (with its joint velocities) through the plan's
       ``swing_keys`` to the solved pose at its exact end.
    4. With ``clearance > 0`` a stretch is folded further (knee flexion early in the stretch, hip
       flexion and dorsiflexion late) until no point of the foot is lower than ``clearance ×``
       :func:`stretch_shape`: the foot clears the floor in mid swing and does not dip into it just
       before landing.

    ``times (F,)`` are seconds; the result is cropped to ``crop`` (planners pad the start and end so
    that every free stretch has both ends).
    """
    sk = subject.skeleton
    root = sk.roots[0]
    pf = plan(times)
    targets = pf.targets
    q0 = np.array(pf.q, dtype=float, copy=True)
    tz = sk.dof_index("pelvis_tz")
    q0[:, tz] = np.asarray(pf.pelvis_z, dtype=float) - sk.offsets[root, 2]
    q0 = sk.clip_to_limits(q0)
    limit = pelvis_height_limit(sk, q0, feet, targets, tz, reach=reach)
    q0[:, tz] = smooth_below(q0[:, tz], limit, smoothing_s * rate)
    pelvis = hips_parent_transform(sk, q0, feet)  # fixed from here on
    q, residual = solve_feet(sk, q0, feet, targets, world_T_hips_parent=pelvis)
    bridged = [t.bridged for t in targets]
    if any(m.any() for m in bridged):
        ends = _bridge_ends(subject, feet, plan, times, q[:, tz], q, bridged, rate, reach)
        if pf.land_at_rest:
            ends = [{run: (e0, None if e1 is None else e1._replace(rate=np.zeros_like(e1.rate)))
                     for run, (e0, e1) in e.items()} for e in ends]
        nf = len(_FOLDS)
        fold: list[dict] = [{run: np.zeros(nf) for run in e} for e in ends]

        def rebuild(q_in: np.ndarray, i: int) -> np.ndarray:
            keys = None if pf.swing_keys is None else pf.swing_keys[i]

            def bias(sigma, run):
                return sum(fold[i][run][k] * peak_shape(sigma, pk)[:, None] * d for k, (d, pk) in enumerate(_FOLDS))

            out = bridge(q_in, times, feet[i].leg_dofs, ends[i], keys, bias, rest_at_keys=pf.rest_at_keys)
            cols = feet[i].leg_dofs
            out[:, cols] = np.clip(out[:, cols], sk.lower[cols], sk.upper[cols])
            return out

        for i in range(len(feet)):
            q = rebuild(q, i)
        if clearance > 0.0:
            delta = 0.05
            for _ in range(6):
                lows = _lowest_points(subject, q, feet, pelvis)
                gains = []
                for k in range(nf):  # how much each fold lifts each frame
                    trial = q
                    for i in range(len(feet)):
                        for run in fold[i]:
                            fold[i][run][k] += delta
                        trial = rebuild(trial, i)
                        for run in fold[i]:
                            fold[i][run][k] -= delta
                    moved = _lowest_points(subject, trial, feet, pelvis)
                    gains.append([(lo2 - lo) / delta for lo2, lo in zip(moved, lows)])
                changed = False
                for i, e in enumerate(ends):
                    for run, ab in e.items():
                        if ab[0] is None or ab[1] is None:
                            continue
                        a, b = run
                        sigma = (times[a:b] - ab[0].time) / (ab[1].time - ab[0].time)
                        need = clearance * stretch_shape(sigma) - lows[i][a:b]
                        if need.max() <= 1e-5:
                            continue
                        # each frame is lifted by the fold that lifts it best
                        g = np.stack([gains[k][i][a:b] for k in range(nf)])  # (nf, n)
                        best = np.argmax(g, axis=0)
                        for k in range(nf):
                            ok = (best == k) & (g[k] > 1e-3) & (need > 1e-5)
                            if ok.any() and fold[i][run][k] < _FOLD_MAX:
                                extra = float(np.max(need[ok] / g[k][ok]))
                                fold[i][run][k] = min(fold[i][run][k] + min(1.1 * extra + 1e-3, 0.2), _FOLD_MAX)
                                changed = True
                if not changed:
                    break
                for i in range(len(feet)):
                    q = rebuild(q, i)
    return GeneratedMotion(q[crop], np.asarray(pf.contacts, dtype=bool)[crop],
                           np.asarray(pf.site_contacts, dtype=bool)[crop], residual[crop])
