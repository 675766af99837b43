"""Keyframe extraction with a guaranteed bound on joint-position error.

Given a motion and a tolerance ``τ`` (metres), choose key frames so that interpolating between them
(:mod:`mocap.interpolation`: slerp of joint rotations and lerp of translations, or glTF-style cubic
Hermite) keeps every measured point within ``τ`` of where it was, on every frame. The measured points
are every joint origin in world space (root included) and, by default, a *tip* one bone-length beyond
each leaf joint that rotates (a hand, a head, a toe), so that a leaf's own rotation counts too.

Spans and feasibility
    A span ``i → j`` between two keys is *feasible* when every frame ``i < k < j`` is reconstructed
    within ``τ``; a key set is valid iff all its consecutive spans are. Feasibility is **not monotone**
    in ``j`` (a longer span can be feasible when a shorter one from the same key is not — even for
    plain linear interpolation of one coordinate), so no search below assumes it.

``method="greedy"``
    From each key, push the span as far as it stays feasible: the first 16 ends together (the next key
    goes before the first failure), then doubling and narrowing. O(keys · span · log span) frame
    evaluations, vectorised.
``method="optimal"``
    Fewest keys: breadth-first search over the DAG of frames whose edges are *all* the feasible spans.
    Every frame is expanded once, towards every end not reached yet, and the scan of ends is never cut
    at the first failing span. What keeps it fast without losing optimality:

    * an edge is tested only if it could improve its end's key count (BFS layers);
    * a sound cut-off from the root translation, which the interpolation makes a polynomial of time
      through ``x_i``: a line for slerp, a cubic for cubic. If no such polynomial can stay within ``τ``
      (per axis) of the interior frames ``i+1 … m``, no span from ``i`` ending after ``m`` can be
      feasible, since its interior contains those frames. For slerp the test is exact (the velocity
      ``(x_j − x_i)/(j − i)`` must lie in the intersection of ``[(x_k − x_i ∓ τ)/(k − i)]``, which only
      shrinks); for cubic it is a fourth-divided-difference test on four interior frames;
    * candidate spans are screened at a few probe frames, only survivors are checked on every frame.

    The greedy solution's spans are added to the graph, so the optimum is never worse than greedy.
    ``max_span`` (frames) optionally caps span lengths for both methods (the optimum is then over the
    capped graph, and the result says ``exhaustive=False``). A motion whose root hardly moves gets no
    help from the cut-off: then the cost grows with the square of the segment length between forced keys.

Foot contacts
    Keys are forced on the first and last frame of every foot-contact run (given ``(F, 2)`` booleans
    or found by :func:`detect_foot_contacts`), so the feet are exact where they plant and lift and the
    reduction does not bring back sliding. Forced keys split the clip into independent segments.

Per-joint keys (``per_joint=True``)
    Each joint gets its own key times. The position error of a point is bounded exactly by
    ``Σ_ancestors (θₙ·dₙ + |Δtₙ|)`` (``θₙ`` the joint's rotation error angle, ``dₙ`` the distance from
    that joint to the point, ``Δtₙ`` its translation error), so the tolerance is split into per-joint
    angle and translation budgets that guarantee the bound; the budgets are then relaxed by bisection on
    a common factor, each candidate verified on the real reconstruction.

Every result is measured independently of the search: the keys are reconstructed into ``q`` with
:meth:`mocap.keyframes.Keyframes.reconstruct` and run through :func:`mocap.kinematics.forward_kinematics`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.channels import (
    channel_layout,
    channels_from_q,
    dof_rates,
    rate_tangents,
)
from mocap.errors import FormatError, SpecificationError
from mocap.io.gltf_curves import NLERP_CHECKED
from mocap.keyframes import Keyframes
from mocap.kinematics import attached_point_positions, forward_kinematics
from mocap.motion import Motion
from mocap.spline_tangents import secant_tangents, spline_tangents
from retarget.contacts import contact_key_frames, detect_foot_contacts
from retarget.keyframes.channel_kinematics import channel_joint_positions
from retarget.keyframes.search import search_keys
from retarget.keyframes.span_errors import (
    JointSpanErrors,
    PoseSpanErrors,
    keyframe_errors,
    measurement_points,
    point_positions,
    span_rates,
)
from retarget.keyframes.spline_search import spline_key_frames

__all__ = [
    "INTERPOLATIONS",
    "METHODS",
    "KeyframeResult",
    "UniformResult",
    "extract_keyframes",
    "load_keyframes_json",
    "save_keyframes_json",
    "uniform_baseline",
    "uniform_frames",
    "uniform_keyframes",
]

#: Search methods of :func:`extract_keyframes`.
METHODS = ("greedy", "optimal")
#: Interpolations :func:`extract_keyframes` bounds: the spline Blender and three.js play (cubic keys
#: with :func:`mocap.spline_tangents.spline_tangents`), fitted cubic tangents (three.js only), slerp.
INTERPOLATIONS = ("spline", "cubic", "slerp")

#: A reconstruction may exceed the tolerance by this much (metres) through rounding alone.
ROUNDING_SLACK = 1e-9



# --- the public entry point ----------------------------------------------------------------------
class KeyframeResult(NamedTuple):
    """What :func:`extract_keyframes` found.

    keys : Keyframes; method, interpolation : str; tolerance : metres
    max_error, mean_error : metres, over every frame and measured point (mean over both), measured on
        the reconstruction independently of the search
    frame_errors : (F,) metres, the worst point per frame
    seconds : wall time of the search
    forced_frames : (n,) int, keys forced by contacts; contacts : (F, 2) bool or None
    greedy_keys : int, the greedy solution's key count (the same as ``keys`` for greedy)
    exhaustive : bool, the optimum is over every span (no ``max_span`` cut)
    """

    keys: Keyframes
    method: str
    interpolation: str
    tolerance: float
    max_error: float
    mean_error: float
    frame_errors: np.ndarray
    seconds: float
    forced_frames: np.ndarray
    contacts: np.ndarray | None
    greedy_keys: int
    exhaustive: bool

    @property
    def n_keys(self) -> int:
        return self.keys.n_keys

    @property
    def ratio(self) -> float:
        return self.keys.n_keys / self.keys.n_frames

    def report(self) -> dict:
        """The JSON report: ``frames``, ``keys``, ``ratio``, ``max_error_mm``, ``mean_error_mm``, ``seconds`` …"""
        out = {
            "frames": int(self.keys.n_frames),
            "keys": int(self.keys.n_keys),
            "ratio": float(self.ratio),
            "max_error_mm": float(self.max_error * 1e3),
            "mean_error_mm": float(self.mean_error * 1e3),
            "seconds": float(self.seconds),
            "tolerance_mm": float(self.tolerance * 1e3),
            "method": self.method,
            "interpolation": self.interpolation,
            "greedy_keys": int(self.greedy_keys),
            "forced_keys": int(self.forced_frames.size),
            "exhaustive": bool(self.exhaustive),
            "per_joint": self.keys.joint_frames is not None,
        }
        if self.keys.joint_frames is not None:
            out["joint_keys"] = self.keys.n_joint_keys()
        return out


def _check_motion(motion: Motion) -> None:
    if not isinstance(motion, Motion):
        raise SpecificationError(f"expected a mocap.motion.Motion, got {type(motion).__name__}")
    if motion.n_frames < 1:
        raise SpecificationError("the motion has no frames")
    if not np.all(np.isfinite(motion.q)):
        raise SpecificationError("the motion has non-finite DOF values (fill gaps before extracting keys)")


def _resolve_contacts(motion: Motion, contacts) -> np.ndarray | None:
    if contacts is None or contacts is False:
        return None
    if isinstance(contacts, str):
        if contacts == "auto":
            return detect_foot_contacts(motion, positions=channel_joint_positions(motion.skeleton, motion.q))
        if contacts == "none":
            return None
        raise SpecificationError(f"contacts must be 'auto', 'none', None or an (F, 2) bool array, got {contacts!r}")
    c = np.asarray(contacts)
    if c.ndim != 2 or c.shape[0] != motion.n_frames:
        raise SpecificationError(f"contacts must have shape ({motion.n_frames}, 2), got {c.shape}")
    return c.astype(bool)


def _check_interpolation(interpolation: str, per_joint: bool) -> None:
    if interpolation not in INTERPOLATIONS:
        raise SpecificationError(f"unknown interpolation {interpolation!r}; use one of {', '.join(INTERPOLATIONS)}")
    if interpolation == "spline" and per_joint:
        raise SpecificationError("per-joint keys are not available with the spline interpolation "
                                 "(use cubic or slerp)")


def _keys(motion: Motion, frames: np.ndarray, interpolation: str, jf) -> Keyframes:
    """The :class:`Keyframes` of ``frames`` as ``interpolation`` plays them."""
    if interpolation == "spline":
        return spline_tangents(Keyframes.from_motion(motion, frames, interpolation="slerp"))
    meta = dict(motion.meta)
    if interpolation == "slerp" and jf is None:
        meta[NLERP_CHECKED] = True  # the search bounded nlerp (Blender's LINEAR) too
    return Keyframes.from_motion(motion, frames, interpolation=interpolation, joint_frames=jf, meta=meta)


def _measured_errors(motion: Motion, keys: Keyframes, tips: bool) -> np.ndarray:
    """``(F, P)`` metres, independently of the search; slerp pose keys: the worse of slerp and nlerp."""
    pts = measurement_points(motion.skeleton, tips=tips)
    ref = point_positions(motion.skeleton, motion.q, pts)  # once for both readers
    err = np.linalg.norm(point_positions(motion.skeleton, keys.reconstruct(), pts) - ref, axis=-1)
    if keys.meta.get(NLERP_CHECKED):
        nlerp = point_positions(motion.skeleton, secant_tangents(keys).reconstruct(), pts)
        err = np.maximum(err, np.linalg.norm(nlerp - ref, axis=-1))
    return err


def extract_keyframes(motion: Motion, tolerance: float, *, method: str = "optimal",
                      interpolation: str = "cubic", contacts="auto", per_joint: bool = False,
                      tips: bool = True, max_span: int | None = None) -> KeyframeResult:
    """Choose keys reproducing ``motion`` within ``tolerance`` metres on every frame and measured point.

    Parameters
    ----------
    motion : Motion
    tolerance : float, metres (> 0)
    method : ``"greedy"`` or ``"optimal"`` (module docstring); the spline has its own search
        (:mod:`~retarget.keyframes.spline_search`) and ignores it
    interpolation : ``"cubic"`` (default: fitted Hermite tangents, what three.js plays; Blender drops
        them), ``"spline"`` (cubic keys whose tangents are the clamped C² spline's, what Blender and
        three.js both play) or ``"slerp"`` (glTF LINEAR; pose keys bound the worse of slerp and nlerp)
    contacts : ``"auto"`` (detect), ``"none"``/None, or ``(F, 2)`` bool; keys are forced where each
        contact run begins and ends
    per_joint : each joint gets its own key times (``keys.joint_frames``; not with ``"spline"``)
    tips : also bound the leaf tips (:func:`measurement_points`)
    max_span : optional cap on span length in frames
    """
    _check_motion(motion)
    if method not in METHODS:
        raise SpecificationError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    _check_interpolation(interpolation, per_joint)
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise SpecificationError(f"tolerance must be a positive number of metres, got {tolerance}")
    if max_span is not None and int(max_span) < 1:
        raise SpecificationError(f"max_span must be at least 1 frame, got {max_span}")
    t0 = time.perf_counter()
    F = motion.n_frames
    c = _resolve_contacts(motion, contacts)
    forced_c = contact_key_frames(c) if c is not None else np.zeros(0, dtype=np.int64)
    forced = np.unique(np.concatenate([[0, F - 1], forced_c])).astype(np.int64)
    span = F if max_span is None else int(max_span)
    points = measurement_points(motion.skeleton, tips=tips)
    jf = None
    if F == 1:
        frames, n_greedy = np.array([0]), 1
    elif interpolation == "spline":
        frames = spline_key_frames(motion, tolerance, forced, span, points)
        n_greedy = int(frames.size)
    elif not per_joint:
        ev = PoseSpanErrors(motion, interpolation, tolerance, points)
        roots = np.array(motion.skeleton.roots)
        cone_xyz = ev.ref[:, roots]  # joint origins come first in the points
        frames, n_greedy = search_keys(ev, method, forced, span, cone_xyz, tolerance, interpolation)
    else:
        frames, jf, n_greedy = _per_joint_search(motion, tolerance, method, interpolation, forced, span, points,
                                                 tips)
    keys = _keys(motion, frames, interpolation, jf)
    seconds = time.perf_counter() - t0
    err = _measured_errors(motion, keys, tips)
    max_err = float(err.max(initial=0.0))
    if max_err > tolerance + ROUNDING_SLACK:  # internal invariant: the search's bound is the real one
        raise AssertionError(f"keyframe reconstruction error {max_err * 1e3:.6f} mm exceeds the tolerance "
                             f"{tolerance * 1e3:.6f} mm (a bug)")
    exhaustive = max_span is None or span >= int(np.diff(forced).max(initial=0))
    return KeyframeResult(keys, "spline" if interpolation == "spline" else method, interpolation, tolerance,
                          max_err, float(err.mean()) if err.size else 0.0,
                          err.max(axis=1) if err.size else np.zeros(F), seconds, forced_c,
                          c, int(n_greedy), bool(exhaustive))


# --- per-joint keys ---------------------------------------------------------------------------------
def _joint_budgets(motion: Motion, tolerance: float, points) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotation (rad) and translation (m) budgets per joint whose sum over any point's chain is ≤ ``τ``."""
    sk = motion.skeleton
    J = sk.n_joints
    T = forward_kinematics(sk, motion.q)
    origins = T[..., :3, 3]
    pos = attached_point_positions(T, points[0], points[1])  # (F, P, 3)
    rotates = np.array([any(d.kind == "rotation" for d in dofs) for dofs in sk.joint_dofs])
    translates = np.array([any(d.kind == "translation" for d in dofs) for dofs in sk.joint_dofs])
    lever = np.zeros(J)
    terms = np.zeros(len(points[0]), dtype=np.int64)
    for p, (pj, off) in enumerate(zip(*points)):
        is_origin = not np.any(off)
        for n in sk.chain(int(pj)):
            if translates[n]:
                terms[p] += 1
            if rotates[n] and not (is_origin and n == pj):
                d = float(np.linalg.norm(pos[:, p] - origins[:, n], axis=-1).max())
                if d > 0:
                    lever[n] = max(lever[n], d)
                    terms[p] += 1
    share = tolerance / max(int(terms.max(initial=1)), 1)
    angle = np.where(lever > 0, share / np.where(lever > 0, lever, 1.0), np.inf)
    trans = np.full(J, share)
    return angle, trans, int(terms.max(initial=1))


