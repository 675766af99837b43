"""Every real BVH file works as a source and as a target, with the mapping found automatically."""

from __future__ import annotations

import numpy as np
import pytest
from support.transfer_motions import REAL_BVH, real_bvh, synth_motion

from mocap.motion import Motion
from retarget.motion_transfer import transfer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def walk():
    return synth_motion("walk", seconds=2.0, rate=50.0)[0]


@pytest.mark.parametrize("name", REAL_BVH)
@pytest.mark.parametrize("target", ["humanoid_robot", "game"])
def test_real_bvh_as_source(name, target):
    m = real_bvh(name, frames=120)
    r = transfer(m, target)
    rep = r.report
    assert len(rep["mapping"]) >= 17 and rep["mapping_origin"] and set(rep["mapping_origin"].values()) == {"auto"}
    assert rep["limit_violations"] == 0 and rep["floor_penetration_mm"] <= 2.0
    if rep["contact_phases"]:  # the dance floats off the floor: hardly any contacts to hold
        assert rep["foot_skating_mm"] <= 4.0 and rep["foot_skating_mm"] < 0.25 * rep["foot_skating_naive_mm"]
    assert np.all(np.isfinite(r.motion.q))


@pytest.mark.parametrize("name", REAL_BVH)
def test_real_bvh_as_target(walk, name, tmp_path):
    from mocap.io import load, save

    target = real_bvh(name, frames=120)  # a motion: its standing frames stand in for an odd rest pose
    r = transfer(walk, target)
    rep = r.report
    assert set(rep["mapping_origin"].values()) == {"auto"} and len(rep["mapping"]) >= 19
    assert rep["foot_skating_mm"] <= 2.0 and rep["floor_penetration_mm"] <= 2.0
    assert rep["joint_angle_difference_deg"]["mean"] < 3.0
    out = tmp_path / "out.bvh"
    save(r.motion, out)
    back = load(out)
    assert isinstance(back, Motion) and back.n_frames == walk.n_frames
    assert np.abs(back.joint_positions() - r.motion.joint_positions()).max() < 2e-3  # cm, 4 decimals
