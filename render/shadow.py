"""Fitting the directional light's orthographic shadow frustum around what is drawn."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["light_clip_T_world", "shadow_footprint"]


def light_clip_T_world(direction: npt.ArrayLike, centre: npt.ArrayLike, radius: float) -> np.ndarray:
    """``(4, 4)`` orthographic light view-projection enclosing the sphere (``centre (3,)``, ``radius`` m).

    Light clip x, y, z = ``(axes . (p - centre)) / radius`` with the light's z axis along
    ``direction`` (the way the light travels), so the sphere maps into ``[-1, 1]^3``. Receivers beyond
    the far side (the ground under a figure) clamp to depth 1 in the shader and still get shadows.
    """
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, d)
    x /= np.linalg.norm(x)
    y = np.cross(d, x)
    r = max(float(radius), 1e-3)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = x / r, y / r, d / r
    m[:3, 3] = -m[:3, :3] @ np.asarray(centre, dtype=float)
    return m


def shadow_footprint(light_T_world: np.ndarray) -> np.ndarray | None:
    """Where shadows can fall on the ground: the light frustum's square swept along the light onto
    z = 0, as ``(4, 2)`` corners in triangle-strip order (metres), or None if the light is (nearly)
    horizontal. Only ground pixels inside it need shadow-map lookups."""
    m = np.asarray(light_T_world, dtype=float)
    rot_scaled = m[:3, :3]
    # world point of light-clip (x, y, z): p = M3^-1 ((x, y, z) - t)
    inv = np.linalg.inv(rot_scaled)
    d = inv @ np.array([0.0, 0.0, 1.0])  # direction of increasing light depth, world
    if abs(d[2]) < 1e-3:
        return None
    corners = []
    for x, y in ((-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)):
        p = inv @ (np.array([x, y, 0.0]) - m[:3, 3])
        t = -p[2] / d[2]
        corners.append((p + t * d)[:2])
    return np.array(corners)
