"""A skeleton as the seed's recursive tree of transform nodes (one :class:`Transform` per joint).

``parent_T_joint`` of every joint is a node's ``local``; composing them down the tree with the matrix
stack gives ``world_T_joint``, the forward kinematics of the seed (``M(θ1) M(θ2) ... x``). Drawing
does not need these nodes (a :class:`~render.views.SkeletonView` is fed the world transforms
directly, in one draw call); the tree is for attaching things to joints and for checking that the
scene graph composes transforms exactly as the kinematics does.
"""

from __future__ import annotations

import numpy as np

from render.scene import Group, Transform
from render.transforms import invert_rigid

__all__ = ["JointTree", "local_from_world", "world_from_local"]


def local_from_world(world_T_joint: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """``parent_T_joint (..., J, 4, 4)`` from rigid ``world_T_joint (..., J, 4, 4)``; roots keep theirs."""
    w = np.asarray(world_T_joint, dtype=float)
    parents = np.asarray(parents)
    out = w.copy()
    child = np.flatnonzero(parents >= 0)
    out[..., child, :, :] = invert_rigid(w[..., parents[child], :, :]) @ w[..., child, :, :]
    return out


def world_from_local(parent_T_joint: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Forward kinematics on arrays: ``world_T_joint (..., J, 4, 4)``; parents come before children."""
    local = np.asarray(parent_T_joint, dtype=float)
    out = np.empty_like(local)
    for j, p in enumerate(np.asarray(parents)):
        out[..., j, :, :] = local[..., j, :, :] if p < 0 else out[..., p, :, :] @ local[..., j, :, :]
    return out


class JointTree:
    """One :class:`Transform` node per joint under :attr:`root`, children under their parents."""

    def __init__(self, parents: np.ndarray, parent_T_joint: np.ndarray, *, names: list[str] | None = None,
                 name: str = "joints") -> None:
        self.parents = np.asarray(parents, dtype=int)
        j = len(self.parents)
        if np.any(self.parents >= np.arange(j)):
            raise ValueError("JointTree: each joint's parent must come before it (-1 for a root)")
        names = names or [f"joint{i}" for i in range(j)]
        local = np.asarray(parent_T_joint, dtype=float)
        if local.shape != (j, 4, 4):
            raise ValueError(f"JointTree: parent_T_joint must be ({j}, 4, 4), got {local.shape}")
        self.root = Group(name=name)
        self.nodes: list[Transform] = []
        for i in range(j):
            node = Transform(local[i], name=names[i])
            (self.root if self.parents[i] < 0 else self.nodes[self.parents[i]]).add(node)
            self.nodes.append(node)

    @classmethod
    def from_world(cls, parents: np.ndarray, world_T_joint: np.ndarray, **kw: object) -> JointTree:
        return cls(parents, local_from_world(world_T_joint, parents), **kw)  # type: ignore[arg-type]

    def set_local(self, parent_T_joint: np.ndarray) -> None:
        """Pose the tree (only the nodes whose transform changed get dirty)."""
        for node, m in zip(self.nodes, np.asarray(parent_T_joint, dtype=float), strict=True):
            if not np.array_equal(node.local, m):
                node.local = m

    def set_world(self, world_T_joint: np.ndarray) -> None:
        self.set_local(local_from_world(world_T_joint, self.parents))

    def world(self) -> np.ndarray:
        """``world_T_joint (J, 4, 4)`` composed by the scene graph (cached per node)."""
        return np.stack([n.world for n in self.nodes])
