"""The curves Blender plays (mocap.spline_tangents) and the glTF writer's reader curves, against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from mocap.io.gltf import gltf_document
from mocap.io.gltf_curves import READER_TOLERANCE, play_channel, reader_curves
from mocap.keyframes import Keyframes
from mocap.motion import Motion
from mocap.rigs import load_rig
from mocap.skeleton import Dof, Skeleton
from mocap.spline_tangents import secant_tangents, spline_derivatives, spline_tangents


def _hinge(rate: float = 10.0):
    sk = Skeleton(("base", "arm", "tip"), np.array([-1, 0, 1]), np.array([[0, 0, 0], [0, 0, 0.5], [0.4, 0, 0]]),
                  None, ((Dof("yaw", "rotation", (0, 0, 1)),), (), ()))
    return sk, rate


def test_the_spline_with_flat_ends_reproduces_a_cubic_with_flat_ends():
    """Blender's automatic handles on keys of 3u² − 2u³ give back that cubic: its slope 6u − 6u²."""
    t = np.array([0.0, 0.2, 0.45, 0.7, 1.0])
    y = 3 * t**2 - 2 * t**3
    np.testing.assert_allclose(spline_derivatives(t, y), 6 * t - 6 * t**2, atol=1e-12)
    np.testing.assert_allclose(spline_derivatives(t[:2], y[:2]), 0.0)  # two keys: flat ends


def test_secant_tangents_play_nlerp_on_a_hinge():
    """Per-component lines then normalising: θ(u) = 2·atan2(u·sin(Δ/2), 1 − u + u·cos(Δ/2)) from 0 to Δ."""
    sk, rate = _hinge()
    delta = 1.2
    q = np.linspace(0.0, delta, 11)[:, None]
    keys = Keyframes.from_motion(Motion(sk, q, rate), np.array([0, 10]), interpolation="slerp")
    u = np.arange(11) / 10
    expected = 2 * np.arctan2(u * np.sin(delta / 2), 1 - u + u * np.cos(delta / 2))
    np.testing.assert_allclose(secant_tangents(keys).reconstruct()[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(keys.reconstruct()[:, 0], u * delta, atol=1e-12)  # slerp: constant speed


def test_spline_tangents_play_the_spline_of_the_quaternion_components():
    sk, rate = _hinge()
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(0, 0.2, (31, 1)), axis=0)
    frames = np.array([0, 7, 15, 22, 30])
    keys = spline_tangents(Keyframes.from_motion(Motion(sk, q, rate), frames, interpolation="cubic"))
    half = q[frames, 0] / 2
    comps = np.stack([np.sin(half), np.cos(half)], axis=1)
    from scipy.interpolate import CubicSpline

    played = CubicSpline(frames / rate, comps, axis=0, bc_type="clamped")(np.arange(31) / rate)
    np.testing.assert_allclose(keys.reconstruct()[:, 0], 2 * np.arctan2(played[:, 0], played[:, 1]), atol=1e-12)


def test_play_channel_is_a_line_or_the_spline():
    v = np.array([[0.0, 1.0, 2.0], [1.0, 3.0, 0.0], [4.0, 0.0, 1.0]])
    fr = np.array([0, 4, 10])
    lin = play_channel(fr, v, 11, rate=1.0, cubic=False, rotation=False)
    np.testing.assert_allclose(lin[2], 0.5 * (v[0] + v[1]))
    cub = play_channel(fr, v, 11, rate=1.0, cubic=True, rotation=False)
    np.testing.assert_allclose(cub[fr], v, atol=1e-12)
    assert np.abs(cub - lin).max() > 0.1  # a curve, not the line


@pytest.mark.parametrize("interp", ["cubic", "slerp"])
def test_reader_curves_stay_within_their_tolerance(interp):
    from mocap.synth import MotionSpec, make_motion

    m = make_motion(MotionSpec("walk", seconds=1.0, rate=60.0), rng=1, subject=load_rig("human"))
    keys = Keyframes.from_motion(m, np.r_[np.arange(0, m.n_frames, 8), m.n_frames - 1], interpolation=interp)
    rc = reader_curves(keys)
    assert rc.max_error <= READER_TOLERANCE
    assert all(np.all(np.isin(keys.frames, f)) for f in rc.rot_frames)  # the keys are kept
    doc, _ = gltf_document(keys, mesh=False)
    assert doc.asset.extras["reader_max_error_m"] <= READER_TOLERANCE
    # keys that already are the spline's gain nothing
    spline = spline_tangents(keys) if interp == "cubic" else None
    if spline is not None:
        assert all(f.size == keys.n_keys for f in reader_curves(spline).rot_frames)


def test_unknown_curves_option_is_refused():
    from mocap.errors import SpecificationError

    sk, rate = _hinge()
    with pytest.raises(SpecificationError, match="readers, keys"):
        gltf_document(Motion(sk, np.zeros((3, 1)), rate), curves="blender")


def test_play_channel_cubic_is_scipys_clamped_spline():
    """The cubic a reader plays is the clamped C² spline: equal to scipy's CubicSpline, which
    play_channel no longer imports (its own slopes and Hermite pieces)."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(1)
    for _ in range(20):
        k, F, rate = int(rng.integers(3, 30)), 200, 120.0
        fr = np.sort(rng.choice(np.arange(1, F), size=k - 1, replace=False))
        fr = np.concatenate([[0], fr])
        v = rng.normal(size=(k, 4))
        got = play_channel(fr, v, F, rate=rate, cubic=True, rotation=False)
        t, tk = np.arange(F) / rate, fr / rate
        want = CubicSpline(tk, v, axis=0, bc_type="clamped")(np.clip(t, tk[0], tk[-1]))
        assert np.abs(got - want).max() < 1e-10
