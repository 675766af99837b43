"""The zero-phase low-pass keeps a slow motion, removes jitter, does not lag, and stays within limits."""

import numpy as np

from mocap import load_rig
from mocap.filtering import lowpass_motion, lowpass_q
from mocap.motion import Motion


def test_lowpass_removes_jitter_without_lag():
    rate = 120.0
    t = np.arange(600) / rate
    slow = np.sin(2 * np.pi * 1.0 * t)[:, None]
    rng = np.random.default_rng(0)
    noisy = slow + 0.05 * rng.standard_normal(slow.shape)
    out = lowpass_q(noisy, rate, 10.0)
    inner = slice(60, -60)
    rms = lambda e: float(np.sqrt(np.mean(e[inner] ** 2)))  # noqa: E731
    # white noise keeps about sqrt(10 / 60) of its power below a 10 Hz cut at 120 Hz; the sine passes
    assert rms(out - slow) < 0.5 * rms(noisy - slow)
    lag = np.argmax(np.correlate(out[:, 0], slow[:, 0], "full")) - (len(t) - 1)
    assert lag == 0


def test_lowpass_motion_respects_the_limits():
    sk = load_rig("human").skeleton
    q = np.tile(sk.zero_pose(), (300, 1))
    k = sk.dof_index("knee_l_flex")
    q[:, k] = np.where(np.arange(300) % 40 < 20, 0.0, 1.0)  # square wave touching the lower bound 0
    out = lowpass_motion(Motion(sk, q, 120.0), 6.0)
    assert sk.limit_violations(out.q) == 0
    assert out.q[:, k].min() >= 0.0
