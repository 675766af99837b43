"""mocap.clean against synthetic truth: spikes, swaps, fills, their error estimates, the report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mocap import clean
from mocap.clean import CleanOptions, clean_trajectories, kabsch, spline_fill
from mocap.errors import SpecificationError
from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, synthesize


def test_public_names_exist():
    for name in clean.__all__:
        assert hasattr(clean, name), name


def test_options_are_validated():
    with pytest.raises(SpecificationError, match="unknown method"):
        CleanOptions(fill=("spline", "magic"))
    with pytest.raises(SpecificationError, match="three points"):
        CleanOptions(rigid_min_markers=2)
    with pytest.raises(SpecificationError, match="spike_threshold"):
        CleanOptions(spike_threshold=-1.0)


def test_kabsch_recovers_a_rigid_motion():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 4, 3))
    R = Rotation.random(5, random_state=1).as_matrix()
    t = rng.normal(size=(5, 3))
    B = np.einsum("nij,npj->npi", R, A) + t[:, None]
    R2, t2 = kabsch(A, B)
    np.testing.assert_allclose(R2, R, atol=1e-10)
    np.testing.assert_allclose(t2, t, atol=1e-10)


def test_spline_fills_a_cubic_exactly_and_never_extrapolates():
    t = np.arange(60, dtype=float)
    x = np.stack([0.001 * t**3 - 0.02 * t**2, np.sin(0 * t) + 0.5 * t, 1e-4 * t**3], axis=-1)[:, None]  # (F, 1, 3)
    present = np.ones((60, 1), dtype=bool)
    present[20:27] = False  # inside
    present[:3] = False  # at the start: no samples before it
    v, u, got = spline_fill(np.where(present[..., None], x, np.nan), present, ~present, max_frames=10)
    assert got[20:27, 0].all() and not got[:3, 0].any()
    np.testing.assert_allclose(v[20:27, 0], x[20:27, 0], atol=1e-9)
    assert np.all(np.isfinite(u[20:27, 0])) and np.all(u[20:27, 0] >= 0)
    # a gap longer than the bound stays unfilled
    _, _, got = spline_fill(np.where(present[..., None], x, np.nan), present, ~present, max_frames=6)
    assert not got.any()


def _spike_mask(result, traj):
    m = np.zeros(traj.positions.shape[:2], dtype=bool)
    for e in result.events_of("spike"):
        m[e.start, traj.index(e.markers[0])] = True
    return m


def test_cleaning_repairs_the_synthetic_walk(dirty_walk, cleaned_walk):
    traj, truth = dirty_walk
    r = cleaned_walk
    spikes = _spike_mask(r, traj)
    tp = int((spikes & truth.spike_mask).sum())
    assert tp >= 0.9 * truth.spike_mask.sum()
    assert int((spikes & ~truth.spike_mask).sum()) <= 1
    # a swapped sample is restored when it is the true marker's own measurement again
    own = truth.markers_clean + truth.soft_tissue + truth.noise
    measured = r.mask("measured")
    pos = r.trajectories.positions
    same = (np.linalg.norm(np.where(measured[..., None], pos, np.nan) - own, axis=-1) < 1e-9) | \
        (~measured & np.isnan(own[..., 0]))
    assert len(r.events_of("swap")) >= 1
    assert same[truth.swap_mask].mean() >= 0.95
    # measured samples are untouched measurements (of the right marker)
    assert (measured & ~same).sum() <= 2
    # filled samples: a method, an error estimate; the rest NaN
    filled = r.filled
    assert np.all(np.isfinite(pos[filled])) and np.all(np.isfinite(r.uncertainty[filled]))
    assert np.all(np.isnan(pos[r.mask("missing")])) and np.all(np.isnan(r.uncertainty[~filled]))
    err = np.linalg.norm(pos - truth.markers_clean, axis=-1)
    for method, bound in (("spline", 0.006), ("rigid", 0.006)):
        k = r.mask(method)
        assert k.sum() > 20, method
        assert np.sqrt(np.mean(err[k] ** 2)) < bound, method
    # the report is JSON and its counts add up
    rep = json.loads(json.dumps(r.report))
    c = rep["counts"]
    assert sum(c[m] for m in clean.METHODS) == traj.positions.shape[0] * traj.positions.shape[1]
    assert len(rep["events"]) == len(r.events)
    assert {e["kind"] for e in rep["events"]} >= {"spike", "swap"}
    assert rep["kinematic_model"] is True


def test_kinematic_fill_with_the_true_pose_is_the_truth(dirty_walk, cleaned_walk):
    traj, truth = dirty_walk
    r = cleaned_walk
    k = r.mask("kinematic")
    assert k.sum() > 0 and r.mask("missing").sum() == 0  # every marker is in the set: nothing left
    np.testing.assert_allclose(r.trajectories.positions[k], truth.markers_clean[k], atol=1e-9)
    # every missing sample, not only those the other fills left: still the truth
    ms = truth.subject().markers
    present = r.mask("measured")
    pos = np.where(present[..., None], r.trajectories.positions, np.nan)
    v, u, got = clean.kinematic_fill(pos, present, ~present, ms.skeleton, ms, truth.q, traj.names)
    assert got.sum() == (~present).sum()
    np.testing.assert_allclose(v[got], truth.markers_clean[got], atol=1e-9)
    # its error estimate is the model's misfit to the measured samples: about the noise (2 mm × √3)
    assert 0.002 < np.median(u[got]) < 0.008


def test_fill_bounds_are_kept(cleaned_walk, dirty_walk):
    traj, _ = dirty_walk
    limit = int(CleanOptions().spline_max_gap_s * traj.rate)
    spline_gaps = [g for g in cleaned_walk.report["gaps"] if g.get("spline")]
    assert spline_gaps and all(g["frames"] <= limit for g in spline_gaps)


@pytest.mark.slow
def test_a_capture_without_artifacts_is_left_alone():
    spec = CaptureSpec(motion=MotionSpec("walk", seconds=3.0), artifacts=ArtifactSpec(noise_mm=2.0))
    traj, truth = synthesize(spec, rng=5)
    r = clean_trajectories(traj, marker_set=truth.subject().markers)
    assert r.events == ()
    np.testing.assert_array_equal(r.trajectories.positions, traj.positions)


@pytest.mark.slow
def test_segments_from_rigidity_without_a_marker_set(dirty_walk):
    traj, truth = dirty_walk
    r = clean_trajectories(traj, options=CleanOptions(fill=("rigid",)))
    joint = dict(zip(traj.names, truth.marker_joints))
    segs = r.report["segments"]
    assert any(set(s) == {n for n in traj.names if joint[n] == "pelvis"} for s in segs)
    assert any(set(s) == {n for n in traj.names if joint[n] == "head"} for s in segs)
    assert r.mask("rigid").sum() > 0 and not r.mask("spline").any()


def test_wrong_input_is_refused(dirty_walk):
    traj, truth = dirty_walk
    with pytest.raises(SpecificationError, match="marker set"):
        clean_trajectories(traj, q=truth.q)
    with pytest.raises(SpecificationError, match="Trajectories"):
        clean_trajectories(traj.positions)  # type: ignore[arg-type]
    ms = truth.subject().markers
    with pytest.raises(SpecificationError, match="frames"):
        clean.kinematic_fill(traj.positions[:10], ~traj.missing[:10], traj.missing[:10], ms.skeleton, ms, truth.q,
                             traj.names)
