"""The virtual optical studio: OpenCV cameras, body occlusion, exact noise-free triangulation."""

import numpy as np
import pytest

from mocap.synth import ArtifactSpec, CaptureSpec, MotionSpec, OpticalSpec, synthesize
from mocap.synth.cameras import Camera, ring_of_cameras
from mocap.synth.optical import triangulate


def studio(n=8, **kw):
    return ring_of_cameras(OpticalSpec(cameras=n, **kw), np.random.default_rng(0), centre=np.zeros(2),
                           half_extent=np.array([2.0, 1.5]))


def test_cameras_follow_the_opencv_convention_and_look_at_the_volume():
    for cam in studio():
        assert isinstance(cam, Camera)
        R = cam.R
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        # the volume's middle is in front of every camera and inside its image
        mid = np.array([[0.0, 0.0, 0.9]])
        assert cam.to_camera(mid)[0, 2] > 1.0
        assert cam.in_view(mid)[0]
        # image y points down: a point above the middle projects higher in the image
        up = cam.project(np.array([[0.0, 0.0, 1.5]]))[0, 1]
        assert up < cam.project(mid)[0, 1]
        # behind the camera is never in view
        behind = cam.centre - 2.0 * (R.T @ np.array([0.0, 0.0, 1.0]))
        assert not cam.in_view(behind[None])[0]


def test_triangulation_is_exact_without_noise():
    cams = studio(6)
    rng = np.random.default_rng(1)
    X = rng.uniform([-2, -1.5, 0.0], [2, 1.5, 2.0], (500, 3))
    pix = np.stack([c.project(X) for c in cams])
    seen = np.stack([c.in_view(X) for c in cams])
    seen[:, :50] = False
    seen[:2, 50:100] = True  # exactly two views
    seen[2:, 50:100] = False
    P, views = triangulate(cams, pix, seen)
    ok = views >= 2
    assert ok[50:].all() and not ok[:50].any()
    assert np.abs(P[ok] - X[ok]).max() < 1e-9
    assert np.isnan(P[~ok]).all()


def test_optical_capture_reconstructs_visible_markers_exactly_without_pixel_noise():
    traj, truth = synthesize(CaptureSpec(MotionSpec("walk", 2.0, 60.0), optical=OpticalSpec(cameras=8)), rng=0)
    vis = ~truth.gap_mask
    err = np.linalg.norm(traj.positions[vis] - truth.markers_clean[vis], axis=-1)
    print(f"optical, no noise: {vis.mean():.1%} reconstructed, max error {err.max():.1e} m")
    assert err.max() < 1e-6
    assert vis.mean() > 0.9
    np.testing.assert_array_equal(truth.occlusion_mask, truth.gap_mask)
    assert (truth.camera_views[vis] >= 2).all() and (truth.camera_views[~vis] < 2).all()
    assert truth.camera_matrices.shape == (8, 3, 3) and truth.camera_image_size.shape == (8, 2)


def test_half_a_pixel_of_noise_gives_millimetre_errors():
    traj, truth = synthesize(CaptureSpec(MotionSpec("walk", 3.0, 60.0),
                                         optical=OpticalSpec(cameras=8, pixel_noise_px=0.5)), rng=1)
    vis = ~truth.gap_mask
    err = np.linalg.norm(traj.positions[vis] - truth.markers_clean[vis], axis=-1) * 1000
    med, p95 = np.median(err), np.percentile(err, 95)
    print(f"optical, 0.5 px: median {med:.3f} mm, p95 {p95:.3f} mm, max {err.max():.2f} mm, "
          f"occluded {truth.occlusion_mask.mean():.2%}")
    assert 0.2 < med < 3.0 and p95 < 10.0
    s = truth.artifact_summary()
    assert s["measurement_error_median_mm"] == pytest.approx(med, rel=1e-6)


def test_the_body_hides_markers_from_some_cameras():
    spec = MotionSpec("walk", 2.0, 30.0)
    _, with_body = synthesize(CaptureSpec(spec, optical=OpticalSpec(cameras=6)), rng=2)
    _, without = synthesize(CaptureSpec(spec, optical=OpticalSpec(cameras=6, occlusion=False)), rng=2)
    assert with_body.camera_views.mean() < without.camera_views.mean() - 0.3
    # every marker is behind the body for some of the cameras some of the time
    fewer = with_body.camera_views.mean(axis=0) < without.camera_views.mean(axis=0)
    assert fewer.mean() > 0.9


def test_optical_mode_takes_the_other_artifacts_too():
    _, truth = synthesize(CaptureSpec(MotionSpec("squat", 2.0, 30.0),
                                         artifacts=ArtifactSpec(gap_fraction=0.02, spikes=3),
                                         optical=OpticalSpec(cameras=8)), rng=3)
    assert truth.spike_mask.sum() == 3
    assert (truth.gap_mask == (truth.occlusion_mask | truth.dropout_mask)).all()
    assert not (truth.occlusion_mask & truth.dropout_mask).any()
