"""The one shadow-casting directional light."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.material import Color, as_color

__all__ = ["DEFAULT_LIGHT", "DirectionalLight"]


@dataclass(frozen=True)
class DirectionalLight:
    """A light at infinity shining along ``direction`` (the way the light travels, world frame).

    ``sky`` and ``ground`` are the hemisphere ambient colours (up-facing surfaces get ``sky``).
    ``shadows`` turns the shadow map on; ``shadow_size`` is its resolution in texels (the map is fitted
    around what is drawn: 512 gives a few millimetres per texel on a figure; each doubling costs
    about 2.5 times as much on llvmpipe).
    """

    direction: tuple[float, float, float] = (-0.35, 0.45, -1.0)
    color: Color = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    sky: Color = (0.85, 0.88, 0.95)
    ground: Color = (0.45, 0.42, 0.40)
    shadows: bool = True
    shadow_size: int = 512

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or not np.linalg.norm(d) > 1e-9:
            raise ValueError(f"DirectionalLight.direction must be a non-zero 3-vector, got {self.direction!r}")
        object.__setattr__(self, "direction", tuple(float(x) for x in d / np.linalg.norm(d)))
        for name in ("color", "sky", "ground"):
            object.__setattr__(self, name, as_color(getattr(self, name)))
        if self.intensity < 0:
            raise ValueError(f"DirectionalLight.intensity must be >= 0, got {self.intensity}")
        if not (16 <= self.shadow_size <= 8192):
            raise ValueError(f"DirectionalLight.shadow_size must be in [16, 8192], got {self.shadow_size}")

    def rotated(self, world_R_light: np.ndarray) -> DirectionalLight:
        """The same light with its direction expressed through a node's world rotation ``(3, 3)``."""
        d = np.asarray(world_R_light, float)[:3, :3] @ np.asarray(self.direction)
        return DirectionalLight(tuple(d), self.color, self.intensity, self.sky, self.ground,
                                self.shadows, self.shadow_size)


DEFAULT_LIGHT = DirectionalLight()
