"""How a motion is transferred (:class:`TransferOptions`) and what comes back (:class:`TransferResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.motion import Motion
from retarget.contacts import ContactOptions
from retarget.ik.point_ik import METHODS as IK_METHODS

__all__ = ["MODES", "TransferOptions", "TransferResult"]

MODES = ("auto", "humanoid", "end_effector")


@dataclass(frozen=True)
class TransferOptions:
    """How :func:`~retarget.motion_transfer.transfer` works; every field has a default that suits human captures.

    contacts : detect contacts on the source and hold them on the target (False: rotation copy only)
    contact : detection thresholds (:class:`~retarget.contacts.ContactOptions`)
    root_scale : factor for the root trajectory; None = target leg length / source leg length
    floor_offset : put the target's soles on z = 0 where the source was in contact (False: keep the
        scaled source height as it is)
    hands : also pull the target's wrists toward the source's (scaled) wrists, softly
    blend_time : seconds over which a contact's height correction is ramped in before landing
    contact_weight, hand_weight : IK weights of point targets (per m²; joint corrections cost 1 per rad²)
    height_weight : fraction of ``contact_weight`` a contact's height is held with (its floor position
        gets the whole weight): where a foot of other proportions cannot match the source's heel, ball
        and toe heights at once — once two of its points are held its pitch is fixed — the heights
        give way, not the positions
    smooth_time : seconds; IK corrections fade with this time constant once nothing holds them
    creep_speed : m/s (for a 0.85 m leg); a contact whose source point moves this fast is held with
        half the weight, so that of two points of one foot the one that stays put wins
    mode : ``"auto"``, ``"humanoid"`` or ``"end_effector"`` (track the right hand with an arm's tool)
    effector_label : source label the end effector tracks (``wrist_r``)
    workspace_margin : fraction of the arm's reach the source's arm reach is scaled to
    ik_method : the contact and end-effector IK: ``"lm"`` (compiled, warm-started Levenberg–Marquardt,
        the default) or ``"ipopt"`` (IPOPT on every frame, the reference); see
        :class:`~retarget.ik.point_ik.PointIK`
    """

    contacts: bool = True
    contact: ContactOptions = field(default_factory=ContactOptions)
    root_scale: float | None = None
    floor_offset: bool = True
    hands: bool = False
    blend_time: float = 0.15
    contact_weight: float = 1e6
    height_weight: float = 0.01
    hand_weight: float = 1e2
    smooth_time: float = 0.05
    creep_speed: float = 0.15
    mode: str = "auto"
    effector_label: str = "wrist_r"
    workspace_margin: float = 0.9
    ik_method: str = "lm"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise SpecificationError(f"unknown transfer mode {self.mode!r}; modes: {', '.join(MODES)}")
        if self.ik_method not in IK_METHODS:
            raise SpecificationError(f"unknown ik_method {self.ik_method!r}; methods: {', '.join(IK_METHODS)}")
        if self.root_scale is not None and not self.root_scale > 0:
            raise SpecificationError(f"root_scale must be positive, got {self.root_scale}")
        if self.blend_time < 0:
            raise SpecificationError(f"blend_time must be >= 0, got {self.blend_time}")
        if not 0 < self.height_weight <= 1:
            raise SpecificationError(f"height_weight must be in (0, 1], got {self.height_weight}")


class TransferResult(NamedTuple):
    """motion: on the target skeleton; report: metrics (see :func:`transfer`); contacts: ``(F, P)`` bool
    on ``contact_points``; naive: the plain rotation copy with scaled root, for comparison."""

    motion: Motion
    report: dict
    contacts: np.ndarray
    contact_points: tuple
    naive: Motion
