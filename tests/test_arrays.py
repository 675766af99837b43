"""mocap.arrays: the 3-vector tuples specifications keep."""

from __future__ import annotations

import numpy as np
import pytest

from mocap.arrays import vector3


def test_vector3_gives_three_python_floats():
    v = vector3(np.array([1, 2.5, -3], dtype=np.float32))
    assert v == (1.0, 2.5, -3.0)
    assert all(type(c) is float for c in v)


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [[1.0, 2.0, 3.0]]])
def test_vector3_refuses_anything_but_three_numbers(bad):
    with pytest.raises(ValueError, match=r"expected shape \(3,\)"):
        vector3(bad)
