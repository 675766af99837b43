"""Retargeting a motion to another skeleton: other proportions, names, rest pose, topology.

- :mod:`~retarget.motion_transfer.humanoid` — :func:`transfer` and the humanoid path (rotations
  copied through the rest-pose alignment, projected onto the target's DOFs, contacts held by IK);
- :mod:`~retarget.motion_transfer.arm` — an arm's tool tracking the source's hand;
- :mod:`~retarget.motion_transfer.options` — :class:`TransferOptions`, :class:`TransferResult`;
- :mod:`~retarget.motion_transfer.mapping` — joint correspondence (automatic or from a TOML map);
- :mod:`~retarget.motion_transfer.rest_alignment` — rest poses compared joint by joint;
- :mod:`~retarget.motion_transfer.dof_projection` — desired rotations onto a joint's DOFs, in limits;
- :mod:`~retarget.motion_transfer.contact_plan` — which target points hold which floor contacts.

The package is not called ``transfer``: ``retarget.transfer`` is the function.
"""

from retarget.motion_transfer.humanoid import transfer
from retarget.motion_transfer.mapping import (
    JointMapping,
    auto_mapping,
    load_mapping_file,
    resolve_mapping,
)
from retarget.motion_transfer.options import MODES, TransferOptions, TransferResult

__all__ = [
    "MODES",
    "JointMapping",
    "TransferOptions",
    "TransferResult",
    "auto_mapping",
    "load_mapping_file",
    "resolve_mapping",
    "transfer",
]
