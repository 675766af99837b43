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

import time
from typing import Any

import numpy as np

from mocap.errors import SpecificationError
from mocap.frame_guess import upright_problem
from mocap.markers import MarkerSet, MarkerSpec, Trajectories
from mocap.skeleton import Skeleton
from retarget.calibration.frames import (
    estimate_uniform_scale,
    is_static,
    quiet_nan,
    select_frames,
)
from retarget.calibration.joint_solver import JointProblem, solve_joint, solve_joint_ipopt
from retarget.calibration.model import CalibrationModel
from retarget.calibration.options import MIN_HOLD_SECONDS, CalibrationOptions, CalibrationResult
from retarget.calibration.poses import fit_poses, reseed_frames, track_trial
from retarget.calibration.posture import (
    choose_reference_frames,
    posture_report,
    posture_terms,
    still_start,
)
from retarget.calibration.report import (
    calibration_report,
    determination_warnings,
    identifiability,
    name_list,
    still_joints,
    structural_gaps,
)
from retarget.ik.matching import match_marker_names

__all__ = ["calibrate"]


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
        index_pairs = pairs()
        A = np.zeros((len(index_pairs), P))
        for r, (i, k) in enumerate(index_pairs):
            A[r, i], A[r, k] = 1.0, -1.0
        rows_A.append(A / (sigma * s_uniform))
        rows_b.append(np.zeros(len(index_pairs)))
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
    match = match_marker_names(trajectories.names, names, source="the trial")
    problem = upright_problem(trajectories.positions, trajectories.names, read_up=trajectories.source_up)
    if problem is not None:  # a calibration on a figure lying on its side fits garbage with a 200 mm residual
        raise SpecificationError(f"the trial: {problem}")
    present = list(match.matched)
    warnings: list[str] = []
    absent = list(match.missing)
    if absent:
        warnings.append(f"{len(absent)} marker(s) of the set are not in the trial and keep their nominal "
                        f"placement: {', '.join(absent)}")
    if match.renamed:
        warnings.append("trial labels matched after normalisation: "
                        + ", ".join(f"{a} -> {b}" for a, b in match.renamed.items()))
    ignored = list(match.unknown)
    Y_all = np.full((trajectories.n_frames, len(names), 3), np.nan)
    for m, col in enumerate(match.indices):
        if col >= 0:
            Y_all[:, m] = trajectories.positions[:, col]
    never = [names[m] for m in range(len(names))
             if match.indices[m] >= 0 and not np.isfinite(Y_all[:, m, 0]).any()]
    if never:
        warnings.append(f"marker(s) never seen in the trial keep their nominal placement: {', '.join(never)}")
    return present, absent, ignored, Y_all, warnings


def _rows(Y_all: np.ndarray, rate: float, opts: CalibrationOptions, frames: np.ndarray | None, median: bool,
          tracked: np.ndarray | None, sk: Skeleton, warnings: list[str]):
    """The rows of the joint problem: ``(Y (K, M, 3), source row of each, frames, reference frames,
    posture)``. A static trial is its median posture; otherwise the chosen frames (by the tracked poses
    where there are some) and every frame where the calibration posture is held. ``warnings`` grows."""
    ref_frames: np.ndarray | None = None
    posture = opts.reference_posture  # None below if the trial offers no frames where it is held
    if median:
        with quiet_nan():
            Y = np.nanmedian(Y_all, axis=0)[None]
        rows_src = np.array([0])
    else:
        if frames is None:  # not given by opts.frames
            frames = select_frames(Y_all, opts.n_frames, poses=tracked, skeleton=sk)
        held: tuple[int, ...] | None = None
        if posture is not None:
            held = posture.frames
            if held is None:
                start, stop = still_start(Y_all, rate)
                if (stop - start) / rate < MIN_HOLD_SECONDS:
                    warnings.append(
                        f"the trial does not start standing still (still for {stop - start} frame(s), "
                        f"< {MIN_HOLD_SECONDS:g} s), so the calibration posture was not used; joints whose "
                        "zero the markers cannot fix rest on the offset priors. Give the frames where the "
                        "subject holds it (--reference-frames) or --posture none")
                    posture = None
                else:
                    held = tuple(int(f) for f in choose_reference_frames(Y_all, rate))
            elif max(held) >= Y_all.shape[0]:
                raise SpecificationError(f"reference posture frame {max(held)} is beyond the trial's "
                                         f"{Y_all.shape[0]} frames")
        if posture is not None and held is not None:
            ref_frames = np.asarray(sorted({int(f) for f in held}), dtype=int)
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


#: The final solve stops when the cost (½ χ², residuals in units of the noise σ) falls by less than
#: this fraction twice in a row: ~10⁻³ in χ² for a trial's ~10³, far below a parameter change of 0.1 σ
#: (Δχ² = 0.01). At 10⁻⁹ the solver crawled on for 42-81 iterations, 12-22 s of a 20 s ROM's 18-29 s, and
#: moved lengths and offsets by less than 0.05 mm against the truth (5 seeds).
FINAL_RELATIVE_DECREASE = 1e-6


