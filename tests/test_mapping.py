"""Joint mapping: names in many schemes, topology, mapping files, chains of different lengths."""

from __future__ import annotations

import numpy as np
import pytest
from support.transfer_motions import REAL_BVH, real_bvh

from mocap.errors import FormatError, SpecificationError
from mocap.rigs import load_rig
from mocap.skeleton import Dof, Skeleton
from retarget.motion_transfer.mapping import (
    LABELS,
    auto_mapping,
    label_joints,
    load_mapping_file,
    mapping_from_dict,
    resolve_mapping,
    split_side,
)
from retarget.motion_transfer.rest_alignment import (
    align_rest_poses,
    chain_joints,
    interpolate_chain_rotations,
)


@pytest.mark.parametrize("name, side, base", [
    ("mixamorig:LeftUpLeg", "l", "upleg"), ("mixamorig1:RightForeArm", "r", "forearm"),
    ("LHipJoint", "l", "hipjoint"), ("RThumb", "r", "thumb"), ("lhand", "l", "hand"), ("rhand", "r", "hand"),
    ("lowerback", None, "lowerback"), ("lowerneck", None, "lowerneck"), ("Neck1", None, "neck"),
    ("hip_l", "l", "hip"), ("l_knee", "l", "knee"), ("thigh.L", "l", "thigh"), ("Hand.R", "r", "hand"),
    ("HandL", "l", "hand"), ("Bip01 L Thigh", "l", "thigh"), ("left_foot", "l", "foot"),
    ("RightToeBase", "r", "toebase"), ("Spine2", None, "spine"), ("LeftHandIndex1", "l", "handindex"),
])
def test_split_side_reads_the_common_schemes(name, side, base):
    assert split_side(name) == (side, base)


def test_human_rig_labels_itself_completely():
    labels = label_joints(load_rig("human").skeleton)
    assert set(labels) == set(LABELS)
    assert labels["chest"] == "spine_upper" and labels["pelvis"] == "pelvis"  # by topology
    assert "forearm_l" not in labels.values()  # a twist joint beside elbow_l


def test_game_rig_mixamo_names():
    labels = label_joints(load_rig("game").skeleton)
    assert labels["clavicle_l"] == "LeftShoulder"  # an Arm follows it
    assert labels["shoulder_l"] == "LeftArm" and labels["elbow_l"] == "LeftForeArm"
    assert labels["wrist_r"] == "RightHand" and labels["ankle_r"] == "RightFoot"
    assert labels["chest"] == "Spine2" and labels["pelvis"] == "Hips"


def test_robot_labels_shoulder_without_clavicle_and_foot_as_toe():
    labels = label_joints(load_rig("humanoid_robot").skeleton)
    assert labels["shoulder_l"] == "l_shoulder" and "clavicle_l" not in labels
    assert labels["ankle_l"] == "l_ankle" and labels["toe_l"] == "l_foot"  # Foot after an Ankle is the toe
    assert labels["wrist_r"] == "r_hand" and labels["chest"] == "torso"
    assert label_joints(load_rig("robot_arm").skeleton) == {}


def test_auto_mapping_human_to_robot_and_game():
    human = load_rig("human").skeleton
    robot = auto_mapping(human, load_rig("humanoid_robot").skeleton).as_dict()
    assert robot["hip_l"] == "l_hip" and robot["knee_r"] == "r_knee" and robot["spine_upper"] == "torso"
    assert "clavicle_l" not in robot and robot["toe_l"] == "l_foot"
    game = auto_mapping(human, load_rig("game").skeleton).as_dict()
    assert game["shoulder_l"] == "LeftArm" and game["clavicle_r"] == "RightShoulder" and game["toe_l"] == "LeftToeBase"
    assert len(game) == 20


def test_identical_skeletons_map_every_joint():
    sk = load_rig("human").skeleton
    m = auto_mapping(sk, sk.scaled(0.5))
    assert m.as_dict() == {n: n for n in sk.joint_names}


@pytest.mark.parametrize("name", REAL_BVH)
def test_every_real_bvh_is_labelled_automatically(name):
    labels = label_joints(real_bvh(name, frames=2).skeleton)
    assert set(labels) == set(LABELS), sorted(set(LABELS) - set(labels))


