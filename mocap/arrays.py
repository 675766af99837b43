"""Read-only array copies for frozen dataclasses: a frozen dataclass around a shared mutable array is
not frozen, so every specification copies its arrays in, checks their shape and marks them read-only."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["frozen_array"]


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
