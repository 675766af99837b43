"""Which capture column carries which marker of a marker set (labels matched exactly, then loosely)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from mocap.errors import SpecificationError
from mocap.labels import match_labels

__all__ = ["MarkerMatch", "match_marker_names"]


class MarkerMatch(NamedTuple):
    """How the capture's marker names map onto the marker set's.

    indices : ndarray (M,) int, the capture column of each marker-set marker, −1 where missing
    matched : marker-set names found in the capture
    missing : marker-set names the capture does not have (their weight is 0 throughout)
    unknown : capture names the marker set does not have (ignored)
    renamed : capture name → marker-set name, where they matched only after normalisation (a
        ``subject:`` prefix dropped, case or separators ignored)
    """

    indices: np.ndarray
    matched: tuple[str, ...]
    missing: tuple[str, ...]
    unknown: tuple[str, ...]
    renamed: dict

    def describe(self) -> str:
        parts = [f"{len(self.matched)} of {len(self.indices)} marker-set markers found in the capture"]
        if self.missing:
            parts.append(f"missing from the capture: {', '.join(self.missing)}")
        if self.unknown:
            parts.append(f"not in the marker set (ignored): {', '.join(self.unknown)}")
        if self.renamed:
            parts.append("matched loosely: " + ", ".join(f"{a} -> {b}" for a, b in self.renamed.items()))
        return "; ".join(parts)


def match_marker_names(capture_names: Sequence[str], marker_names: Sequence[str], *, minimum: int = 3,
                       source: str | None = None) -> MarkerMatch:
    """Match capture labels to marker-set names by the project's one label normaliser
    (:func:`mocap.labels.match_labels`: exactly, then without a ``subject:`` prefix, then ignoring case,
    then ignoring separators). Raises :class:`SpecificationError` naming the missing and unknown markers
    when fewer than ``minimum`` match."""
    capture = [str(n) for n in capture_names]
    names = [str(n) for n in marker_names]
    labels = match_labels(capture, names)
    indices = labels.indices(capture, names)
    renamed = {labels.pairs[n]: n for n in names if n in labels.pairs and labels.rules[n] != "exact"}
    matched = tuple(n for n, i in zip(names, indices) if i >= 0)
    missing = tuple(n for n, i in zip(names, indices) if i < 0)
    used = {int(i) for i in indices if i >= 0}
    unknown = tuple(n for c, n in enumerate(capture) if c not in used)
    match = MarkerMatch(indices, matched, missing, unknown, renamed)
    if len(matched) < minimum:
        where = f"{source}: " if source else ""
        raise SpecificationError(
            f"{where}the capture and the marker set share only {len(matched)} marker name(s) "
            f"(need at least {minimum}); {match.describe()}")
    return match
