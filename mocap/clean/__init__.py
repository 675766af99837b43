"""Cleaning a capture before fitting: spikes, label swaps, zero/frozen samples; bounded, reported gap fills.

``clean_trajectories(traj, marker_set=…, q=…, options=CleanOptions()) -> CleanResult`` is the
entry point; the detectors and fills are pure functions on ``(F, M, 3)`` arrays in their own
modules. See ``docs/clean.md``.
"""

from mocap.clean.clean import clean_trajectories
from mocap.clean.fill_kinematic import kinematic_fill, model_positions
from mocap.clean.fill_rigid import kabsch, rigid_fill
from mocap.clean.fill_spline import spline_fill
from mocap.clean.options import FILL_METHODS, CleanOptions
from mocap.clean.report import REPORT_VERSION
from mocap.clean.result import METHODS, CleanEvent, CleanResult
from mocap.clean.segments import (
    distance_statistics,
    segments_from_marker_set,
    segments_from_rigidity,
)
from mocap.clean.spikes import detect_spikes, noise_sigma
from mocap.clean.swaps import SwapEvent, detect_swaps
from mocap.clean.write import write_cleaned, write_report

__all__ = [
    "FILL_METHODS",
    "METHODS",
    "REPORT_VERSION",
    "CleanEvent",
    "CleanOptions",
    "CleanResult",
    "SwapEvent",
    "clean_trajectories",
    "detect_spikes",
    "detect_swaps",
    "distance_statistics",
    "kabsch",
    "kinematic_fill",
    "model_positions",
    "noise_sigma",
    "rigid_fill",
    "segments_from_marker_set",
    "segments_from_rigidity",
    "spline_fill",
    "write_cleaned",
    "write_report",
]
