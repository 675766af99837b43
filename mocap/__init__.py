"""mocap: what was captured — skeletons, kinematics, marker trajectories, file formats, synthetic capture."""

from mocap.errors import (
    FormatError,
    FormatWarning,
    MocapError,
    MocapWarning,
    SpecificationError,
)
from mocap.kinematics import (
    forward_kinematics,
    forward_kinematics_matrix_stack,
    joint_positions,
    point_jacobian,
)
from mocap.markers import MarkerSet, MarkerSpec, Trajectories
from mocap.model_outputs import ModelOutputs
from mocap.motion import Motion
from mocap.rigs import RIG_NAMES, Rig, load_rig
from mocap.skeleton import Dof, Skeleton

__all__ = [
    "RIG_NAMES",
    "Dof",
    "FormatError",
    "FormatWarning",
    "MarkerSet",
    "MarkerSpec",
    "MocapError",
    "MocapWarning",
    "ModelOutputs",
    "Motion",
    "Rig",
    "Skeleton",
    "SpecificationError",
    "Trajectories",
    "forward_kinematics",
    "forward_kinematics_matrix_stack",
    "joint_positions",
    "load_rig",
    "point_jacobian",
]
