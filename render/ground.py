"""The ground: a z = 0 plane with a grid, the X/Y axes drawn on it, and an axis triad with Z up."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from render.drawlist import Batch
from render.geometry import Mesh, arrow
from render.material import Color, Material, as_color
from render.transforms import matrix_from_axis_angle, matrix_from_scale

__all__ = ["DEFAULT_GROUND", "Ground", "axis_triad", "ground_centre", "ground_lines", "ground_quad"]

AXIS_COLORS = np.array([[0.85, 0.2, 0.2], [0.2, 0.7, 0.25], [0.2, 0.35, 0.9]])  # X, Y, Z (up)


@dataclass(frozen=True)
class Ground:
    """How the ground is drawn.

    extent : half side of the ground square, metres, centred under the camera's view
    spacing : grid spacing, metres; the grid lines through the origin are the X (red) and Y (green) axes
    line_extent : half side of the square the grid lines cover (the far ones only add fogged clutter)
    axes : draw an X/Y/Z arrow triad of ``axis_length`` metres at the origin (Z, the up axis, in blue)
    fog_range : camera depths (metres) over which the ground fades into the background colour
    """

    extent: float = 30.0
    spacing: float = 1.0
    line_extent: float = 18.0
    base: Color = (0.78, 0.78, 0.76)
    line: Color = (0.45, 0.45, 0.45)
    axes: bool = True
    axis_length: float = 0.5
    fog_range: tuple[float, float] = (12.0, 30.0)
    material: Material = Material(ambient=0.55, diffuse=0.6, specular=0.0, shininess=1.0)

    def __post_init__(self) -> None:
        if min(self.extent, self.line_extent, self.spacing, self.axis_length) <= 0:
            raise ValueError(f"Ground: extent, line_extent, spacing and axis_length must be positive, got "
                             f"{self.extent}, {self.line_extent}, {self.spacing}, {self.axis_length}")
        if self.line_extent / self.spacing > 500:
            raise ValueError(f"Ground: {self.extent / self.spacing:.0f} grid lines each way is too many; "
                             "increase spacing or reduce extent")
        object.__setattr__(self, "base", as_color(self.base))
        object.__setattr__(self, "line", as_color(self.line))


DEFAULT_GROUND = Ground()


@lru_cache(maxsize=1)
def _unit_arrow() -> Mesh:
    return arrow(1.0, 0.012, head=0.18)


AXIS_MATERIAL = Material(specular=0.1)


@lru_cache(maxsize=8)
def axis_triad(length: float = 0.5, material: Material = AXIS_MATERIAL) -> Batch:
    """Three arrows at the origin along +X, +Y and +Z (the up axis), one mesh drawn 3 times
    (cached: the renderer only reads it)."""
    eye = np.eye(3)
    rot = np.stack([
        matrix_from_axis_angle(eye[1], np.pi / 2),   # +Z -> +X
        matrix_from_axis_angle(eye[0], -np.pi / 2),  # +Z -> +Y
        np.eye(4),
    ])
    return Batch(_unit_arrow(), material, rot @ matrix_from_scale(length), AXIS_COLORS.copy(), np.zeros(3))


def ground_centre(world_T_camera: np.ndarray, ground: Ground) -> np.ndarray:
    """Where to centre the ground square ``(2,)``: under what the camera looks at (at most half the
    extent away), snapped to the grid so the lines stay put as the camera moves."""
    fwd = world_T_camera[:3, 2]
    eye = world_T_camera[:3, 3]
    t = -eye[2] / fwd[2] if fwd[2] < -1e-6 else ground.extent * 0.5
    focus = eye + fwd * min(t, ground.extent * 0.5)
    return np.round(focus[:2] / ground.spacing) * ground.spacing


def ground_quad(corners: np.ndarray, color: Color) -> np.ndarray:
    """Vertices ``(4, 5)`` float32 (x, y, r, g, b) of a ground quadrilateral, triangle-strip order."""
    out = np.empty((4, 5), np.float32)
    out[:, :2] = corners
    out[:, 2:] = color
    return out


def ground_lines(centre: np.ndarray, ground: Ground) -> np.ndarray:
    """Grid line vertices ``(2 L, 5)`` float32 (x, y, r, g, b) over the square around ``centre``;
    the lines through the origin are coloured as the X (red) and Y (green) axes."""
    e, s = min(ground.line_extent, ground.extent), ground.spacing
    n = int(np.floor(e / s + 1e-9))
    rows = []
    for axis in (0, 1):  # axis 0: lines along X at fixed y; axis 1: lines along Y at fixed x
        fixed = centre[1 - axis] + np.arange(-n, n + 1) * s
        a = np.empty((len(fixed), 2, 5), np.float32)
        a[:, 0, axis], a[:, 1, axis] = centre[axis] - e, centre[axis] + e
        a[:, :, 1 - axis] = fixed[:, None]
        a[:, :, 2:] = ground.line
        a[np.abs(fixed) < 1e-6 * s, :, 2:] = AXIS_COLORS[axis]
        rows.append(a.reshape(-1, 5))
    return np.concatenate(rows)
