"""Skeleton fitting: a subject's segment lengths and marker offsets from a static or range-of-motion trial.

What Vicon's subject calibration and OpenSim's Scale tool do, done the way AddBiomechanics does it:
one joint least-squares problem over a set of frames chosen from the trial, whose unknowns are

- a scale factor per segment (the offset of each non-root joint keeps its direction; ``S`` of them),
- each marker's offset in its joint frame (``M × 3``),
- the poses ``q (K, D)`` of the ``K`` frames used, bounded by the joint limits,

with priors that keep the offsets near the marker set's nominal placements (scaled with their body, as
OpenSim scales markers), the scales near a uniform scale estimated from the subject's height, left and
right alike and consecutive collinear pieces of a chain alike. The objective, in metres, is ::

    ½ Σₖ Σₘ wₘ vₖₘ ‖xₘ(qₖ, s, o) − yₖₘ‖² / σ² + ½ Σₘ ‖oₘ − (B s)ⱼₘ o⁰ₘ‖² / σₒ²
      + ½ Σᵢ (sᵢ − s₀)² / (σₛ s₀)² + ½ Σ₍ₗ,ᵣ₎ (sₗ − sᵣ)² / (σ_sym s₀)² + ½ Σ₍ᵢ,ₖ₎ (sᵢ − sₖ)² / (σ_chain s₀)²
      + ½ ε Σₖ ‖qₖ‖² + ½ Σ_{k held} [ Σₐ (qₖₐ − rₐ)² + Σ_l ((Rⱼ(qₖ) d_l)·ẑ)² ] / σ_r²

(``v`` is 0 where a sample is missing, ``B`` :meth:`CalibrationModel.body_scale_matrix`; the last
term is the stated reference posture on the frames where the subject holds it — joint values ``r``
and directions ``d`` that are level, e.g. the soles — see :mod:`retarget.calibration.posture`), solved by
:func:`retarget.calibration.model.solve_joint`. The trial is first tracked frame to frame by
``retarget.ik`` on the uniformly scaled template; the ``K`` frames are then chosen in joint space
(every joint that moves gets its extremes) among those with the fewest gaps, and their tracked poses
start the solve. After the solve the data term's Gauss–Newton information about the lengths and
offsets, with the poses profiled out (a Schur complement), tells which of them the trial actually
determines; the report lists the rest as held by the priors. A static trial is reduced to its median
posture: it fixes the poses and the markers' positions, but cannot separate a segment's length from
where its markers sit along it.

Shapes: ``K`` frames used, ``D`` DOFs, ``S`` length parameters, ``M`` markers. Metres and radians.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.atomic import atomic_write_text
from mocap.errors import SpecificationError
from mocap.markers import MarkerSet, MarkerSpec, Trajectories
from mocap.rigs import Site, rig_to_dict
from mocap.skeleton import Skeleton
from retarget.calibration.frames import (
    estimate_uniform_scale,
    is_static,
    quiet_nan,
    select_frames,
)
from retarget.calibration.model import (
    CalibrationModel,
    JointProblem,
    parameter_sd,
    shape_information,
    solve_joint,
    solve_joint_ipopt,
)
from retarget.calibration.poses import fit_poses, reseed_frames, track_trial
from retarget.calibration.posture import (
    ReferencePosture,
    choose_reference_frames,
    posture_cost,
    posture_report,
    posture_terms,
    still_start,
)

__all__ = [
    "CalibrationOptions",
    "CalibrationResult",
    "calibrate",
    "estimate_uniform_scale",
    "fit_poses",
    "is_static",
    "reseed_frames",
    "save_subject",
    "select_frames",
    "subject_rig_dict",
    "track_trial",
]


#: Shortest still stretch at the start of a trial (s) that is taken as the calibration posture held.
MIN_HOLD_SECONDS = 0.2


@dataclass(frozen=True)
class CalibrationOptions:
    """Settings of :func:`calibrate` (keyword-only; the defaults suit a human capture in metres).

    Attributes
    ----------
    n_frames : int
        Frames of a moving trial used in the joint problem (spread over the motion, fewest gaps).
    frames : sequence of int or None
        Use exactly these frame indices instead of choosing.
    static : bool or None
        Treat the trial as a static pose (``None``: decide from the motion, see :func:`is_static`).
    height : float or None
        The subject's standing height (m) if known; the uniform starting scale is
        ``height / template_height``. ``None`` estimates the scale from the markers' vertical extent
        (its median over the frames against the template's in its zero pose).
    template_height : float or None
        The template's standing height (m) for ``height`` (the CLI passes the rig's head-top to sole
        sites); ``None``: the vertical extent of the template's markers.
    noise : float
        σ of the marker term (m); sets how strongly data outweigh the priors.
    offset_prior : float
        σ (m) of each marker offset coordinate around its scaled nominal placement.
    scale_prior : float
        σ of each segment scale relative to the uniform scale (0.2 = 20 %).
    scale_bounds : (float, float)
        Hard bounds of each segment scale, relative to the uniform scale.
    offset_bound : float
        Hard bound (m) of each offset coordinate around its scaled nominal placement.
    symmetry : float or None
        σ of the relative difference between a left and a right segment (``None``: no symmetry prior).
    chain_prior : float or None
        σ of the relative difference between consecutive collinear segments of a chain
        (:meth:`CalibrationModel.chain_pairs`); only matters where the markers do not separate them.
    spine_coupling : float or None
        σ (rad) of the difference between parallel DOFs of consecutive, nearly redundant ball joints
        (:meth:`CalibrationModel.coupled_dofs`: the pieces of a spine, neck and head), so that a chain
        the few markers on it cannot resolve bends smoothly instead of zig-zagging.
    pose_prior : float
        ε of the small pull of every rotation DOF toward 0 (keeps DOFs no marker sees defined).
    undetermined_tol : float
        A length or offset whose data-only standard deviation exceeds this (m) is reported undetermined.
    still_tol_deg : float
        A joint whose every DOF moves less than this over the frames used "never moves".
    max_iter : int
        Iteration limit of the joint solver.
    solver : {"lm", "ipopt"}
        The structured Levenberg–Marquardt of :func:`retarget.calibration.model.solve_joint` (fast), or
        IPOPT through ``casadi.nlpsol`` with the exact Hessian (a reference; slow to build for many frames).
    initial_poses : {"auto", "ik", "own"}
        Where the starting poses come from: ``retarget.ik`` if importable (``auto``), or this module's
        damped least squares.
    reference_posture : ReferencePosture or None
        The posture the subject holds at one frame of the trial (:mod:`retarget.calibration.posture`):
        a prior on those DOFs there, which fixes the zero of the joints whose markers cannot (hands,
        feet, the split of a bend along the spine). ``None``: no such prior.
    progress : callable or None
        Called with short progress messages (``print`` for the CLI).
    """

    n_frames: int = 200
    frames: Sequence[int] | None = None
    static: bool | None = None
    height: float | None = None
    template_height: float | None = None
    noise: float = 0.005
    offset_prior: float = 0.02
    scale_prior: float = 0.2
    scale_bounds: tuple[float, float] = (0.6, 1.6)
    offset_bound: float = 0.1
    symmetry: float | None = 0.03
    chain_prior: float | None = 0.1
    spine_coupling: float | None = None
    pose_prior: float = 1e-3
    undetermined_tol: float = 0.005
    still_tol_deg: float = 10.0
    max_iter: int = 100
    solver: str = "lm"
    initial_poses: str = "auto"
    reference_posture: ReferencePosture | None = None
    progress: Callable[[str], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.n_frames < 1:
            raise SpecificationError(f"n_frames must be >= 1, got {self.n_frames}")
        for name in ("noise", "offset_prior", "scale_prior", "offset_bound", "undetermined_tol"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise SpecificationError(f"{name} must be positive, got {v}")
        lo, hi = self.scale_bounds
        if not (0 < lo < 1 < hi):
            raise SpecificationError(f"scale_bounds must satisfy 0 < lo < 1 < hi, got {self.scale_bounds}")
        for name in ("symmetry", "chain_prior", "spine_coupling"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise SpecificationError(f"{name} must be positive or None, got {v}")
        for name in ("height", "template_height"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise SpecificationError(f"{name} must be positive, got {v}")
        if self.solver not in ("lm", "ipopt"):
            raise SpecificationError(f"solver must be 'lm' or 'ipopt', got {self.solver!r}")
        if self.reference_posture is not None and not isinstance(self.reference_posture, ReferencePosture):
            raise SpecificationError(f"reference_posture must be a ReferencePosture, got {type(self.reference_posture).__name__}")
        if self.initial_poses not in ("auto", "ik", "own"):
            raise SpecificationError(f"initial_poses must be 'auto', 'ik' or 'own', got {self.initial_poses!r}")


class CalibrationResult(NamedTuple):
    """What :func:`calibrate` found.

    skeleton : Skeleton — the subject (template offsets times the fitted scales)
    marker_set : MarkerSet — on ``skeleton``, with the fitted offsets (markers absent from the trial
        keep their scaled nominal placement)
    report : dict — JSON-ready: scales, lengths, residuals (mm), what was not determined, solver stats
    warnings : list of str — what the trial could not determine, in words
    q : ndarray (K, D) — poses of the frames used
    frames : ndarray (K,) int — their indices in the trial (for a static trial, the middle frame)
    body_scales : ndarray (J,) — each joint frame's scale (to scale sites and other attached points)
    """

    skeleton: Skeleton
    marker_set: MarkerSet
    report: dict
    warnings: list
    q: np.ndarray
    frames: np.ndarray
    body_scales: np.ndarray


# --- the joint problem ---------------------------------------------------------------------------
def _joint_problem(model: CalibrationModel, y: np.ndarray, w: np.ndarray, s_uniform: float,
                   offsets0: np.ndarray, opts: CalibrationOptions) -> JointProblem:
    """The priors as a linear residual ``A θ − b`` and the bounds, for ``θ = (scale (S), offsets (3M))``."""
    sk = model.skeleton
    S, M = model.n_scales, model.marker_set.n_markers
    P = S + 3 * M
    Bm = model.body_scale_matrix()[model.marker_set.joints]  # (M, S)
    rows_A, rows_b = [], []
    # offsets near their nominal placement scaled with the body: (o − (B s) o⁰) / σₒ
    A_o = np.zeros((3 * M, P))
    A_o[:, S:] = np.eye(3 * M)
    A_o[:, :S] = -(offsets0.reshape(M, 3, 1) * Bm[:, None, :]).reshape(3 * M, S)
    rows_A.append(A_o / opts.offset_prior)
    rows_b.append(np.zeros(3 * M))
    # scales near the uniform scale
    sig_s = opts.scale_prior * s_uniform
    rows_A.append(np.hstack([np.eye(S), np.zeros((S, 3 * M))]) / sig_s)
    rows_b.append(np.full(S, s_uniform / sig_s))
    # soft equalities between pairs of scales: left = right (symmetry), neighbours in a chain alike
    for sigma, pairs in ((opts.symmetry, model.symmetric_pairs), (opts.chain_prior, model.chain_pairs)):
        if sigma is None:
            continue
        pairs = pairs()
        A = np.zeros((len(pairs), P))
        for r, (i, k) in enumerate(pairs):
            A[r, i], A[r, k] = 1.0, -1.0
        rows_A.append(A / (sigma * s_uniform))
        rows_b.append(np.zeros(len(pairs)))
    o_nom = (offsets0 * s_uniform).ravel()
    lo, hi = opts.scale_bounds
    D = sk.n_dofs
    pose = np.diag(np.where(sk.dof_is_rotation, opts.pose_prior, 0.0))
    if opts.spine_coupling is not None:
        for i, k, sign in model.coupled_dofs():
            v = np.zeros(D)
            v[i], v[k] = 1.0, -sign
            pose += np.outer(v, v) / opts.spine_coupling ** 2
    return JointProblem(
        y=np.nan_to_num(y), w=w, noise=opts.noise, prior_A=np.vstack(rows_A), prior_b=np.concatenate(rows_b),
        pose_prior=pose, q_lower=sk.lower, q_upper=sk.upper,
        theta_lower=np.concatenate([np.full(S, lo * s_uniform), o_nom - opts.offset_bound]),
        theta_upper=np.concatenate([np.full(S, hi * s_uniform), o_nom + opts.offset_bound]))


def _trial_markers(trajectories: Trajectories, marker_set: MarkerSet
                   ) -> tuple[list[str], list[str], list[str], np.ndarray, list[str]]:
    """The trial's markers in the marker set's order: ``(present, absent, ignored, Y (F, M, 3), warnings)``."""
    names = marker_set.names
    present = [n for n in names if n in trajectories.names]
    if len(present) < 3:
        raise SpecificationError(
            f"the trial shares only {len(present)} marker(s) with the marker set "
            f"({', '.join(present) or 'none'}); trial markers: {', '.join(trajectories.names[:12])}"
            f"{' …' if trajectories.n_markers > 12 else ''}; marker set: {', '.join(names[:12])}"
            f"{' …' if len(names) > 12 else ''}")
    warnings: list[str] = []
    absent = [n for n in names if n not in trajectories.names]
    if absent:
        warnings.append(f"{len(absent)} marker(s) of the set are not in the trial and keep their nominal "
                        f"placement: {', '.join(absent)}")
    ignored = [n for n in trajectories.names if n not in names]
    Y_all = np.full((trajectories.n_frames, len(names), 3), np.nan)
    for m, n in enumerate(names):
        if n in trajectories.names:
            Y_all[:, m] = trajectories.positions[:, trajectories.index(n)]
    never = [names[m] for m in range(len(names))
             if names[m] in trajectories.names and not np.isfinite(Y_all[:, m, 0]).any()]
    if never:
        warnings.append(f"marker(s) never seen in the trial keep their nominal placement: {', '.join(never)}")
    return present, absent, ignored, Y_all, warnings


class _Identifiability(NamedTuple):
    """Standard deviations of lengths (m) and offsets (m, largest axis) — from the data alone and with
    the priors — and what the trial leaves undetermined."""

    len_data: np.ndarray
    len_post: np.ndarray
    off_data: np.ndarray
    off_post: np.ndarray
    undetermined_lengths: list[str]
    undetermined_offsets: list[str]
    fixed_by_posture: list[str]


def _identifiability(model: CalibrationModel, pb: JointProblem, W: np.ndarray, q: np.ndarray,
                     scale: np.ndarray, offsets: np.ndarray, rms: float, unseen: np.ndarray, static: bool,
                     opts: CalibrationOptions, ref_rows: np.ndarray | None) -> _Identifiability:
    """What the trial determines: standard deviations from the data alone (poses profiled out) and with
    the priors, from the information matrix at the solution."""
    sk = model.skeleton
    names = model.marker_set.names
    M = len(names)
    sigma = max(rms / math.sqrt(3.0), 5e-4)  # per-coordinate noise from the 3-D RMS
    theta = np.concatenate([scale, offsets.ravel()])
    info = shape_information(model, pb.y, W, q, theta)
    prior_info = pb.prior_A.T @ pb.prior_A  # the priors' information (they are divided by their σ)
    sd_data = parameter_sd(info, sigma)
    sd_with_posture = sd_data
    if ref_rows is not None:
        # the same with what the stated posture says about that frame (σ²/σ_posture², in metres)
        info = shape_information(model, pb.y, W, q, theta,
                                 posture=posture_cost(sk, pb.posture, q)[2] * sigma ** 2)
        sd_with_posture = parameter_sd(info, sigma)
    sd_post = np.sqrt(np.clip(np.diag(np.linalg.inv(info / sigma ** 2 + prior_info)), 0, None))
    sd_prior = np.sqrt(np.clip(np.diag(np.linalg.inv(prior_info)), 0, None))
    L0 = model.nominal_lengths()
    S = model.n_scales
    len_data, len_post, len_prior = sd_data[:S] * L0, sd_post[:S] * L0, sd_prior[:S] * L0
    off_data = sd_data[S:].reshape(M, 3).max(axis=1)
    off_post = sd_post[S:].reshape(M, 3).max(axis=1)
    off_prior = sd_prior[S:].reshape(M, 3).max(axis=1)
    off_data[unseen] = np.inf
    off_posture = sd_with_posture[S:].reshape(M, 3).max(axis=1)
    off_posture[unseen] = np.inf
    if static:
        # one posture: nothing is determined by the data alone; say which the priors hold on their own
        und_len = [model.length_names[i] for i in range(S) if len_post[i] > 0.7 * len_prior[i]]
        und_off = [names[m] for m in range(M) if unseen[m] or off_post[m] > 0.7 * off_prior[m]]
    else:
        und_len = [model.length_names[i] for i in range(S) if not len_data[i] <= opts.undetermined_tol]
        und_off = [names[m] for m in range(M) if not off_data[m] <= opts.undetermined_tol]
    # offsets that only the stated posture pins (a gauge freedom of their segment): as good as it was held
    by_posture = [n for n in und_off if off_posture[names.index(n)] <= opts.undetermined_tol]
    und_off = [n for n in und_off if n not in by_posture]
    return _Identifiability(len_data, len_post, off_data, off_post, und_len, und_off, by_posture)


def _still_joints(sk: Skeleton, q: np.ndarray, tol_deg: float) -> list[str]:
    """Joints (below the root) whose rotation DOFs move less than ``tol_deg`` over the poses ``q (K, D)``."""
    if q.shape[0] < 2:
        return []
    q_range = np.ptp(q, axis=0)
    still = []
    for j in range(sk.n_joints):
        sl = sk.dof_slice(j)
        rot = [i for i in range(sl.start, sl.stop) if sk.dof_is_rotation[i]]
        if rot and sk.parents[j] >= 0 and np.degrees(q_range[rot]).max() < tol_deg:
            still.append(sk.joint_names[j])
    return still


def _determination_warnings(static: bool, still: list[str], und_len: list[str], und_off: list[str],
                            opts: CalibrationOptions) -> list[str]:
    """What a user must know about the lengths and offsets the trial cannot determine."""
    warnings: list[str] = []
    if static:
        warnings.append(
            "static trial: one posture cannot separate a segment's length from where its markers sit along "
            "it, nor locate joint centres functionally; lengths and offsets come from the markers' spread "
            "through the marker set's nominal placements (scaled with each segment), so they are as good "
            "as those placements. Not informed even that way (held at the uniform scale / nominal offset): "
            f"lengths {_names(und_len)}; offsets {_names(und_off)}. Calibrate from a range-of-motion trial "
            "(every joint moved) to determine them.")
    else:
        if still:
            warnings.append(f"joint(s) that never move (< {opts.still_tol_deg:g}° over the frames used): "
                            f"{_names(still)}; lengths and offsets next to them rest on the priors")
        if und_len:
            warnings.append(f"segment length(s) the trial does not determine (data-only σ > "
                            f"{opts.undetermined_tol * 1e3:g} mm), held by the priors: {_names(und_len)}")
        if und_off:
            warnings.append(f"marker offset(s) the trial does not determine (data-only σ > "
                            f"{opts.undetermined_tol * 1e3:g} mm), held by the priors: {_names(und_off)}")
    return warnings


def _report(trajectories: Trajectories, model: CalibrationModel, subject: Skeleton, opts: CalibrationOptions,
            sol, static: bool, median: bool, frames: np.ndarray, s_uniform: float, source: str,
            present: list[str], ignored: list[str], absent: list[str], scale: np.ndarray, offsets: np.ndarray,
            prior_offsets: np.ndarray, sd: _Identifiability, err: np.ndarray, rms: float,
            per_marker: np.ndarray, per_frame: np.ndarray, still: list[str], posture_section: dict | None,
            warnings: list[str], K: int) -> dict:
    """The calibration report (JSON-ready; lengths in m, errors and σ in mm)."""
    sk = model.skeleton
    names = model.marker_set.names
    M = len(names)
    len_post, len_data, off_post, off_data = sd.len_post, sd.len_data, sd.off_post, sd.off_data
    und_len, und_off = sd.undetermined_lengths, sd.undetermined_offsets
    lengths = np.linalg.norm(subject.offsets[model.length_joints], axis=1)
    return {
        "trial": {"frames": trajectories.n_frames, "rate": trajectories.rate,
                  "source_units": trajectories.source_units, "source_up": trajectories.source_up,
                  "markers_used": present, "markers_ignored": ignored, "markers_absent": absent},
        "static": bool(static),
        "frames_used": "median of all frames" if median else [int(f) for f in frames],
        "uniform_scale": s_uniform,
        "initial_poses": source,
        "scales": {n: float(v) for n, v in zip(model.length_names, scale)},
        "lengths_m": {n: float(v) for n, v in zip(model.length_names, lengths)},
        "length_sd_mm": {n: _finite_mm(v) for n, v in zip(model.length_names, len_post)},
        "length_sd_data_mm": {n: _finite_mm(v) for n, v in zip(model.length_names, len_data)},
        "offset_sd_mm": {n: _finite_mm(v) for n, v in zip(names, off_post)},
        "offset_sd_data_mm": {n: _finite_mm(v) for n, v in zip(names, off_data)},
        "offset_change_mm": {n: float(1e3 * np.linalg.norm(offsets[m] - prior_offsets[m]))
                             for m, n in enumerate(names)},
        "residuals": {
            "rms_mm": 1e3 * rms,
            "max_mm": float(1e3 * np.nanmax(err)) if np.isfinite(err).any() else None,
            "per_marker_rms_mm": {n: _finite_mm(v) for n, v in zip(names, per_marker)},
            "per_frame_rms_mm": [_finite_mm(v) for v in per_frame],
        },
        "undetermined": {"lengths": und_len, "offsets": und_off, "still_joints": still},
        "reference_posture": posture_section,
        "solver": {"method": opts.solver, "status": sol.status, "iterations": sol.iterations,
                   "seconds": sol.seconds, "converged": sol.converged, "cost": sol.cost,
                   "unknowns": int(K * sk.n_dofs + model.n_scales + 3 * M)},
        "options": dict(_options_dict(opts).items()),
        "warnings": list(warnings),
    }


def _rows(Y_all: np.ndarray, rate: float, opts: CalibrationOptions, frames: np.ndarray | None, median: bool,
          tracked: np.ndarray | None, sk: Skeleton, warnings: list[str]):
    """The rows of the joint problem: ``(Y (K, M, 3), source row of each, frames, reference frames,
    posture)``. A static trial is its median posture; otherwise the chosen frames (by the tracked poses
    where there are some) and every frame where the calibration posture is held. ``warnings`` grows."""
    ref_frames = None
    posture = opts.reference_posture  # None below if the trial offers no frames where it is held
    if median:
        with quiet_nan():
            Y = np.nanmedian(Y_all, axis=0)[None]
        rows_src = np.array([0])
    else:
        if opts.frames is None:
            frames = select_frames(Y_all, opts.n_frames, poses=tracked, skeleton=sk)
        if posture is not None:
            ref_frames = posture.frames
            if ref_frames is None:
                start, stop = still_start(Y_all, rate)
                if (stop - start) / rate < MIN_HOLD_SECONDS:
                    warnings.append(
                        f"the trial does not start standing still (still for {stop - start} frame(s), "
                        f"< {MIN_HOLD_SECONDS:g} s), so the calibration posture was not used; joints whose "
                        "zero the markers cannot fix rest on the offset priors. Give the frames where the "
                        "subject holds it (--reference-frames) or --posture none")
                    posture = None
                else:
                    ref_frames = choose_reference_frames(Y_all, rate)
            elif max(ref_frames) >= Y_all.shape[0]:
                raise SpecificationError(f"reference posture frame {max(ref_frames)} is beyond the trial's "
                                         f"{Y_all.shape[0]} frames")
        if posture is not None:
            ref_frames = np.asarray(sorted({int(f) for f in ref_frames}), dtype=int)
            # every held frame is a row of its own: each adds its markers and the posture, so marker
            # noise averages out of the joint zeros the posture fixes (one median row pins them less)
            frames = np.union1d(frames, ref_frames).astype(int)
        Y = Y_all[frames]
        rows_src = frames
    return Y, rows_src, frames, ref_frames, posture


def _starting_poses(tracked: np.ndarray | None, rows_src: np.ndarray, start_sk: Skeleton, start_ms: MarkerSet,
                    W: np.ndarray, wm: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, str, np.ndarray | None]:
    """Starting poses ``(K, D)`` of the rows, where they came from, and the tracking (gaps filled)."""
    if tracked is not None and not np.all(np.isfinite(tracked[rows_src])):
        # frames the subsampled tracking skipped: start them from the nearest tracked frame
        # (re-seeded below), rather than dropping the tracking for all of them
        done = np.flatnonzero(np.isfinite(tracked).all(axis=1))
        if done.size == 0:
            tracked = None
        else:
            tracked = tracked.copy()
            for f in rows_src[~np.isfinite(tracked[rows_src]).all(axis=1)]:
                tracked[f] = tracked[done[np.argmin(np.abs(done - f))]]
    if tracked is not None:
        source = "retarget.ik, tracking the trial"
        q0 = tracked[rows_src]
        q0, _ = reseed_frames(start_sk, start_ms.joints, start_ms.offsets, W, Y, q0)
    else:
        source = "own damped least squares"
        q0 = fit_poses(start_sk, start_ms.joints, start_ms.offsets, wm, Y)
    return q0, source, tracked


def calibrate(trajectories: Trajectories, marker_set: MarkerSet, *,
              options: CalibrationOptions = CalibrationOptions()) -> CalibrationResult:
    """Fit the segment lengths and marker offsets of ``marker_set.skeleton`` to a trial.

    Parameters
    ----------
    trajectories : Trajectories
        A static pose or a range-of-motion trial, metres, Z up. Markers it has that the marker set
        does not are ignored; markers of the set it lacks keep their (scaled) nominal placement.
    marker_set : MarkerSet
        The template: skeleton, and for each marker its joint, nominal offset and weight.
    options : CalibrationOptions

    Returns
    -------
    CalibrationResult
    """
    opts = options
    say = opts.progress or (lambda _msg: None)
    sk = marker_set.skeleton
    names = marker_set.names
    present, absent, ignored, Y_all, warnings = _trial_markers(trajectories, marker_set)

    model = CalibrationModel(sk, marker_set)
    template_height = opts.template_height or _template_height(marker_set)
    if opts.height is not None:
        s_uniform = opts.height / template_height
    else:
        s_uniform = estimate_uniform_scale(Y_all, marker_set)
    s_uniform = float(np.clip(s_uniform, 0.3, 3.0))
    say(f"uniform starting scale {s_uniform:.3f} ({'from the given height' if opts.height else 'from the markers'}"
        f"; template {template_height:.2f} m -> subject {s_uniform * template_height:.2f} m)")

    static = is_static(Y_all) if opts.static is None else bool(opts.static)
    median = static and opts.frames is None
    if opts.frames is not None:
        frames = np.asarray(sorted({int(f) for f in opts.frames}), dtype=int)
        if frames.size == 0 or frames.min() < 0 or frames.max() >= trajectories.n_frames:
            raise SpecificationError(f"frames must be indices in [0, {trajectories.n_frames}), got {list(opts.frames)}")
    elif median:
        frames = np.array([trajectories.n_frames // 2])
    else:
        frames = None
    positive = marker_set.weights[marker_set.weights > 0]
    wm = marker_set.weights / (float(positive.mean()) if positive.size else 1.0)

    # starting poses on the uniformly scaled template: track the trial with retarget.ik (and choose
    # the frames in joint space from that tracking), else choose in marker space and solve them here
    t0 = time.perf_counter()
    start_sk = model.scaled_skeleton(np.full(model.n_scales, s_uniform))
    start_ms = MarkerSet(start_sk, tuple(
        MarkerSpec(m.name, m.joint, tuple(np.asarray(m.offset) * s_uniform), m.weight) for m in marker_set.markers))
    tracked = None
    if opts.initial_poses in ("auto", "ik"):
        if median:
            with quiet_nan():
                Y_med = np.nanmedian(Y_all, axis=0)[None]
            tracked = track_trial(start_ms, Trajectories(names, Y_med, trajectories.rate), log=say)
        else:
            tracked = track_trial(start_ms, Trajectories(names, Y_all, trajectories.rate), log=say)
        if tracked is None and opts.initial_poses == "ik":
            warnings.append("retarget.ik is not available; starting poses from the built-in solver")
    Y, rows_src, frames, ref_frames, posture = _rows(Y_all, trajectories.rate, opts, frames, median, tracked, sk,
                                                     warnings)
    K, M = Y.shape[:2]
    vis = np.isfinite(Y[..., 0])
    W = vis * wm[None]
    q0, source, tracked = _starting_poses(tracked, rows_src, start_sk, start_ms, W, wm, Y)
    say(f"{'static trial: median posture' if median else f'{K} frames'} of {trajectories.n_frames}"
        f"{' chosen in joint space' if tracked is not None and not median and opts.frames is None else ''}; "
        f"{len(present)} of {M} markers in the trial")
    say(f"starting poses ({source}) in {time.perf_counter() - t0:.1f} s")

    say(f"solving the joint problem: {K * sk.n_dofs} pose, {model.n_scales} length and {3 * M} offset unknowns")
    pb = _joint_problem(model, Y, W, s_uniform, marker_set.offsets, opts)
    ref_rows = None
    if posture is not None:
        ref_rows = np.array([0]) if median else np.searchsorted(frames, ref_frames)
        ref_where = "the median posture" if median else f"frame(s) {_names([str(f) for f in ref_frames])}"
        pb = pb._replace(posture=posture_terms(sk, posture, K, ref_rows))
        say(f"reference posture at {ref_where}: {len(posture.values)} DOF(s) held near their "
            f"stated values, {len(posture.level)} direction(s) level")
    theta0 = np.concatenate([np.full(model.n_scales, s_uniform), (marker_set.offsets * s_uniform).ravel()])
    solve = solve_joint_ipopt if opts.solver == "ipopt" else solve_joint
    first = {"max_iter": min(15, opts.max_iter)} | ({} if opts.solver == "ipopt" else {"tol": 1e-4})
    # a short first solve; then frames stuck in a local minimum (an arm folded the wrong way) are
    # re-seeded on the geometry found so far, from the frames that fit; then the full solve
    sol = solve(model, pb, q0, theta0, **first)
    for _round in range(2):
        sk_now = model.scaled_skeleton(sol.theta[:model.n_scales])
        off_now = sol.theta[model.n_scales:].reshape(M, 3)
        q_new, improved = reseed_frames(sk_now, marker_set.joints, off_now, W, Y, sol.q, retry_rms=3 * opts.noise)
        if improved.size == 0:
            break
        say(f"re-seeded {improved.size} frame(s) stuck in a local minimum")
        sol = solve(model, pb, q_new, sol.theta, **first)
    sol = solve(model, pb, sol.q, sol.theta, max_iter=opts.max_iter)
    say(f"{opts.solver}: {sol.status} after {sol.iterations} iterations, {sol.seconds:.1f} s")
    if not sol.converged:
        warnings.append(f"the solver stopped without converging ({sol.status}); the result may be poor")
    q = sol.q
    scale, offsets = sol.theta[:model.n_scales], sol.theta[model.n_scales:].reshape(M, 3).copy()
    B = model.body_scale_matrix()
    body_scales = B @ scale
    unseen = ~vis.any(axis=0)
    prior_offsets = marker_set.offsets * body_scales[marker_set.joints][:, None]
    offsets[unseen] = prior_offsets[unseen]
    subject = model.scaled_skeleton(scale, name=sk.name)
    subject_ms = MarkerSet(subject, tuple(
        MarkerSpec(m.name, m.joint, tuple(o), m.weight) for m, o in zip(marker_set.markers, offsets)))

    # residuals at the frames used
    x = model.marker_positions(q, scale, offsets)
    err = np.linalg.norm(x - Y, axis=-1)  # (K, M) NaN at gaps
    with quiet_nan():
        per_marker = np.sqrt(np.nanmean(err ** 2, axis=0))
        per_frame = np.sqrt(np.nanmean(err ** 2, axis=1))
        rms = float(np.sqrt(np.nanmean(err[vis] ** 2)))

    sd = _identifiability(model, pb, W, q, scale, offsets, rms, unseen, static, opts, ref_rows)
    und_len, und_off, by_posture = sd.undetermined_lengths, sd.undetermined_offsets, sd.fixed_by_posture

    structural = _structural_gaps(sk, marker_set, vis.any(axis=0))
    still = _still_joints(sk, q, opts.still_tol_deg)
    warnings.extend(_determination_warnings(static, still, und_len, und_off, opts))
    posture_section = None
    if ref_rows is not None:
        posture_section = posture_report(sk, posture, q[ref_rows],
                                         "median posture" if median else [int(f) for f in ref_frames])
        posture_section["offsets_fixed_by_posture"] = by_posture
        if posture_section["max_deviation_deg"] > 3 * posture_section["sigma_deg"]:
            warnings.append(
                f"the subject was not in the stated reference posture at {ref_where}: "
                f"{posture_section['max_deviation_dof']} is {posture_section['max_deviation_deg']:.1f}° from it "
                f"(σ {posture_section['sigma_deg']:g}°); check the frames (--reference-frames) or the posture")
    warnings.extend(structural)

    report = _report(trajectories, model, subject, opts, sol, static, median, frames, s_uniform, source,
                     present, ignored, absent, scale, offsets, prior_offsets, sd, err, rms, per_marker,
                     per_frame, still, posture_section, warnings, K)
    say(f"calibration residual RMS {1e3 * rms:.1f} mm; {len(und_len)} length(s), {len(und_off)} offset(s) "
        "undetermined")
    return CalibrationResult(subject, subject_ms, report, warnings, q, frames, body_scales)


# --- helpers for the report ---------------------------------------------------------------------
def _names(items: Sequence[str], limit: int = 12) -> str:
    """A readable list: the first ``limit`` names, then how many in all."""
    items = list(items)
    if not items:
        return "none"
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f", … ({len(items)} in all)"


def _finite_mm(v: float) -> float | None:
    v = float(v)
    return 1e3 * v if math.isfinite(v) and v < 1e3 else None


def _options_dict(opts: CalibrationOptions) -> dict:
    out = {}
    for k in ("n_frames", "static", "height", "template_height", "noise", "offset_prior", "scale_prior", "scale_bounds",
              "offset_bound", "symmetry", "chain_prior", "spine_coupling", "pose_prior", "undetermined_tol", "still_tol_deg", "max_iter",
              "solver", "initial_poses"):
        v = getattr(opts, k)
        out[k] = list(v) if isinstance(v, tuple) else v
    out["frames"] = None if opts.frames is None else [int(f) for f in opts.frames]
    return out


def _template_height(marker_set: MarkerSet) -> float:
    """Vertical extent (m) of the template's markers in its zero pose."""
    x = marker_set.positions(marker_set.skeleton.zero_pose())[0]
    return float(np.ptp(x[:, 2])) if len(x) else 1.0


