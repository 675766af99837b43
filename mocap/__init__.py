"""mocap: what was captured — skeletons, kinematics, marker trajectories, file formats, synthetic capture."""

from mocap.errors import (
    FormatError,
    FormatWarning,
    MocapError,
    MocapWarning,
    SpecificationError,
)
from mocap.lazy_exports import lazy_getattr

#: public name -> module that defines it, imported on first use: ``retarget --help`` and the error
#: types need no NumPy
_EXPORTS = {
    "forward_kinematics": "mocap.kinematics",
    "forward_kinematics_matrix_stack": "mocap.kinematics",
    "joint_positions": "mocap.kinematics",
    "point_jacobian": "mocap.kinematics",
    "MarkerSet": "mocap.markers",
    "MarkerSpec": "mocap.markers",
    "Trajectories": "mocap.markers",
    "ModelOutputs": "mocap.model_outputs",
    "Motion": "mocap.motion",
    "RIG_NAMES": "mocap.rigs",
    "Rig": "mocap.rigs",
    "load_rig": "mocap.rigs",
    "Dof": "mocap.skeleton",
    "Skeleton": "mocap.skeleton",
}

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

__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(__all__)
