"""Colour maps for mocap views: marker residuals as traffic lights, palettes for skeletons."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from render.material import Color, as_color

__all__ = ["SKELETON_COLORS", "ResidualColors", "marker_residuals", "marker_rms", "residual_colors"]

#: Colours of successive panels' skeletons: blue (source), orange (retargeted), purple, teal.
SKELETON_COLORS: tuple[Color, ...] = ((0.25, 0.45, 0.85), (0.95, 0.55, 0.15), (0.6, 0.35, 0.75), (0.2, 0.65, 0.6))


@dataclass(frozen=True)
class ResidualColors:
    """Residual thresholds (metres) and the colours of the three bands.

    ``residual <= good`` is ``ok_color`` (green), ``<= bad`` is ``warn_color`` (yellow), larger is
    ``bad_color`` (red); an unknown (NaN) residual gets ``unknown_color``.
    """

    good: float = 0.020
    bad: float = 0.040
    ok_color: Color = (0.15, 0.8, 0.25)
    warn_color: Color = (0.95, 0.8, 0.1)
    bad_color: Color = (0.9, 0.15, 0.1)
    unknown_color: Color = (0.85, 0.3, 0.85)

    def __post_init__(self) -> None:
        if not (0.0 < self.good <= self.bad):
            raise ValueError(f"ResidualColors: need 0 < good <= bad (metres), got good={self.good}, bad={self.bad}")
        for name in ("ok_color", "warn_color", "bad_color", "unknown_color"):
            object.__setattr__(self, name, as_color(getattr(self, name)))


def residual_colors(residuals: np.ndarray, bands: ResidualColors = ResidualColors()) -> np.ndarray:
    """RGB colours ``(..., 3)`` in [0, 1] for residuals ``(...)`` metres (NaN -> ``unknown_color``)."""
    r = np.asarray(residuals, dtype=float)
    palette = np.array([bands.ok_color, bands.warn_color, bands.bad_color, bands.unknown_color])
    band = np.where(r <= bands.good, 0, np.where(r <= bands.bad, 1, 2))
    band = np.where(np.isnan(r), 3, band)
    return palette[band]


def marker_residuals(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    """Distances ``(F, M)`` metres between measured and model markers ``(F, M, 3)``; NaN if missing."""
    measured = np.asarray(measured, dtype=float)
    model = np.asarray(model, dtype=float)
    if measured.shape != model.shape or measured.shape[-1] != 3:
        raise ValueError(f"marker_residuals: measured {measured.shape} and model {model.shape} must both be (F, M, 3)")
    return np.linalg.norm(measured - model, axis=-1)


def marker_rms(residuals: np.ndarray) -> np.ndarray:
    """Root-mean-square residual per frame ``(F,)`` metres over the markers present (NaN if none)."""
    r = np.asarray(residuals, dtype=float)
    present = np.isfinite(r)
    n = present.sum(axis=-1)
    ss = np.where(present, r, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(ss.sum(axis=-1) / np.maximum(n, 1)), np.nan)
