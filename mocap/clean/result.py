"""What cleaning returns: :class:`CleanResult` (cleaned trajectories, per-sample masks, the report)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mocap.markers import Trajectories

__all__ = ["METHODS", "CleanEvent", "CleanResult"]

#: Codes of :attr:`CleanResult.method`: what each sample of the cleaned capture is.
METHODS = ("measured", "missing", "spline", "rigid", "kinematic")


class CleanEvent(NamedTuple):
    """One thing found and repaired: ``kind`` is ``spike``, ``swap``, ``zero`` or ``frozen``.

    Frames ``[start, stop)`` (0-based in the capture), the markers' names (two for a swap), and the
    evidence: for a spike its prediction error (metres), for a swap the cost it saved (z² units),
    for zero/frozen samples the number of samples.
    """

    kind: str
    start: int
    stop: int
    markers: tuple[str, ...]
    evidence: float

    def to_dict(self) -> dict:
        return {"kind": self.kind, "start": self.start, "stop": self.stop, "markers": list(self.markers),
                "evidence": round(float(self.evidence), 6)}


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CleanResult:
    """The cleaned capture and what was done to every sample.

    Attributes
    ----------
    trajectories : Trajectories, cleaned (swaps undone, spikes removed, gaps filled where allowed);
        unfilled samples stay NaN. For a C3D source ``meta["residuals"]`` holds the file's residual
        for measured samples (moved with a swap) and the error estimate (file units) for filled ones.
    method : ndarray (F, M) uint8, index into :data:`METHODS`
    uncertainty : ndarray (F, M) metres, the error estimate of each filled sample (NaN elsewhere)
    removed : ndarray (F, M) bool, samples taken out as spikes, zeros or frozen (then maybe filled)
    source_marker : ndarray (F, M) int, the index of the input label whose measured sample sits here
        (differs from the column inside an undone swap); −1 where the sample is not measured
    events : tuple of :class:`CleanEvent`
    report : dict, JSON-able summary (see :func:`mocap.clean.clean_trajectories`)
    """

    trajectories: Trajectories
    method: np.ndarray
    uncertainty: np.ndarray
    removed: np.ndarray
    source_marker: np.ndarray
    events: tuple[CleanEvent, ...] = ()
    report: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.trajectories.positions.shape[:2]
        for name in ("method", "uncertainty", "removed", "source_marker"):
            a = getattr(self, name)
            if np.shape(a) != shape:
                raise ValueError(f"CleanResult.{name} must have shape {shape}, got {np.shape(a)}")
            object.__setattr__(self, name, _frozen(a))
        object.__setattr__(self, "events", tuple(self.events))

    def mask(self, method: str) -> np.ndarray:
        """``(F, M)`` bool: the samples whose :attr:`method` is ``method`` (one of :data:`METHODS`)."""
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; methods: {', '.join(METHODS)}")
        return self.method == METHODS.index(method)

    @property
    def filled(self) -> np.ndarray:
        """``(F, M)`` bool: samples filled by any method."""
        return self.method >= METHODS.index("spline")

    def events_of(self, kind: str) -> tuple[CleanEvent, ...]:
        return tuple(e for e in self.events if e.kind == kind)
