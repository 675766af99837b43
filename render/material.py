"""Surface attributes: colours and Blinn–Phong materials (the seed's attribute-stack contents)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_COLOR", "DEFAULT_MATERIAL", "UNLIT", "Color", "Material", "as_color"]

#: An RGB colour, components in [0, 1] (sRGB-ish display values, no gamma applied).
Color = tuple[float, float, float]

#: The colour of a drawable when neither it nor any ancestor sets one.
DEFAULT_COLOR: Color = (0.7, 0.7, 0.7)


def as_color(c: object) -> Color:
    """Validate an RGB colour: three floats in [0, 1]. Raises ``ValueError`` naming what was given."""
    a = np.asarray(c, dtype=float)
    if a.shape != (3,) or not np.all((a >= 0.0) & (a <= 1.0)):
        raise ValueError(f"a colour is three floats in [0, 1] (r, g, b); got {c!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class Material:
    """Blinn–Phong shading parameters (colour is a separate, per-instance attribute).

    ``out = colour * (ambient * hemisphere + diffuse * max(n.l, 0) * shadow) +
    specular * max(n.h, 0) ** shininess * shadow``; ``unlit`` draws the flat colour.
    ``casts_shadow=False`` leaves the mesh out of the shadow map (unlit meshes never cast).
    """

    ambient: float = 0.35
    diffuse: float = 0.75
    specular: float = 0.25
    shininess: float = 32.0
    unlit: bool = False
    casts_shadow: bool = True

    def __post_init__(self) -> None:
        for name in ("ambient", "diffuse", "specular"):
            v = getattr(self, name)
            if not (0.0 <= v <= 4.0):
                raise ValueError(f"Material.{name} must be in [0, 4], got {v}")
        if not (1.0 <= self.shininess <= 1024.0):
            raise ValueError(f"Material.shininess must be in [1, 1024], got {self.shininess}")


DEFAULT_MATERIAL = Material()
#: Flat colour, no lighting: for pixel-exact tests and overlays.
UNLIT = Material(unlit=True)