def _per_joint_search(motion: Motion, tolerance: float, method: str, interpolation: str, forced: np.ndarray,
                      span: int, points, tips: bool) -> tuple[np.ndarray, tuple[np.ndarray, ...], int]:
    sk = motion.skeleton
    lay = channel_layout(sk)
    ch = channels_from_q(lay, motion.q)
    rates = span_rates(motion, lay, interpolation)
    angle, trans, n_terms = _joint_budgets(motion, tolerance, points)
    F = motion.n_frames
    all_frames = np.arange(F)

    def solve(scale: float) -> tuple[tuple[np.ndarray, ...], int]:
        jf = []
        n_greedy = 0
        for j in range(sk.n_joints):
            if not sk.joint_dofs[j] or (np.isinf(angle[j]) and not np.any(lay.trans_joint == j)):
                jf.append(np.array([0, F - 1]) if F > 1 else np.array([0]))
                continue
            ev = JointSpanErrors(motion, interpolation, j, angle[j] * scale, trans[j] * scale, ch, rates)
            f, g = search_keys(ev, method, forced, span, None, tolerance)
            jf.append(f)
            n_greedy += g
        return tuple(jf), n_greedy

    def valid(jf) -> bool:
        frames = np.unique(np.concatenate(jf))
        keys = Keyframes.from_motion(motion, frames, interpolation=interpolation, joint_frames=jf)
        return float(keyframe_errors(motion, keys, tips=tips).max()) <= tolerance

    best, best_greedy = solve(1.0)  # guaranteed by the triangle-inequality bound
    lo, hi = 1.0, float(max(n_terms, 1))
    cand, cand_greedy = solve(hi)
    if valid(cand):
        best, best_greedy = cand, cand_greedy
    else:
        for _ in range(4):
            mid = np.sqrt(lo * hi)
            cand, cand_greedy = solve(mid)
            if valid(cand):
                lo, best, best_greedy = mid, cand, cand_greedy
            else:
                hi = mid
    frames = np.unique(np.concatenate(best)) if best else all_frames
    return frames, best, best_greedy


