"""Express a motion read back from a file in the DOFs of the skeleton it was written from.

A skeleton written to BVH comes back with the same joints but with the file's channels: axes that
were negative in the Y-up file are positive channels with negated values, translations live on the
joints that carry position channels. To check limits *on the written file* (not on the solver's
claim), map each file channel onto the original DOF with the same joint, kind and (±) axis; channels
the skeleton has no DOF for (the zeros a BVH writer adds to make three rotation channels) must be zero.
"""

from __future__ import annotations

import numpy as np

from mocap.errors import SpecificationError
from mocap.motion import Motion
from mocap.skeleton import Skeleton

__all__ = ["q_for_skeleton"]


def q_for_skeleton(motion: Motion, skeleton: Skeleton, *, atol: float = 1e-6) -> np.ndarray:
    """``q (F, D)`` of ``skeleton`` equal to ``motion`` (same joint names; parallel DOF axes).

    Raises :class:`SpecificationError` naming the joint where the file's channels are not the
    skeleton's DOFs up to sign (e.g. a joint whose rotation was baked into Euler angles).
    """
    src = motion.skeleton
    out = np.zeros((motion.n_frames, skeleton.n_dofs))
    for j, name in enumerate(skeleton.joint_names):
        mine = np.flatnonzero(skeleton.dof_joint == j)
        if mine.size == 0:
            continue
        try:
            k = src.joint_index(name)
        except SpecificationError:
            raise SpecificationError(f"the motion has no joint {name!r}") from None
        theirs = np.flatnonzero(src.dof_joint == k)
        rot_m = [d for d in mine if skeleton.dof_is_rotation[d]]
        rot_t = [d for d in theirs if src.dof_is_rotation[d]]
        tr_m = [d for d in mine if not skeleton.dof_is_rotation[d]]
        tr_t = [d for d in theirs if not src.dof_is_rotation[d]]
        # the file's joint frame equals ours when both rest rotations agree
        same_frame = np.allclose(skeleton.rest_rotations[j], src.rest_rotations[k], atol=1e-9)
        if len(rot_m) > len(rot_t) or len(tr_m) > len(tr_t) or not same_frame:
            raise SpecificationError(f"joint {name!r}: the file's channels are not this skeleton's DOFs")
        for a, (b, sign) in _match_rotations(skeleton, rot_m, motion, rot_t, name, atol).items():
            out[:, a] = sign * motion.q[:, b]
        if tr_m:
            # translations: the file may carry the offset in its position channels (REPLACE convention)
            t_file = src.offsets[k] + motion.q[:, tr_t] @ src.dof_axis[tr_t]
            t_mine = t_file - skeleton.offsets[j]
            A = skeleton.dof_axis[tr_m]  # (n, 3)
            out[:, tr_m] = np.linalg.lstsq(A.T, t_mine.T, rcond=None)[0].T
    return out


def _match_rotations(skeleton: Skeleton, mine: list, motion: Motion, theirs: list, name: str,
                     atol: float) -> dict[int, tuple[int, float]]:
    """``{skeleton DOF: (file channel, ±1)}``: the skeleton's rotation DOFs in order among the file's.

    The file may hold more rotation channels than the skeleton (BVH writers pad hinges to three
    channels); every file channel left unmatched must be zero at every frame, so that the product
    of the file's rotations in order is the product of the skeleton's.
    """
    src = motion.skeleton
    found: dict[int, tuple[int, float]] = {}
    k = 0
    for b in theirs:
        sign = float(np.dot(skeleton.dof_axis[mine[k]], src.dof_axis[b])) if k < len(mine) else 0.0
        if abs(abs(sign) - 1.0) <= atol:
            found[mine[k]] = (b, float(np.sign(sign)))
            k += 1
        elif np.any(np.abs(motion.q[:, b]) > atol):
            raise SpecificationError(f"joint {name!r}: the file's channel {src.dofs[b].name!r} turns about an "
                                     "axis this skeleton's DOFs do not have (rotation axes differ: baked channels?)")
    if k < len(mine):
        raise SpecificationError(f"joint {name!r}: rotation axes differ (baked channels?)")
    return found
