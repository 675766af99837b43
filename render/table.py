"""The seed's non-hierarchical scene: a table of symbols, each with scale, rotation, translation, colour.

``display()`` draws every row on its own: ``glLoadIdentity(); glTranslate(d); glRotate(θx, θy, θz);
glScale(s); draw_object()``, i.e. ``world_T_object = T(d) · Rx(θx) · Ry(θy) · Rz(θz) · S(s)``. No row
depends on another. :func:`table_drawlist` renders the table directly; :func:`table_to_scene` builds
the equivalent flat scene graph (one :class:`Transform` per row) which draws the same image.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from render.drawlist import BatchBuilder, DrawList
from render.geometry import Mesh
from render.material import DEFAULT_MATERIAL, Color, Material, as_color
from render.scene import Drawable, Group, Transform
from render.transforms import (
    matrix_from_euler_xyz,
    matrix_from_scale,
    matrix_from_translation,
)

__all__ = ["SymbolRow", "SymbolTable", "table_drawlist", "table_to_scene"]


def _vec3(v: Sequence[float], what: str) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"SymbolRow.{what}: expected three finite numbers, got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class SymbolRow:
    """One row of the table: which object, its scale (3,), rotation (3,) radians about X then Y then Z
    (the seed's ``θx, θy, θz``, applied as ``Rx · Ry · Rz``), translation (3,) metres, and colour."""

    symbol: str
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: Color = (0.7, 0.7, 0.7)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scale", _vec3(self.scale, "scale"))
        object.__setattr__(self, "rotation", _vec3(self.rotation, "rotation"))
        object.__setattr__(self, "translation", _vec3(self.translation, "translation"))
        object.__setattr__(self, "color", as_color(self.color))
        if any(s == 0 for s in self.scale):
            raise ValueError(f"SymbolRow {self.symbol!r}: a zero scale collapses the object")

    def world_T_object(self) -> np.ndarray:
        """``T(translation) @ Rx @ Ry @ Rz @ S(scale)``, (4, 4)."""
        return (matrix_from_translation(self.translation) @ matrix_from_euler_xyz(self.rotation)
                @ matrix_from_scale(self.scale))


@dataclass(frozen=True)
class SymbolTable:
    """The rows, in drawing order."""

    rows: tuple[SymbolRow, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", tuple(self.rows))

    def transforms(self) -> np.ndarray:
        """``(N, 4, 4)`` world transforms of the rows."""
        return np.stack([r.world_T_object() for r in self.rows]) if self.rows else np.zeros((0, 4, 4))


def _mesh(symbols: Mapping[str, Mesh], symbol: str) -> Mesh:
    try:
        return symbols[symbol]
    except KeyError:
        raise ValueError(f"unknown symbol {symbol!r}; the symbol table defines: {', '.join(sorted(symbols))}") from None


def table_drawlist(table: SymbolTable, symbols: Mapping[str, Mesh], material: Material = DEFAULT_MATERIAL,
                   ) -> DrawList:
    """Draw the table as the seed's ``display()`` does, row by row (rows of one symbol share a call)."""
    builder = BatchBuilder()
    for row in table.rows:
        builder.add(_mesh(symbols, row.symbol), material, row.world_T_object()[None],
                    np.array([row.color]), np.zeros(1))
    return DrawList(batches=builder.build())


def table_to_scene(table: SymbolTable, symbols: Mapping[str, Mesh], material: Material = DEFAULT_MATERIAL,
                   ) -> Group:
    """The equivalent flat scene graph: root -> one Transform per row -> a Drawable of its symbol."""
    root = Group(material=material, name="table")
    for i, row in enumerate(table.rows):
        root.add(Transform(row.world_T_object(), Drawable(_mesh(symbols, row.symbol)), color=row.color,
                           name=f"{i}:{row.symbol}"))
    return root
