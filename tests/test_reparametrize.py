"""Reading a written BVH back into the original skeleton's DOFs, so limits are checked on the file."""

import numpy as np
import pytest

from mocap import SpecificationError, load_rig
from mocap.io import load, save
from mocap.motion import Motion
from mocap.reparametrize import q_for_skeleton


@pytest.mark.parametrize("rig", ["human", "humanoid_robot"])
def test_written_bvh_maps_back_onto_the_skeleton_dofs(tmp_path, rig):
    sk = load_rig(rig).skeleton
    rng = np.random.default_rng(4)
    lo = np.where(np.isfinite(sk.lower), sk.lower, -1.0)
    hi = np.where(np.isfinite(sk.upper), sk.upper, 1.0)
    q = rng.uniform(lo, hi, (10, sk.n_dofs))
    save(Motion(sk, q, 60.0), tmp_path / "m.bvh")
    back = q_for_skeleton(load(tmp_path / "m.bvh", units="cm"), sk)
    np.testing.assert_allclose(back, q, atol=1e-6)


def test_baked_joints_are_refused_with_the_joint_named(tmp_path):
    sk = load_rig("game").skeleton  # rest rotations: channels are baked into ZXY Euler angles
    save(Motion(sk, sk.zero_pose(2), 30.0), tmp_path / "g.bvh")
    with pytest.raises(SpecificationError, match="joint"):
        q_for_skeleton(load(tmp_path / "g.bvh", units="cm"), sk)


@pytest.mark.parametrize("rotations", ["three", "native"])
def test_both_rotation_layouts_map_back_exactly(tmp_path, rotations):
    sk = load_rig("human").skeleton
    rng = np.random.default_rng(9)
    q = rng.uniform(np.maximum(sk.lower, -1.0), np.minimum(sk.upper, 1.0), (6, sk.n_dofs))
    save(Motion(sk, q, 60.0), tmp_path / "m.bvh", rotations=rotations)
    back = load(tmp_path / "m.bvh", units="cm")
    knee = back.skeleton.dof_slice("knee_l")
    assert knee.stop - knee.start == (3 if rotations == "three" else 1)
    np.testing.assert_allclose(q_for_skeleton(back, sk), q, atol=1e-6)


def test_a_padding_channel_that_turns_is_refused(tmp_path):
    """The zeros added to make three channels must stay zeros: anything else is not the skeleton's pose."""
    sk = load_rig("human").skeleton
    save(Motion(sk, sk.zero_pose(3), 60.0), tmp_path / "m.bvh")
    back = load(tmp_path / "m.bvh", units="cm")
    sl = back.skeleton.dof_slice("knee_l")
    q = back.q.copy()
    q[1, sl.stop - 1] = 0.2  # a padding channel (written after the knee's own)
    with pytest.raises(SpecificationError, match="knee_l"):
        q_for_skeleton(Motion(back.skeleton, q, back.rate, back.meta), sk)
