"""What the renderer draws: batches of one mesh under many transforms, line sets, cameras, a light.

A scene graph (:func:`render.scene.collect`) and the seed's symbol table (:mod:`render.table`) both
flatten to a :class:`DrawList`; every :class:`Batch` becomes ONE instanced draw call.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from render.camera import PinholeCamera
from render.geometry import Mesh
from render.light import DirectionalLight
from render.material import Material

__all__ = ["Batch", "BatchBuilder", "DrawList", "LineSet"]


@dataclass
class Batch:
    """One mesh and material drawn under ``K`` instance transforms (one draw call).

    transforms : ndarray (K, 4, 4), ``world_T_instance``; colours (K, 3) RGB in [0, 1];
    extends (K,), capsule lengthening in the instance's units (see :mod:`render.geometry`).
    """

    mesh: Mesh
    material: Material
    transforms: np.ndarray
    colors: np.ndarray
    extends: np.ndarray

    @property
    def n_instances(self) -> int:
        return int(self.transforms.shape[0])


@dataclass
class LineSet:
    """Line segments ``(S, 2, 3)`` world metres, colours ``(S, 3)``; drawn unlit, one draw call."""

    segments: np.ndarray
    colors: np.ndarray


@dataclass
class DrawList:
    batches: list[Batch] = field(default_factory=list)
    lines: list[LineSet] = field(default_factory=list)
    cameras: list[PinholeCamera] = field(default_factory=list)
    lights: list[DirectionalLight] = field(default_factory=list)

    @property
    def n_instances(self) -> int:
        return sum(b.n_instances for b in self.batches)

    def bounds(self) -> tuple[np.ndarray, float] | None:
        """Bounding sphere ``(centre (3,), radius)`` metres of everything drawn, or None if empty."""
        centres, radii = [], []
        for b in self.batches:
            if b.n_instances == 0:
                continue
            t = b.transforms
            scale = np.linalg.norm(t[:, :3, :3], axis=1).max(axis=1)  # largest column norm
            reach = b.mesh.bounding_radius * scale + np.abs(b.extends) * np.linalg.norm(t[:, :3, 2], axis=1)
            centres.append(t[:, :3, 3] + 0.5 * b.extends[:, None] * t[:, :3, 2])
            radii.append(reach)
        for ls in self.lines:
            if len(ls.segments):
                centres.append(ls.segments.reshape(-1, 3))
                radii.append(np.zeros(2 * len(ls.segments)))
        if not centres:
            return None
        c = np.concatenate(centres)
        r = np.concatenate(radii)
        ok = np.isfinite(c).all(axis=1)
        if not ok.any():
            return None
        c, r = c[ok], r[ok]
        lo, hi = (c - r[:, None]).min(0), (c + r[:, None]).max(0)
        centre = 0.5 * (lo + hi)
        return centre, float(np.max(np.linalg.norm(c - centre, axis=1) + r))


class BatchBuilder:
    """Collects instances keyed by (mesh, material) in first-seen order and concatenates them."""

    def __init__(self) -> None:
        self._parts: dict[tuple[int, Material], list] = {}
        self._meshes: dict[tuple[int, Material], Mesh] = {}

    def add(self, mesh: Mesh, material: Material, transforms: np.ndarray, colors: np.ndarray,
            extends: np.ndarray) -> None:
        key = (id(mesh), material)
        self._meshes[key] = mesh
        self._parts.setdefault(key, []).append((transforms, colors, extends))

    def build(self) -> list[Batch]:
        out = []
        for key, parts in self._parts.items():
            if len(parts) == 1:
                t, c, e = parts[0]
            else:
                t = np.concatenate([p[0] for p in parts])
                c = np.concatenate([p[1] for p in parts])
                e = np.concatenate([p[2] for p in parts])
            out.append(Batch(self._meshes[key], key[1], t, c, e))
        return out
