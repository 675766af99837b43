"""The NaN-skipping median and quantile against numpy's, on random arrays with holes and empty slices."""

import warnings

import numpy as np
import pytest

from mocap.nan_statistics import nanmedian, nanquantile


@pytest.mark.parametrize("axis", [0, 1, -1])
def test_nanmedian_equals_numpy_with_holes_and_empty_slices(axis):
    rng = np.random.default_rng(3)
    a = rng.normal(size=(7, 6, 5))
    a[rng.random(a.shape) < 0.4] = np.nan
    a[:, 2, :] = np.nan  # slices with no finite value along axes 0 and -1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanmedian(a, axis=axis)
    np.testing.assert_array_equal(np.isnan(nanmedian(a, axis=axis)), np.isnan(expected))
    np.testing.assert_allclose(nanmedian(a, axis=axis), expected, rtol=0, atol=1e-15)


def test_nanmedian_of_even_and_odd_counts():
    a = np.array([[1.0, 4.0], [3.0, np.nan], [2.0, 8.0], [np.nan, np.nan]])
    np.testing.assert_array_equal(nanmedian(a, axis=0), [2.0, 6.0])


@pytest.mark.parametrize("q", [0.0, 0.25, 0.5, 0.95, 1.0])
def test_nanquantile_is_numpy_nearest_rank(q):
    rng = np.random.default_rng(4)
    a = rng.normal(size=(41, 9))
    a[rng.random(a.shape) < 0.3] = np.nan
    expected = np.nanquantile(a, q, axis=0, method="nearest")
    np.testing.assert_allclose(nanquantile(a, q, axis=0), expected, rtol=0, atol=0)
