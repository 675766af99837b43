"""OpenSim's functions as piecewise polynomials (mocap.osim.functions): analytic properties here;
the comparison with OpenSim's own evaluation is in test_osim_model.py (slow, needs opensim)."""

from __future__ import annotations

import numpy as np
import pytest

from mocap.osim import functions as fn


@pytest.fixture
def knots():
    rng = np.random.default_rng(7)
    x = np.sort(rng.uniform(-2.0, 2.0, 9))
    return x, rng.normal(size=9)


def _second_derivative(f, x, h=1e-4):
    return (f(x + h) - 2 * f(x) + f(x - h)) / h**2


@pytest.mark.parametrize("make", [fn.simm_spline, fn.piecewise_linear])
def test_splines_pass_through_their_points(make, knots):
    x, y = knots
    np.testing.assert_allclose(make(x, y)(x), y, atol=1e-12)


def test_the_spline_is_twice_continuously_differentiable(knots):
    x, y = knots
    f = fn.simm_spline(x, y)
    inner = x[1:-1]
    eps = 1e-9
    np.testing.assert_allclose(f.derivative(inner - eps), f.derivative(inner + eps), atol=1e-6)
    left = _second_derivative(f, inner - 1e-3)
    right = _second_derivative(f, inner + 1e-3)
    np.testing.assert_allclose(left, right, atol=0.05 * np.abs(left).max())


def test_simm_spline_reproduces_a_cubic_exactly():
    # the Forsythe-Malcolm-Moler end conditions match the cubic through the end points' neighbours,
    # so a cubic is reproduced everywhere between the knots
    x = np.array([-1.0, -0.3, 0.2, 0.9, 1.5, 2.0])
    cubic = np.poly1d([0.7, -1.2, 0.4, 2.0])
    f = fn.simm_spline(x, cubic(x))
    t = np.linspace(-1.0, 2.0, 301)
    np.testing.assert_allclose(f(t), cubic(t), atol=1e-10)


@pytest.mark.parametrize("make", [fn.simm_spline, fn.piecewise_linear])
def test_extrapolation_continues_along_the_end_slope(make, knots):
    x, y = knots
    f = make(x, y)
    for end, out in ((x[0], x[0] - 0.7), (x[-1], x[-1] + 0.7)):
        slope = f.derivative(np.array([end]))[0]
        assert f(np.array([out]))[0] == pytest.approx(f(np.array([end]))[0] + slope * (out - end), abs=1e-12)


def test_two_point_spline_is_a_line():
    f = fn.simm_spline(np.array([0.0, 2.0]), np.array([1.0, 5.0]))
    np.testing.assert_allclose(f(np.array([-1.0, 0.5, 3.0])), [-1.0, 2.0, 7.0])


def test_polynomial_coefficients_run_from_the_highest_power():
    f = fn.polynomial(np.array([2.0, -1.0, 3.0]))  # 2x² − x + 3
    np.testing.assert_allclose(f(np.array([0.0, 1.0, 2.0])), [3.0, 4.0, 9.0])


def test_linear_constant_and_scaling():
    np.testing.assert_allclose(fn.linear(2.0, -1.0)(np.array([0.0, 3.0])), [-1.0, 5.0])
    assert fn.constant(4.0).is_constant
    np.testing.assert_allclose(fn.linear(1.0, 0.5).scaled(3.0)(np.array([1.0])), [4.5])


def test_derivative_matches_finite_differences(knots):
    x, y = knots
    f = fn.simm_spline(x, y)
    t = np.linspace(-2.5, 2.5, 97)
    h = 1e-6
    np.testing.assert_allclose(f.derivative(t), (f(t + h) - f(t - h)) / (2 * h), atol=1e-5)


def test_bad_points_are_refused():
    with pytest.raises(ValueError, match="at least 2 points"):
        fn.simm_spline(np.array([1.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="increasing"):
        fn.piecewise_linear(np.array([1.0, 0.0]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="y values"):
        fn.simm_spline(np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0]))
