"""glTF files read back: the animation played at the original frames puts every joint where the motion had it."""

import numpy as np
import pytest

from mocap import FormatError, load_rig
from mocap.io import load, save
from mocap.motion import Motion
from mocap.synth import MotionSpec, make_motion
from retarget.keyframes import extract_keyframes


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
@pytest.mark.parametrize("interpolation", ["slerp", "cubic"])
def test_keys_written_then_read_match_the_reconstruction(tmp_path, suffix, interpolation):
    motion = make_motion(MotionSpec("walk", seconds=1.5, rate=60.0), rng=0, subject=load_rig("human"))
    kr = extract_keyframes(motion, 0.01, interpolation=interpolation)
    save(kr.keys, tmp_path / f"k{suffix}")
    back = load(tmp_path / f"k{suffix}", rate=motion.rate)
    assert isinstance(back, Motion) and back.n_frames == motion.n_frames
    recon = kr.keys.to_motion()
    P = back.joint_positions()
    Q = recon.joint_positions()
    for j, name in enumerate(motion.skeleton.joint_names):
        np.testing.assert_allclose(P[:, back.skeleton.joint_index(name)], Q[:, j], atol=2e-5)


def test_game_rig_motion_round_trip_and_garbage(tmp_path):
    sk = load_rig("game").skeleton
    rng = np.random.default_rng(1)
    q = np.clip(rng.normal(0, 0.3, (20, sk.n_dofs)), sk.lower, sk.upper)
    motion = Motion(sk, q, 30.0)
    save(motion, tmp_path / "g.glb")
    back = load(tmp_path / "g.glb")
    P = back.joint_positions()
    for j, name in enumerate(sk.joint_names):
        np.testing.assert_allclose(P[:, back.skeleton.joint_index(name)], motion.joint_positions()[:, j], atol=2e-5)
    (tmp_path / "bad.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(FormatError, match="bad.glb"):
        load(tmp_path / "bad.glb")
