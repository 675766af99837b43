"""How a calibration runs (:class:`CalibrationOptions`) and what it returns (:class:`CalibrationResult`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton
from retarget.calibration.posture import ReferencePosture

__all__ = ["MIN_HOLD_SECONDS", "CalibrationOptions", "CalibrationResult"]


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
            raise SpecificationError("reference_posture must be a ReferencePosture, "
                                     f"got {type(self.reference_posture).__name__}")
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
