"""The synthetic IK captures of tests/support/ik_captures.py do what they are asked: inside the limits,
smooth, with the gaps and spikes requested."""

from __future__ import annotations

import numpy as np
from support.ik_captures import DEG, add_spikes, capture, gait_q, human, random_q


def test_generated_motion_is_inside_the_limits_and_smooth():
    sk, _ = human()
    rng = np.random.default_rng(0)
    for q in (gait_q(sk, 240, 120.0, kind="walk", rng=rng), gait_q(sk, 240, 120.0, kind="run", rng=rng),
              random_q(sk, 240, 120.0, rng=rng)):
        assert sk.limit_violations(q) == 0
        assert np.abs(np.diff(q[:, sk.dof_is_rotation], axis=0)).max() < 15 * DEG  # no jumps at 120 Hz


def test_gaps_and_spikes_are_what_was_asked_for():
    sk, ms = human()
    rng = np.random.default_rng(1)
    q = gait_q(sk, 500, 120.0, rng=rng)
    tr = capture(ms, q, 120.0, gaps=0.05, rng=rng)
    assert 0.05 <= tr.missing.mean() < 0.06
    x = ms.positions(q)
    spiked, where = add_spikes(x, 20, 0.05, rng)
    d = np.linalg.norm(spiked - x, axis=-1)
    np.testing.assert_allclose(d[where[:, 0], where[:, 1]], 0.05)
    assert np.count_nonzero(d > 1e-12) == 20
