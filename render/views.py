"""Mocap views as scene-graph nodes fed by arrays: skeletons, markers with residuals, trails.

A skeleton is ONE instanced joints drawable and ONE instanced bones drawable whose instance arrays
come straight from ``world_T_joint (J, 4, 4)`` every frame (no hand-placed nodes); markers are one
instanced drawable for the measured ones, one for the model ones and one line set between them.
The pure functions (``*_instances``, :func:`trail_segments`) do the array work and are tested alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache

import numpy as np

from render.colors import ResidualColors, marker_residuals, residual_colors
from render.geometry import Mesh, capsule, sphere
from render.material import Color, Material, as_color
from render.scene import Drawable, Group, Lines
from render.transforms import rotations_aligning_z

__all__ = [
    "MarkerStyle",
    "MarkerView",
    "SkeletonStyle",
    "SkeletonView",
    "TrailView",
    "bone_instances",
    "joint_instances",
    "point_instances",
    "trail_segments",
    "unit_capsule",
    "unit_sphere",
]


@cache
def unit_sphere(detail: int = 1) -> Mesh:
    """Shared radius-1 spheres; detail 0 (markers, a few pixels wide), 1 (joints), 2 (close-ups)."""
    n_lat, n_lon = ((6, 12), (8, 16), (16, 32))[detail]
    m = sphere(1.0, n_lat=n_lat, n_lon=n_lon)
    return Mesh(m.positions, m.normals, m.indices, m.ends, name=f"sphere{detail}")


@cache
def unit_capsule(detail: int = 1) -> Mesh:
    """Shared radius-1, length-0 capsule; instances stretch it with ``extend`` (see render.geometry)."""
    n_lat, n_lon = ((3, 10), (4, 14), (8, 24))[detail]
    m = capsule(1.0, 0.0, n_lat=n_lat, n_lon=n_lon)
    return Mesh(m.positions, m.normals, m.indices, m.ends, name=f"capsule{detail}")


def point_instances(points: np.ndarray, radius: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sphere instances for the finite points of ``points (N, 3)``: ``(transforms (K, 4, 4), kept (K,))``.

    ``radius`` metres (scalar or ``(N,)``); rows with NaN are dropped (a missing marker is not drawn).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    kept = np.flatnonzero(np.isfinite(p).all(axis=1))
    r = np.broadcast_to(np.asarray(radius, dtype=float), (len(p),))[kept]
    t = np.zeros((len(kept), 4, 4))
    t[:, 0, 0] = t[:, 1, 1] = t[:, 2, 2] = r
    t[:, :3, 3] = p[kept]
    t[:, 3, 3] = 1.0
    return t, kept


def joint_instances(world_T_joint: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Sphere instances at the joints of ``world_T_joint (J, 4, 4)``, oriented with the joints.

    Returns ``(transforms (K, 4, 4), kept (K,))``; joints with non-finite transforms are dropped.
    """
    w = np.asarray(world_T_joint, dtype=float)
    kept = np.flatnonzero(np.isfinite(w).all(axis=(1, 2)))
    return w[kept] @ np.diag([radius, radius, radius, 1.0]), kept


