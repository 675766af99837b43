"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"


@pytest.fixture(scope="session")
def dirty_walk():
    """A 3 s synthetic walk at 120 Hz with σ 2 mm noise, 10 % gaps, 3 swaps and 12 spikes, and its truth."""
    from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize

    spec = CaptureSpec(motion=MotionSpec("walk", seconds=3.0),
                       artifacts=ArtifactSpec(noise_mm=2.0, gap_fraction=0.10, long_gap_share=0.3,
                                              long_gap_seconds=(0.5, 1.0), swaps=3, spikes=12))
    return synthesize(spec, rng=3)


@pytest.fixture(scope="session")
def cleaned_walk(dirty_walk):
    """:func:`mocap.clean.clean_trajectories` of ``dirty_walk`` with its true marker set and poses."""
    from mocap.clean import clean_trajectories

    traj, truth = dirty_walk
    return clean_trajectories(traj, marker_set=truth.subject().markers, q=truth.q)