def test_collar_makes_shoulder_the_upper_arm():
    labels = label_joints(real_bvh("cmu_131_01_3dsmax_scaled_m.bvh", frames=2).skeleton)
    assert labels["clavicle_l"] == "LeftCollar" and labels["shoulder_l"] == "LeftShoulder"
    assert labels["wrist_l"] == "LeftWrist" and "lhand" not in labels.values()
    assert labels["neck"] == "lowerneck" and labels["chest"] == "Chest2"


def test_mapping_file_overrides_and_completes(tmp_path):
    human, game = load_rig("human").skeleton, load_rig("game").skeleton
    f = tmp_path / "m.toml"
    f.write_text('exclude = ["toe_l"]\n[joints]\n"spine_mid" = "Spine1"\n"neck" = ""\n')
    m = resolve_mapping(human, game, load_mapping_file(f))
    d = m.as_dict()
    assert d["spine_mid"] == "Spine1" and m.origin["Spine1"] == "file"
    assert "neck" not in d and "toe_l" not in d
    assert d["hip_l"] == "LeftUpLeg" and m.origin["LeftUpLeg"] == "auto"
    only = resolve_mapping(human, game, mapping_from_dict({"auto": False, "joints": {"pelvis": "Hips"}}))
    assert only.as_dict() == {"pelvis": "Hips"}


def test_mapping_file_labels_teach_the_matcher():
    human, robot = load_rig("human").skeleton, load_rig("humanoid_robot").skeleton
    spec = mapping_from_dict({"target_labels": {"head": "chest"}})
    assert resolve_mapping(human, robot, spec).as_dict()["spine_upper"] == "head"


def test_shipped_example_map_parses():
    from importlib import resources

    with resources.as_file(resources.files("retarget.motion_transfer.maps").joinpath("example.toml")) as p:
        spec = load_mapping_file(p)
    assert spec.auto and spec.joints["Neck1"] == "" and "LHipJoint" in spec.exclude


@pytest.mark.parametrize("text, where", [
    ('[joints]\n"nope" = "Hips"\n', "has no joint 'nope'"),
    ('[joints]\n"pelvis" = "Nope"\n', "has no joint 'Nope'"),
    ('[target_labels]\n"Hips" = "belly"\n', "unknown label 'belly'"),
    ('colour = "red"\n', "unknown keys"),
    ('[joints\n', "invalid TOML"),
])
def test_mapping_file_errors_name_the_file_and_the_problem(tmp_path, text, where):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(FormatError) as e:
        resolve_mapping(load_rig("human").skeleton, load_rig("game").skeleton, load_mapping_file(f))
    assert "bad.toml" in str(e.value) and where in str(e.value)


def test_missing_mapping_file_is_a_format_error(tmp_path):
    with pytest.raises(FormatError, match="cannot read"):
        load_mapping_file(tmp_path / "none.toml")


def _humanoid(n_spine: int, name: str) -> Skeleton:
    """A minimal humanoid with ``n_spine`` equal spine segments (0.36 m in all), 3-DOF joints."""
    def dofs(j):
        return [Dof(f"{j}_{a}", "rotation", v) for a, v in (("x", (1, 0, 0)), ("y", (0, 1, 0)), ("z", (0, 0, 1)))]

    rows = [("pelvis", None, (0, 0, 1.0), None,
             [Dof("tx", "translation", (1, 0, 0)), Dof("ty", "translation", (0, 1, 0)),
              Dof("tz", "translation", (0, 0, 1))] + dofs("pelvis"))]
    parent = "pelvis"
    for i in range(n_spine):
        rows.append((f"spine{i}", parent, (0, 0, 0.36 / n_spine if i else 0.1), None, dofs(f"spine{i}")))
        parent = f"spine{i}"
    chest = parent
    rows += [("neck", chest, (0, 0, 0.36 / n_spine), None, dofs("neck")),
             ("head", "neck", (0, 0, 0.1), None, dofs("head"))]
    for s, y in (("l", 1), ("r", -1)):
        rows += [(f"shoulder_{s}", chest, (0, 0.2 * y, 0.3 / n_spine), None, dofs(f"shoulder_{s}")),
                 (f"elbow_{s}", f"shoulder_{s}", (0, 0.3 * y, 0), None, dofs(f"elbow_{s}")),
                 (f"wrist_{s}", f"elbow_{s}", (0, 0.25 * y, 0), None, dofs(f"wrist_{s}")),
                 (f"hip_{s}", "pelvis", (0, 0.1 * y, 0), None, dofs(f"hip_{s}")),
                 (f"knee_{s}", f"hip_{s}", (0, 0, -0.45), None, dofs(f"knee_{s}")),
                 (f"ankle_{s}", f"knee_{s}", (0, 0, -0.45), None, dofs(f"ankle_{s}"))]
    return Skeleton.from_parent_names(rows, name=name)