def bone_instances(world_T_joint: np.ndarray, parents: np.ndarray, radius: float,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Capsule instances from each joint's parent to the joint: ``(transforms, extends, children)``.

    transforms ``(B, 4, 4)`` place a radius-1 capsule at the parent with +Z along the bone, scaled by
    ``radius`` metres; extends ``(B,)`` = length / radius (the capsule's stretch in its own units);
    children ``(B,)`` joint index of each bone's child end. Bones shorter than 1e-6 m are skipped.
    """
    w = np.asarray(world_T_joint, dtype=float)
    parents = np.asarray(parents)
    child = np.flatnonzero(parents >= 0)
    a = w[parents[child], :3, 3]
    b = w[child, :3, 3]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    ok = np.isfinite(length) & (length > 1e-6)
    child, a, d, length = child[ok], a[ok], d[ok], length[ok]
    t = np.zeros((len(child), 4, 4))
    t[:, :3, :3] = rotations_aligning_z(d) * radius
    t[:, :3, 3] = a
    t[:, 3, 3] = 1.0
    return t, length / radius, child


@dataclass(frozen=True)
class SkeletonStyle:
    """How a skeleton is drawn: joint spheres and bone capsules, radii in metres."""

    joint_radius: float = 0.028
    bone_radius: float = 0.02
    joint_color: Color = (0.92, 0.92, 0.92)
    bone_color: Color = (0.25, 0.45, 0.85)
    material: Material = Material(specular=0.35, shininess=24.0)
    detail: int = 1

    def __post_init__(self) -> None:
        if not (self.joint_radius > 0 and self.bone_radius > 0):
            raise ValueError(f"SkeletonStyle: radii must be positive, got {self.joint_radius}, {self.bone_radius}")
        object.__setattr__(self, "joint_color", as_color(self.joint_color))
        object.__setattr__(self, "bone_color", as_color(self.bone_color))


class SkeletonView:
    """A skeleton drawn from arrays: :attr:`node` holds one joints and one bones :class:`Drawable`."""

    def __init__(self, parents: np.ndarray, style: SkeletonStyle = SkeletonStyle(), *, name: str = "skeleton"):
        self.parents = np.asarray(parents, dtype=int)
        if self.parents.ndim != 1 or np.any(self.parents >= np.arange(len(self.parents))):
            raise ValueError("SkeletonView: parents must be (J,) with each parent before its child (-1 = root)")
        self.style = style
        self.joints = Drawable(unit_sphere(style.detail), color=style.joint_color, material=style.material,
                               instances=np.zeros((0, 4, 4)), name=f"{name}/joints")
        self.bones = Drawable(unit_capsule(style.detail), color=style.bone_color, material=style.material,
                              instances=np.zeros((0, 4, 4)), name=f"{name}/bones")
        self.node = Group(self.bones, self.joints, name=name)

    def update(self, world_T_joint: np.ndarray) -> None:
        """Pose the view: ``world_T_joint (J, 4, 4)`` metres for one frame."""
        w = np.asarray(world_T_joint, dtype=float)
        if w.shape != (len(self.parents), 4, 4):
            raise ValueError(f"SkeletonView.update: expected ({len(self.parents)}, 4, 4), got {w.shape}")
        jt, _ = joint_instances(w, self.style.joint_radius)
        self.joints.set_instances(jt)
        bt, ext, _ = bone_instances(w, self.parents, self.style.bone_radius)
        self.bones.set_instances(bt, extends=ext)


@dataclass(frozen=True)
class MarkerStyle:
    """Measured markers (spheres coloured by residual), model markers, and the line between them."""

    radius: float = 0.014
    model_radius: float = 0.009
    bands: ResidualColors = field(default_factory=ResidualColors)
    model_color: Color = (0.95, 0.95, 0.95)
    line_color: Color | None = None  # None: the residual colour
    material: Material = Material(specular=0.4, shininess=32.0)
    model_material: Material = Material(specular=0.2, casts_shadow=False)
    detail: int = 0


class MarkerView:
    """Measured and model markers: NaN markers are not drawn; residuals colour spheres and lines."""

    def __init__(self, style: MarkerStyle = MarkerStyle(), *, name: str = "markers") -> None:
        self.style = style
        s = unit_sphere(style.detail)
        self.measured = Drawable(s, material=style.material, instances=np.zeros((0, 4, 4)),
                                 name=f"{name}/measured")
        self.model = Drawable(s, material=style.model_material, color=style.model_color,
                              instances=np.zeros((0, 4, 4)), name=f"{name}/model")
        self.lines = Lines(name=f"{name}/residuals")
        self.node = Group(self.measured, self.model, self.lines, name=name)
        self.residuals = np.zeros(0)

    def update(self, measured: np.ndarray, model: np.ndarray | None = None) -> np.ndarray:
        """Show one frame: ``measured (M, 3)``, optional ``model (M, 3)`` metres. Returns residuals (M,)."""
        measured = np.asarray(measured, dtype=float)
        st = self.style
        if model is None:
            res = np.full(len(measured), np.nan)
        else:
            res = marker_residuals(measured[None], np.asarray(model, dtype=float)[None])[0]
        colors = residual_colors(res, st.bands)
        t, kept = point_instances(measured, st.radius)
        self.measured.set_instances(t, colors[kept])
        if model is None:
            self.model.set_instances(np.zeros((0, 4, 4)))
            self.lines.set_segments(np.zeros((0, 2, 3)))
        else:
            tm, _ = point_instances(model, st.model_radius)
            self.model.set_instances(tm)
            both = np.flatnonzero(np.isfinite(res))
            seg = np.stack([measured[both], np.asarray(model, dtype=float)[both]], axis=1)
            line_colors = colors[both] if st.line_color is None else np.tile(st.line_color, (len(both), 1))
            self.lines.set_segments(seg, line_colors)
        self.residuals = res
        return res


def trail_segments(positions: np.ndarray, frame: int, length: int, color: Color,
                   background: Color = (0.93, 0.94, 0.96)) -> tuple[np.ndarray, np.ndarray]:
    """Line segments of the last ``length`` frames of ``positions (F, K, 3)`` up to ``frame``.

    Returns ``(segments (S, 2, 3), colours (S, 3))``; older segments fade towards ``background``;
    segments touching a NaN sample are left out (a gap in the trail).
    """
    p = np.asarray(positions, dtype=float)
    lo = max(0, frame - length)
    window = p[lo:frame + 1]  # (T, K, 3)
    if len(window) < 2:
        return np.zeros((0, 2, 3)), np.zeros((0, 3))
    seg = np.stack([window[:-1], window[1:]], axis=2)  # (T-1, K, 2, 3)
    age = (np.arange(len(window) - 1)[::-1] + 1) / max(length, 1)  # 1 = oldest
    w = np.clip(1.0 - age, 0.0, 1.0)[:, None, None] * np.ones((1, seg.shape[1], 1))
    colors = w * np.asarray(color) + (1 - w) * np.asarray(background)
    seg = seg.reshape(-1, 2, 3)
    colors = colors.reshape(-1, 3)
    ok = np.isfinite(seg).all(axis=(1, 2))
    return seg[ok], colors[ok]


class TrailView:
    """Fading trails of some points over the last ``length`` frames: one :class:`Lines` node."""

    def __init__(self, positions: np.ndarray, *, length: int = 30, color: Color = (0.3, 0.3, 0.3),
                 name: str = "trails") -> None:
        self.positions = np.asarray(positions, dtype=float)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise ValueError(f"TrailView: positions must be (F, K, 3), got {self.positions.shape}")
        self.length, self.color = int(length), as_color(color)
        self.node = Lines(name=name)

    def update(self, frame: int) -> None:
        self.node.set_segments(*trail_segments(self.positions, frame, self.length, self.color))
