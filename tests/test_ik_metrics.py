"""retarget.metrics: pure functions on arrays (NaN-aware), and the package's public names."""

import importlib

import numpy as np
import pytest

from retarget import metrics


def test_marker_errors_rms_max_with_gaps():
    model = np.zeros((2, 3, 3))
    measured = np.array([[[3, 4, 0], [0, 0, 0], [np.nan] * 3],
                         [[np.nan] * 3, [np.nan] * 3, [np.nan] * 3]], dtype=float)
    e = metrics.marker_errors(model, measured)
    np.testing.assert_array_equal(e[0, :2], [5.0, 0.0])
    assert np.isnan(e[0, 2]) and np.isnan(e[1]).all()
    np.testing.assert_allclose(metrics.marker_rms(e), [np.sqrt(12.5), np.nan])
    np.testing.assert_allclose(metrics.marker_max(e), [5.0, np.nan])
    np.testing.assert_allclose(metrics.per_marker_rms(e), [5.0, 0.0, np.nan])
    np.testing.assert_allclose(metrics.per_marker_max(e), [5.0, 0.0, np.nan])
    with pytest.raises(ValueError, match="same shape"):
        metrics.marker_errors(model, measured[:, :2])


def test_joint_angle_error_wraps_and_skips_translations():
    q = np.array([[0.5, np.radians(359.0), 1.0]])
    qt = np.array([[0.0, np.radians(1.0), 0.0]])
    rot = np.array([False, True, True])
    e = metrics.joint_angle_error(q, qt, rot)
    np.testing.assert_allclose(np.degrees(e), [[2.0, np.degrees(1.0)]])
    assert metrics.wrap_angle(np.pi) == pytest.approx(-np.pi)


def test_joint_position_error_and_limit_violations():
    p = np.zeros((1, 2, 3))
    pt = np.array([[[0, 0, 1.0], [0, 0, 0]]])
    np.testing.assert_array_equal(metrics.joint_position_error(p, pt), [[1.0, 0.0]])
    q = np.array([[0.0, 2.0], [-1.0 - 1e-12, 0.5]])
    lo, hi = np.array([-1.0, 0.0]), np.array([1.0, 1.0])
    assert metrics.limit_violations(q, lo, hi) == 1  # 2.0 > 1; −1 − 1e-12 is within the 1e-9 tolerance
    assert metrics.limit_violations(q, lo, hi, tol=0.0) == 2
    np.testing.assert_array_equal(metrics.limit_violation_mask(q, lo, hi), [[False, True], [False, False]])


def test_rms_jerk_of_a_cubic():
    rate = 100.0
    t = np.arange(50) / rate
    cubic = np.stack([t**3, 2 * t], axis=1)  # jerk 6 and 0
    np.testing.assert_allclose(metrics.rms_jerk(cubic, rate), [6.0, 0.0], atol=1e-6)
    assert np.isnan(metrics.rms_jerk(cubic[:3], rate)).all()
    with pytest.raises(ValueError):
        metrics.rms_jerk(cubic, 0.0)


def test_frames_over_ignores_nan():
    np.testing.assert_array_equal(metrics.frames_over(np.array([0.1, np.nan, 0.5, 0.3]), 0.2), [2, 3])


def test_retarget_exports_resolve_lazily():
    mod = importlib.import_module("retarget")
    assert mod.__all__ == sorted(mod.__all__) and set(mod.__all__) == set(mod._EXPORTS)
    for name in mod.__all__:
        assert getattr(mod, name) is not None, name
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018


def test_report_plots_are_written(tmp_path):
    from support.ik_captures import capture, gait_q, human

    from retarget.ik import MarkerIK
    from retarget.ik.report import PLOT_NAMES, plot_report, write_report

    sk, ms = human()
    rng = np.random.default_rng(0)
    x = capture(ms, gait_q(sk, 40, 120.0, rng=rng), 120.0, noise=0.001, rng=rng).positions.copy()
    x[10:14] = np.nan  # unsolved frames are shaded
    from mocap.markers import Trajectories

    r = MarkerIK(ms).solve(Trajectories(ms.names, x, 120.0))
    paths = plot_report(r, tmp_path / "plots")
    assert [p.name for p in paths] == list(PLOT_NAMES)
    assert all(p.stat().st_size > 10_000 for p in paths)
    write_report(r.report(), tmp_path / "r.json")
    text = (tmp_path / "r.json").read_text()
    assert "NaN" not in text and '"marker_rms_mm"' in text


def test_marker_noise_sigma_sees_noise_not_motion():
    rng = np.random.default_rng(1)
    t = np.arange(600) / 120.0
    smooth = np.stack([np.sin(2 * np.pi * 1.3 * t), 0.3 * np.cos(2 * np.pi * 0.7 * t), 0.1 * t], -1)[:, None, :]
    smooth = np.repeat(smooth, 5, axis=1)  # (F, 5, 3) metres, a 1.3 Hz swing of a metre
    assert metrics.marker_noise_sigma(smooth) < 2e-5
    noisy = smooth + rng.normal(0, 0.002, smooth.shape)
    noisy[100:140, 2] = np.nan  # gaps are skipped
    assert metrics.marker_noise_sigma(noisy) == pytest.approx(0.002, rel=0.05)
    assert np.isnan(metrics.marker_noise_sigma(noisy[:4]))