@pytest.mark.parametrize("n_target", [1, 3, 5])
def test_spine_chains_of_different_lengths_share_the_rotation(n_target):
    """3 source spine joints bent 10° each about Y: the target's chest turns 30°, its interior joints
    in between (monotonic), whatever its number of spine joints."""
    from mocap.kinematics import forward_kinematics
    from retarget.motion_transfer.humanoid import (
        project_pose,
        source_rotations_from_rest,
        transfer_rotations,
    )

    src, tgt = _humanoid(3, "src"), _humanoid(n_target, "tgt")
    q = np.zeros((1, src.n_dofs))
    for i in range(3):
        q[0, src.dof_index(f"spine{i}_y")] = np.radians(10.0)
    mapping = auto_mapping(src, tgt)
    assert mapping.as_dict()["spine2"] == f"spine{n_target - 1}"  # chests by topology
    align = align_rest_poses(mapping)
    G = source_rotations_from_rest(src, forward_kinematics(src, q), align.source_rest)
    q_t = project_pose(tgt, *transfer_rotations(G, mapping, align))
    W = forward_kinematics(tgt, q_t)[0, :, :3, :3]
    angles = [np.degrees(np.arccos(np.clip((np.trace(W[tgt.joint_index(f"spine{i}")]) - 1) / 2, -1, 1)))
              for i in range(n_target)]
    assert angles[-1] == pytest.approx(30.0, abs=1e-6)
    assert np.all(np.diff(angles) >= -1e-9) and angles[0] <= 30.0 + 1e-9
    interior = {tgt.joint_names[c.target] for c in chain_joints(mapping)}
    # same joint names (n = 3): every joint maps to itself and nothing is left between mapped joints
    assert interior == (set() if n_target == 3 else {f"spine{i}" for i in range(n_target - 1)})


def test_chain_interpolation_is_constant_beyond_the_source_chain():
    """LHipJoint-like: a target joint between pelvis and hip keeps the pelvis rotation."""
    from scipy.spatial.transform import Rotation

    from retarget.motion_transfer.rest_alignment import ChainJoint

    G = Rotation.from_rotvec([[[0, 0, 0.3], [0, 0.4, 0]]]).as_matrix()  # (F=1, J=2)
    ch = ChainJoint(0, np.array([0]), np.array([0.5]), 0.8)
    assert np.allclose(interpolate_chain_rotations(G, ch), G[:, 0])
    ch2 = ChainJoint(0, np.array([0, 1]), np.array([0.25, 0.75]), 0.5)
    mid = Rotation.from_matrix(interpolate_chain_rotations(G, ch2)[0])
    half = Rotation.from_matrix(G[0, 0]) * Rotation.from_rotvec(0.5 * (Rotation.from_matrix(G[0, 0]).inv()
                                                                       * Rotation.from_matrix(G[0, 1])).as_rotvec())
    assert np.allclose(mid.as_matrix(), half.as_matrix())


def test_mapping_must_be_one_to_one():
    from retarget.motion_transfer.mapping import JointMapping

    sk = load_rig("human").skeleton
    with pytest.raises(SpecificationError, match="one-to-one"):
        JointMapping(sk, sk, (("pelvis", "pelvis"), ("hip_l", "pelvis")))
