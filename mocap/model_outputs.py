"""What a capture file holds besides markers: a model's outputs (joint angles, forces, moments, powers, axes).

Plug-in Gait and CGM write their results into a C3D file as POINTs, beside the markers: a joint
angle is a "point" whose x, y, z are three angles in degrees, a segment's axes are four points
(origin, anterior, lateral, proximal). Counted as markers they distort gap statistics, the up-axis
guess and fits, so readers keep them apart in a :class:`ModelOutputs` attached to
:attr:`mocap.markers.Trajectories.model_outputs`.

Values are as the file stores them (``units`` per kind, e.g. ``{"angle": "deg"}``), not converted:
an angle is not a length. Position-like kinds (``"segment_axis"``) are converted to the markers'
frame (metres, Z up) like markers, so they can be drawn with them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.labels import normalise_label

__all__ = ["KINDS", "POSITION_KINDS", "AngleComparison", "ModelOutputs", "compare_angles"]

#: Kinds of model output the readers recognise.
KINDS = ("angle", "force", "moment", "power", "scalar", "reaction", "segment_axis", "virtual", "other")
#: Kinds whose values are positions (converted to metres, Z up like markers).
POSITION_KINDS = ("segment_axis", "virtual")


@dataclass(frozen=True, eq=False)
class ModelOutputs:
    """K model outputs over F frames, read-only.

    Attributes
    ----------
    names : tuple of str, length K, unique (the file's labels, made unique)
    kinds : tuple of str, length K, each one of :data:`KINDS`
    values : ndarray (F, K, 3), float, read-only; NaN where the file marks a sample invalid.
        Units per kind in ``units``; position kinds in metres, Z up.
    units : dict kind -> unit text as the file states it (``"deg"``, ``"N"``, ``"Nmm"``, ``"W"``)
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    values: np.ndarray
    units: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names, kinds = tuple(self.names), tuple(self.kinds)
        if len(set(names)) != len(names):
            raise SpecificationError("model output names must be unique")
        if len(kinds) != len(names):
            raise SpecificationError(f"{len(names)} names but {len(kinds)} kinds")
        bad = sorted({k for k in kinds if k not in KINDS})
        if bad:
            raise SpecificationError(f"unknown model output kind(s) {', '.join(bad)}; known: {', '.join(KINDS)}")
        v = np.array(self.values, dtype=float, copy=True)
        if v.ndim != 3 or v.shape[1:] != (len(names), 3):
            raise SpecificationError(f"values must have shape (F, {len(names)}, 3), got {v.shape}")
        v.flags.writeable = False
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "units", dict(self.units))

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    def of_kind(self, kind: str) -> ModelOutputs:
        """Only the outputs of one kind (``"angle"``, …)."""
        idx = [i for i, k in enumerate(self.kinds) if k == kind]
        return self.take(idx)

    def take(self, indices: Sequence[int]) -> ModelOutputs:
        idx = list(indices)
        return ModelOutputs(tuple(self.names[i] for i in idx), tuple(self.kinds[i] for i in idx),
                            self.values[:, idx], self.units)

    def frames(self, sl: slice) -> ModelOutputs:
        return ModelOutputs(self.names, self.kinds, self.values[sl], self.units)

    def get(self, name: str) -> np.ndarray:
        """Values ``(F, 3)`` of one output; a :class:`SpecificationError` lists the names if absent."""
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise SpecificationError(f"no model output {name!r}; outputs: {', '.join(self.names)}") from None


class AngleComparison(NamedTuple):
    """How one stored angle output compares with given joint angles over the frames both have.

    ``rms_deg``, ``mean_diff_deg`` (given − stored), ``max_abs_deg`` and ``correlation`` are
    ``(3,)`` per component (NaN where a component has fewer than 2 common frames or no variance).
    """

    name: str
    frames: int
    rms_deg: np.ndarray
    mean_diff_deg: np.ndarray
    max_abs_deg: np.ndarray
    correlation: np.ndarray


def compare_angles(outputs: ModelOutputs, angles_deg: Mapping[str, np.ndarray]) -> list[AngleComparison]:
    """Compare the angle outputs a file stores (Plug-in Gait ``LKneeAngles`` …) with given joint angles.

    Parameters
    ----------
    outputs : the file's model outputs (only ``kind == "angle"`` entries are compared)
    angles_deg : output name -> ndarray (F, 3), degrees, in the same component order and sign
        convention as the stored output (PiG: flexion, adduction/abduction, rotation), NaN where absent;
        a component NaN in every frame is not compared (its figures are NaN) and does not drop frames.
        Names are matched after :func:`mocap.labels.normalise_label` (subject prefixes, case).

    Returns
    -------
    One :class:`AngleComparison` per name found in both, in the order of ``angles_deg``. The
    difference is wrapped to (−180, 180] so a 359° vs −1° pair counts as 0°.
    """
    stored = {normalise_label(n): k for k, (n, kind) in enumerate(zip(outputs.names, outputs.kinds))
              if kind == "angle"}
    out = []
    for name, given in angles_deg.items():
        k = stored.get(normalise_label(name))
        if k is None:
            continue
        g = np.asarray(given, dtype=float)
        s = outputs.values[:, k]
        if g.shape != s.shape:
            raise SpecificationError(f"angles for {name!r} have shape {g.shape}; the file's have {s.shape}")
        d = (g - s + 180.0) % 360.0 - 180.0  # (F, 3)
        given_components = np.isfinite(g).any(axis=0)  # a component NaN in every frame is not compared
        ok = np.isfinite(d[:, given_components]).all(axis=1) & given_components.any()
        n = int(ok.sum())
        with np.errstate(all="ignore"):
            dd = d[ok]
            rms = np.sqrt(np.mean(dd**2, axis=0)) if n else np.full(3, np.nan)
            mean = dd.mean(axis=0) if n else np.full(3, np.nan)
            mx = np.abs(dd).max(axis=0) if n else np.full(3, np.nan)
            corr = np.array([np.corrcoef(g[ok, c], s[ok, c])[0, 1] if n > 1 and np.std(g[ok, c]) > 0
                             and np.std(s[ok, c]) > 0 else np.nan for c in range(3)])
        out.append(AngleComparison(outputs.names[k], n, rms, mean, mx, corr))
    return out