def _structural_gaps(sk: Skeleton, ms: MarkerSet, seen: np.ndarray) -> list[str]:
    """Warnings from counting markers: segments and DOFs no seen marker can inform."""
    count = np.bincount(ms.joints[seen], minlength=sk.n_joints)
    below = sk.ancestors[:, :].T.astype(int) @ count  # markers on each joint's subtree
    out = []
    blind_dofs = [sk.joint_names[j] for j in range(sk.n_joints) if sk.joint_dofs[j] and below[j] == 0]
    if blind_dofs:
        out.append(f"no marker on or beyond joint(s) {', '.join(blind_dofs)}: their DOFs and the lengths of "
                   "the segments that end there are not observed (kept at the prior / zero)")
    return out


# --- writing the subject -------------------------------------------------------------------------
def subject_rig_dict(result: CalibrationResult, *, sites=(), description: str = "",
                     meta: dict | None = None, template_meta: dict | None = None) -> dict:
    """The subject as a rig JSON structure (:func:`mocap.rigs.rig_to_dict`), sites scaled with their bodies.

    The calibration's residuals, scales and warnings go in ``meta["calibration"]``.
    """
    sk = result.skeleton
    scaled_sites = tuple(Site(s.name, s.joint, tuple(np.asarray(s.offset, float) *
                                                    result.body_scales[sk.joint_index(s.joint)]))
                         for s in sites)
    rep = result.report
    calib = {
        "residual_rms_mm": rep["residuals"]["rms_mm"],
        "residual_max_mm": rep["residuals"]["max_mm"],
        "per_marker_rms_mm": rep["residuals"]["per_marker_rms_mm"],
        "uniform_scale": rep["uniform_scale"],
        "scales": rep["scales"],
        "static": rep["static"],
        "frames_used": rep["frames_used"],
        "undetermined": rep["undetermined"],
        "warnings": list(result.warnings),
    }
    m = dict(meta or {})
    m["calibration"] = calib
    d = rig_to_dict(sk, result.marker_set, scaled_sites, description=description or
                    f"{sk.name} calibrated by retarget calibrate", meta=m)
    for key in ("rest_pose", "forward", "calibration_postures", "calibration_posture"):
        if template_meta and template_meta.get(key):
            d[key] = template_meta[key]
    return d


def save_subject(result: CalibrationResult, path, *, sites=(), description: str = "", meta: dict | None = None,
                 template_meta: dict | None = None) -> None:
    """Write the subject rig JSON atomically (loadable by :func:`mocap.rigs.rig_from_file`)."""
    d = subject_rig_dict(result, sites=sites, description=description, meta=meta, template_meta=template_meta)
    atomic_write_text(path, json.dumps(d, indent=1, allow_nan=False) + "\n")
