"""What a marker-IK solve returns: per-frame poses, residuals and status (:class:`IKResult`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mocap.motion import Motion
from retarget.ik.matching import MarkerMatch
from retarget.ik.options import IKOptions
from retarget.ik.report import build_report
from retarget.ik.status import FAILED, STATUS_NAMES, TOO_FEW_MARKERS
from retarget.metrics import marker_max, marker_rms

__all__ = ["FrameSolution", "IKResult"]


class FrameSolution(NamedTuple):
    """One frame: ``q (D,)``, ``distances (M,)`` metres (NaN where unused), ``iterations``, ``status``."""

    q: np.ndarray
    distances: np.ndarray
    iterations: int
    status: str


@dataclass(frozen=True, eq=False)
class IKResult:
    """What :meth:`MarkerIK.solve` found.

    Attributes
    ----------
    motion : Motion, the fitted poses at the capture's rate
    residuals : ndarray (F, M), metres: distance of each model marker from its measurement,
        recomputed with numpy FK from the returned poses (not the solver's own numbers); NaN where a
        marker is missing in that frame, not in the capture, or has weight 0 in the marker set
    iterations : ndarray (F,) int
    status : ndarray (F,) str, one of :data:`STATUS_NAMES`
    reinitialised : ndarray (F,) bool, frames started from the rigid fit of the root
    marker_names : names of the M columns of ``residuals`` (the marker set's order)
    match : MarkerMatch
    options : IKOptions
    seconds : float, wall time of the solve (not counting the one-off build/compile)
    solver : dict, what ran (method, loss, compiled, library, build seconds, …)
    """

    motion: Motion
    residuals: np.ndarray
    iterations: np.ndarray
    status: np.ndarray
    reinitialised: np.ndarray
    marker_names: tuple[str, ...]
    match: MarkerMatch
    options: IKOptions
    seconds: float
    solver: dict

    @property
    def q(self) -> np.ndarray:
        """``(F, D)`` radians / metres."""
        return self.motion.q

    @property
    def n_frames(self) -> int:
        return self.motion.n_frames

    @property
    def marker_rms(self) -> np.ndarray:
        """``(F,)`` metres."""
        return marker_rms(self.residuals)

    @property
    def marker_max(self) -> np.ndarray:
        """``(F,)`` metres."""
        return marker_max(self.residuals)

    @property
    def frames_per_second(self) -> float:
        return self.n_frames / self.seconds if self.seconds > 0 else math.inf

    def failing_frames(self) -> np.ndarray:
        """Frames whose RMS or max marker error exceeds the thresholds, or that were not solved."""
        bad = (np.nan_to_num(self.marker_rms) > self.options.rms_threshold) | (
            np.nan_to_num(self.marker_max) > self.options.max_threshold)
        bad |= np.isin(self.status, [STATUS_NAMES[TOO_FEW_MARKERS], STATUS_NAMES[FAILED]])
        return np.flatnonzero(bad)

    def report(self) -> dict:
        """A JSON-ready summary (see :func:`retarget.ik.report.build_report`)."""
        return build_report(self)