def _solve_with_reseeding(model: CalibrationModel, pb: JointProblem, q0: np.ndarray, theta0: np.ndarray,
                          W: np.ndarray, Y: np.ndarray, opts: CalibrationOptions, say):
    """A short first solve; then frames stuck in a local minimum (an arm folded the wrong way) are
    re-seeded on the geometry found so far, from the frames that fit; then the full solve."""
    marker_set = model.marker_set
    M = marker_set.n_markers
    solve = solve_joint_ipopt if opts.solver == "ipopt" else solve_joint
    first: dict[str, Any] = {"max_iter": min(15, opts.max_iter)} | ({} if opts.solver == "ipopt" else {"tol": 1e-4})
    sol = solve(model, pb, q0, theta0, **first)
    for _round in range(2):
        sk_now = model.scaled_skeleton(sol.theta[:model.n_scales])
        off_now = sol.theta[model.n_scales:].reshape(M, 3)
        q_new, improved = reseed_frames(sk_now, marker_set.joints, off_now, W, Y, sol.q, retry_rms=3 * opts.noise)
        if improved.size == 0:
            break
        say(f"re-seeded {improved.size} frame(s) stuck in a local minimum")
        sol = solve(model, pb, q_new, sol.theta, **first)
    final: dict[str, Any] = {} if opts.solver == "ipopt" else {"tol": FINAL_RELATIVE_DECREASE}
    return solve(model, pb, sol.q, sol.theta, max_iter=opts.max_iter, **final)


def _residuals(model: CalibrationModel, q: np.ndarray, scale: np.ndarray, offsets: np.ndarray, Y: np.ndarray,
               vis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Marker errors at the frames used: ``(err (K, M) NaN at gaps, per-marker RMS, per-frame RMS,
    overall RMS)``, metres."""
    x = model.marker_positions(q, scale, offsets)
    err = np.linalg.norm(x - Y, axis=-1)
    with quiet_nan():
        per_marker = np.sqrt(np.nanmean(err ** 2, axis=0))
        per_frame = np.sqrt(np.nanmean(err ** 2, axis=1))
        rms = float(np.sqrt(np.nanmean(err[vis] ** 2)))
    return err, per_marker, per_frame, rms


def _posture_section(sk: Skeleton, posture, q_held: np.ndarray, where: str, by_posture: list[str],
                     warnings: list[str], frames_text) -> dict:
    """The report's reference-posture section; warns (into ``warnings``) when the subject was > 3σ off."""
    section = posture_report(sk, posture, q_held, frames_text)
    section["offsets_fixed_by_posture"] = by_posture
    if section["max_deviation_deg"] > 3 * section["sigma_deg"]:
        warnings.append(
            f"the subject was not in the stated reference posture at {where}: "
            f"{section['max_deviation_dof']} is {section['max_deviation_deg']:.1f}° from it "
            f"(σ {section['sigma_deg']:g}°); check the frames (--reference-frames) or the posture")
    return section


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
        ref_where = "the median posture" if median else f"frame(s) {name_list([str(f) for f in ref_frames])}"
        pb = pb._replace(posture=posture_terms(sk, posture, K, ref_rows))
        say(f"reference posture at {ref_where}: {len(posture.values)} DOF(s) held near their "
            f"stated values, {len(posture.level)} direction(s) level")
    theta0 = np.concatenate([np.full(model.n_scales, s_uniform), (marker_set.offsets * s_uniform).ravel()])
    sol = _solve_with_reseeding(model, pb, q0, theta0, W, Y, opts, say)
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

    err, per_marker, per_frame, rms = _residuals(model, q, scale, offsets, Y, vis)
    sd = identifiability(model, pb, W, q, scale, offsets, rms, unseen, static, opts, ref_rows)
    und_len, und_off, by_posture = sd.undetermined_lengths, sd.undetermined_offsets, sd.fixed_by_posture

    structural = structural_gaps(sk, marker_set, vis.any(axis=0))
    still = still_joints(sk, q, opts.still_tol_deg)
    warnings.extend(determination_warnings(static, still, und_len, und_off, opts))
    posture_section = None
    if ref_rows is not None:
        posture_section = _posture_section(sk, posture, q[ref_rows], ref_where, by_posture, warnings,
                                           "median posture" if median else [int(f) for f in ref_frames])
    warnings.extend(structural)

    report = calibration_report(trajectories, model, subject, opts, sol, static, median, frames, s_uniform, source,
                     present, ignored, absent, scale, offsets, prior_offsets, sd, err, rms, per_marker,
                     per_frame, still, posture_section, warnings, K)
    say(f"calibration residual RMS {1e3 * rms:.1f} mm; {len(und_len)} length(s), {len(und_off)} offset(s) "
        "undetermined")
    return CalibrationResult(subject, subject_ms, report, warnings, q, frames, body_scales)


def _template_height(marker_set: MarkerSet) -> float:
    """Vertical extent (m) of the template's markers in its zero pose."""
    x = marker_set.positions(marker_set.skeleton.zero_pose())[0]
    return float(np.ptp(x[:, 2])) if len(x) else 1.0