# --- uniform sampling, the baseline ------------------------------------------------------------------
class UniformResult(NamedTuple):
    """Fewest uniformly spaced keys found by bisection whose max error is within the target."""

    n_keys: int
    max_error: float
    frames: np.ndarray


def uniform_frames(n_frames: int, n_keys: int) -> np.ndarray:
    """``n_keys`` frames evenly spread over ``[0, n_frames − 1]`` (both ends included)."""
    n_keys = max(2, min(int(n_keys), n_frames))
    return np.unique(np.rint(np.linspace(0, n_frames - 1, n_keys)).astype(np.int64))


def uniform_keyframes(motion: Motion, n_keys: int, *, interpolation: str = "slerp",
                      tangents: str = "resampled") -> Keyframes:
    """``n_keys`` evenly spaced keys of ``motion`` (:func:`uniform_frames`).

    For cubic, ``tangents="resampled"`` takes them from the keys alone (central differences of the
    subsampled poses, what down-sampling and cubic playback give); ``"fitted"`` fits them to the
    motion like :func:`extract_keyframes` does, so that only the choice of frames differs. For
    ``"spline"`` the tangents are the spline's (there is nothing to choose).
    """
    if tangents not in ("resampled", "fitted"):
        raise SpecificationError(f"tangents must be 'resampled' or 'fitted', got {tangents!r}")
    fr = uniform_frames(motion.n_frames, n_keys)
    if interpolation == "spline":
        return spline_tangents(Keyframes.from_motion(motion, fr, interpolation="slerp"))
    if interpolation != "cubic" or tangents == "fitted" or fr.size < 2:
        return Keyframes.from_motion(motion, fr, interpolation=interpolation)
    sk = motion.skeleton
    q = motion.q[fr]
    tg = rate_tangents(channel_layout(sk), q, dof_rates(sk, q, fr / motion.rate))
    return Keyframes(sk, motion.rate, motion.n_frames, fr, q, "cubic", tg, None, dict(motion.meta))


