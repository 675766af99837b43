"""The calibration report: what the trial determines (standard deviations from the information matrix),
what it leaves to the priors, the warnings a user must read, and the JSON-ready report."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mocap.markers import MarkerSet, Trajectories
from mocap.skeleton import Skeleton
from retarget.calibration.joint_solver import JointProblem
from retarget.calibration.model import CalibrationModel, parameter_sd, shape_information
from retarget.calibration.options import CalibrationOptions
from retarget.calibration.posture import posture_cost

__all__ = ["Identifiability", "calibration_report", "determination_warnings", "finite_mm", "identifiability",
           "name_list", "still_joints", "structural_gaps"]


class Identifiability(NamedTuple):
    """Standard deviations of lengths (m) and offsets (m, largest axis) — from the data alone and with
    the priors — and what the trial leaves undetermined."""

    len_data: np.ndarray
    len_post: np.ndarray
    off_data: np.ndarray
    off_post: np.ndarray
    undetermined_lengths: list[str]
    undetermined_offsets: list[str]
    fixed_by_posture: list[str]


def identifiability(model: CalibrationModel, pb: JointProblem, W: np.ndarray, q: np.ndarray,
                     scale: np.ndarray, offsets: np.ndarray, rms: float, unseen: np.ndarray, static: bool,
                     opts: CalibrationOptions, ref_rows: np.ndarray | None) -> Identifiability:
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
    if ref_rows is not None and pb.posture is not None:  # posture terms come with the reference rows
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
    return Identifiability(len_data, len_post, off_data, off_post, und_len, und_off, by_posture)


def still_joints(sk: Skeleton, q: np.ndarray, tol_deg: float) -> list[str]:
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


def determination_warnings(static: bool, still: list[str], und_len: list[str], und_off: list[str],
                            opts: CalibrationOptions) -> list[str]:
    """What a user must know about the lengths and offsets the trial cannot determine."""
    warnings: list[str] = []
    if static:
        warnings.append(
            "static trial: one posture cannot separate a segment's length from where its markers sit along "
            "it, nor locate joint centres functionally; lengths and offsets come from the markers' spread "
            "through the marker set's nominal placements (scaled with each segment), so they are as good "
            "as those placements. Not informed even that way (held at the uniform scale / nominal offset): "
            f"lengths {name_list(und_len)}; offsets {name_list(und_off)}. Calibrate from a range-of-motion trial "
            "(every joint moved) to determine them.")
    else:
        if still:
            warnings.append(f"joint(s) that never move (< {opts.still_tol_deg:g}° over the frames used): "
                            f"{name_list(still)}; lengths and offsets next to them rest on the priors")
        if und_len:
            warnings.append(f"segment length(s) the trial does not determine (data-only σ > "
                            f"{opts.undetermined_tol * 1e3:g} mm), held by the priors: {name_list(und_len)}")
        if und_off:
            warnings.append(f"marker offset(s) the trial does not determine (data-only σ > "
                            f"{opts.undetermined_tol * 1e3:g} mm), held by the priors: {name_list(und_off)}")
    return warnings


def calibration_report(trajectories: Trajectories, model: CalibrationModel, subject: Skeleton, opts: CalibrationOptions,
            sol, static: bool, median: bool, frames: np.ndarray, s_uniform: float, source: str,
            present: list[str], ignored: list[str], absent: list[str], scale: np.ndarray, offsets: np.ndarray,
            prior_offsets: np.ndarray, sd: Identifiability, err: np.ndarray, rms: float,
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
        "length_sd_mm": {n: finite_mm(v) for n, v in zip(model.length_names, len_post)},
        "length_sd_data_mm": {n: finite_mm(v) for n, v in zip(model.length_names, len_data)},
        "offset_sd_mm": {n: finite_mm(v) for n, v in zip(names, off_post)},
        "offset_sd_data_mm": {n: finite_mm(v) for n, v in zip(names, off_data)},
        "offset_change_mm": {n: float(1e3 * np.linalg.norm(offsets[m] - prior_offsets[m]))
                             for m, n in enumerate(names)},
        "residuals": {
            "rms_mm": 1e3 * rms,
            "max_mm": float(1e3 * np.nanmax(err)) if np.isfinite(err).any() else None,
            "per_marker_rms_mm": {n: finite_mm(v) for n, v in zip(names, per_marker)},
            "per_frame_rms_mm": [finite_mm(v) for v in per_frame],
        },
        "undetermined": {"lengths": und_len, "offsets": und_off, "still_joints": still},
        "reference_posture": posture_section,
        "solver": {"method": opts.solver, "status": sol.status, "iterations": sol.iterations,
                   "seconds": sol.seconds, "converged": sol.converged, "cost": sol.cost,
                   "unknowns": int(K * sk.n_dofs + model.n_scales + 3 * M)},
        "options": dict(options_dict(opts).items()),
        "warnings": list(warnings),
    }


# --- helpers for the report ---------------------------------------------------------------------
def name_list(items: Sequence[str], limit: int = 12) -> str:
    """A readable list: the first ``limit`` names, then how many in all."""
    items = list(items)
    if not items:
        return "none"
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f", … ({len(items)} in all)"


def finite_mm(v: float) -> float | None:
    v = float(v)
    return 1e3 * v if math.isfinite(v) and v < 1e3 else None


def options_dict(opts: CalibrationOptions) -> dict:
    out = {}
    for k in ("n_frames", "static", "height", "template_height", "noise", "offset_prior", "scale_prior", "scale_bounds",
              "offset_bound", "symmetry", "chain_prior", "spine_coupling", "pose_prior", "undetermined_tol",
              "still_tol_deg", "max_iter", "solver", "initial_poses"):
        v = getattr(opts, k)
        out[k] = list(v) if isinstance(v, tuple) else v
    out["frames"] = None if opts.frames is None else [int(f) for f in opts.frames]
    return out


def structural_gaps(sk: Skeleton, ms: MarkerSet, seen: np.ndarray) -> list[str]:
    """Warnings from counting markers: segments and DOFs no seen marker can inform."""
    count = np.bincount(ms.joints[seen], minlength=sk.n_joints)
    below = sk.ancestors[:, :].T.astype(int) @ count  # markers on each joint's subtree
    out = []
    blind_dofs = [sk.joint_names[j] for j in range(sk.n_joints) if sk.joint_dofs[j] and below[j] == 0]
    if blind_dofs:
        out.append(f"no marker on or beyond joint(s) {', '.join(blind_dofs)}: their DOFs and the lengths of "
                   "the segments that end there are not observed (kept at the prior / zero)")
    return out
