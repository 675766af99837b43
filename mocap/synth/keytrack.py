"""Keyframed DOF curves by name: ``track.key(t, neck_flex=0.3)``, then ``track.apply(poser, times)``.

Each DOF has its own keys; between two keys it moves by minimum jerk and rests at every key, so a
curve never leaves the range its keys span (keys inside the joint limits keep the motion inside
them). Before its first key a DOF holds its value at time 0 (its neutral, given at construction).
"""

from __future__ import annotations

import numpy as np

from mocap.synth.curves import keyframes

__all__ = ["KeyTrack"]


class KeyTrack:
    """Keyframes of named DOFs (radians / metres) over time (seconds)."""

    def __init__(self, neutral: dict[str, float] | None = None):
        self._keys: dict[str, list[tuple[float, float]]] = {}
        self.neutral = dict(neutral or {})
        self.end = 0.0

    def key(self, t: float, **values: float) -> KeyTrack:
        """Key the given DOFs at time ``t``; ``{}`` in a name is not allowed here (use :meth:`both`)."""
        for name, v in values.items():
            keys = self._keys.setdefault(name, [(0.0, self.neutral.get(name, 0.0))])
            if t < keys[-1][0]:
                raise ValueError(f"keys of {name!r} must be in time order")
            keys.append((float(t), float(v)))
        self.end = max(self.end, float(t))
        return self

    def both(self, t: float, **values: float) -> KeyTrack:
        """Key ``name`` containing ``{}`` on both sides (``hip_{}_flex=0.3``)."""
        return self.key(t, **{k.format(s): v for k, v in values.items() for s in ("l", "r")})

    def hold(self, t: float, *names: str) -> KeyTrack:
        """Key the listed DOFs at ``t`` at their current (last keyed) values: a pause."""
        return self.key(t, **{n: self._keys.get(n, [(0.0, self.neutral.get(n, 0.0))])[-1][1] for n in names})

    def names(self) -> list[str]:
        return sorted(set(self._keys) | set(self.neutral))

    def value(self, name: str, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        keys = self._keys.get(name)
        if not keys:
            return np.full(t.shape, self.neutral.get(name, 0.0))
        times = np.array([k[0] for k in keys])
        vals = np.array([k[1] for k in keys])
        return keyframes(times, vals, t)

    def last(self, name: str) -> float:
        keys = self._keys.get(name)
        return keys[-1][1] if keys else self.neutral.get(name, 0.0)