def uniform_baseline(motion: Motion, target_error: float, *, interpolation: str = "slerp",
                     tangents: str = "resampled", tips: bool = True) -> UniformResult:
    """Fewest evenly spaced keys with max error ≤ ``target_error`` metres, by bisection on the count.

    ``tangents`` as in :func:`uniform_keyframes`. The error of uniform sampling is not strictly
    monotone in the count; bisection returns a count that meets the target (verified), the next
    smaller count it tried failing.
    """
    _check_motion(motion)
    _check_interpolation(interpolation, False)
    F = motion.n_frames
    if F <= 2:
        return UniformResult(F, 0.0, np.arange(F))

    def err(n: int) -> tuple[float, np.ndarray]:
        keys = uniform_keyframes(motion, n, interpolation=interpolation, tangents=tangents)
        return float(keyframe_errors(motion, keys, tips=tips).max()), keys.frames

    lo, hi = 1, F  # err(F) == 0; a single key cannot span the clip
    e_hi, fr_hi = 0.0, np.arange(F)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        e, fr = err(mid)
        if e <= target_error:
            hi, e_hi, fr_hi = mid, e, fr
        else:
            lo = mid
    return UniformResult(int(fr_hi.size), e_hi, fr_hi)


# --- JSON keyframe files ---------------------------------------------------------------------------
def save_keyframes_json(keys: Keyframes, path: str | Path, *, report: dict | None = None) -> None:
    """Write ``keys`` (skeleton, key frames, poses, tangents) as JSON, atomically."""
    data = keys.to_dict()
    if report is not None:
        data["report"] = report
    atomic_write_text(path, json.dumps(data, indent=1))


def load_keyframes_json(path: str | Path) -> Keyframes:
    """Read a file written by :func:`save_keyframes_json`."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(path, None, f"cannot read keyframe JSON: {exc}") from None
    if not isinstance(data, dict):
        raise FormatError(path, None, "a keyframe file holds a JSON object")
    return Keyframes.from_dict(data, source=path.name)


