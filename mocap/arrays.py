"""Read-only array copies for frozen dataclasses: a frozen dataclass around a shared mutable array is
not frozen, so every specification copies its arrays in, checks their shape and marks them read-only."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["frozen_array", "vector3"]


def frozen_array(a: Any, dtype: Any = float, *, shape: Sequence[int | str] | None = None,
                 what: str = "array") -> np.ndarray:
    """A read-only copy of ``a`` as ``dtype``.

    ``shape`` (optional) is checked: an int entry must match exactly, a str entry (``"N"``, ``"F"``)
    is any length and names the axis in the message, which starts with ``what``; a mismatch raises
    ``ValueError`` naming the expected and the observed shape.
    """
    out = np.array(a, dtype=dtype, copy=True)
    if shape is not None:
        ok = out.ndim == len(shape) and all(isinstance(s, str) or s == n for s, n in zip(shape, out.shape))
        if not ok:
            expected = ", ".join(str(s) for s in shape)
            raise ValueError(f"{what}: expected shape ({expected}), got {out.shape}")
    out.flags.writeable = False
    return out


def vector3(a: npt.ArrayLike) -> tuple[float, float, float]:
    """The three floats of a 3-vector ``a (3,)`` (an offset or a point a specification keeps as a tuple).

    Raises ``ValueError`` unless ``a`` has shape ``(3,)``.
    """
    v = np.asarray(a, dtype=float)
    if v.shape != (3,):
        raise ValueError(f"vector3: expected shape (3,), got {v.shape}")
    return float(v[0]), float(v[1]), float(v[2])
