"""OpenSim's one-variable functions (``Constant``, ``LinearFunction``, ``PolynomialFunction``,
``SimmSpline``, ``PiecewiseLinearFunction``, ``MultiplierFunction``) as one representation: a
piecewise polynomial. (OpenSim 4 reads a ``NaturalCubicSpline`` element as a ``SimmSpline``: it
renames the type on load, so :mod:`mocap.osim.function_xml` does the same.)

Every function becomes :class:`PiecewisePolynomial`: pieces separated by increasing ``breaks``, piece
``k`` is ``Σₚ coefs[k, p] · (x − origins[k])ᵖ``. The numpy evaluation here and the CasADi one in
``retarget.opensim`` read the same pieces, so both are exact copies of OpenSim's evaluation,
including its extrapolation beyond the data: splines and piecewise-linear functions continue along
the end slope (``SimmSpline::calcValue``), which is one more linear piece at each end.

``SimmSpline`` is the cubic spline of Forsythe, Malcolm & Moler (*Computer Methods for Mathematical
Computations*, 1977), whose end conditions match the third derivative of the cubic through the
first (last) four points; :func:`fmm_spline_coefficients` computes it as OpenSim does. With two
points it is a straight line; with three, the end third derivatives are zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "PiecewisePolynomial",
    "constant",
    "fmm_spline_coefficients",
    "linear",
    "piecewise_linear",
    "polynomial",
    "simm_spline",
]

#: OpenSim's smallest interval between spline knots (``TINY_NUMBER`` in SimmSpline.cpp).
TINY = 1e-7


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """A function of one variable made of polynomial pieces.

    Attributes
    ----------
    breaks : ndarray (K-1,), increasing; piece k covers ``[breaks[k-1], breaks[k])`` (open ends at ±∞)
    origins : ndarray (K,), each piece's expansion point
    coefs : ndarray (K, P), ``coefs[k, p]`` multiplies ``(x − origins[k])ᵖ``
    kind : str, the OpenSim element it came from (for messages)
    """

    breaks: np.ndarray
    origins: np.ndarray
    coefs: np.ndarray
    kind: str = "function"

    def __post_init__(self) -> None:
        breaks, origins, coefs = (_frozen(self.breaks).reshape(-1), _frozen(self.origins).reshape(-1),
                                  _frozen(self.coefs))
        if coefs.ndim != 2 or coefs.shape[0] != origins.shape[0] or breaks.shape[0] != origins.shape[0] - 1:
            raise ValueError(f"pieces do not match: breaks {breaks.shape}, origins {origins.shape}, "
                             f"coefs {coefs.shape}")
        if np.any(np.diff(breaks) < 0):
            raise ValueError("breaks must be increasing")
        for name, value in (("breaks", breaks), ("origins", origins), ("coefs", coefs)):
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def is_constant(self) -> bool:
        return bool(np.all(self.coefs[:, 1:] == 0) and np.all(self.coefs[:, 0] == self.coefs[0, 0]))

    def scaled(self, factor: float) -> PiecewisePolynomial:
        """``factor · f`` (OpenSim's ``MultiplierFunction``)."""
        return PiecewisePolynomial(self.breaks, self.origins, self.coefs * float(factor), "MultiplierFunction")

    @property
    def is_unit_linear(self) -> bool:
        """An OpenSim ``LinearFunction`` of slope ±1 and intercept 0 (the coordinate as it is, or mirrored)."""
        return self.kind == "LinearFunction" and self.coefs.tolist() in ([[0.0, 1.0]], [[0.0, -1.0]])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Values at ``x`` (any shape; the result has the same shape)."""
        x = np.asarray(x, dtype=float)
        k = np.searchsorted(self.breaks, x, side="right")
        dx = x - self.origins[k]
        c = self.coefs[k]  # (..., P)
        out = c[..., -1]
        for p in range(self.coefs.shape[1] - 2, -1, -1):
            out = out * dx + c[..., p]
        return out

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """First derivative at ``x`` (the piece's own derivative; one-sided at a break)."""
        x = np.asarray(x, dtype=float)
        k = np.searchsorted(self.breaks, x, side="right")
        dx = x - self.origins[k]
        c = self.coefs[k]
        P = self.coefs.shape[1]
        out = np.zeros_like(dx)
        for p in range(P - 1, 0, -1):
            out = out * dx + p * c[..., p]
        return out


def _single(coefs: np.ndarray, kind: str) -> PiecewisePolynomial:
    """One polynomial piece about 0 with ``coefs`` from the constant term up."""
    return PiecewisePolynomial(np.zeros(0), np.zeros(1), coefs.reshape(1, -1), kind)


def constant(value: float) -> PiecewisePolynomial:
    return _single(np.array([float(value)]), "Constant")


def linear(slope: float, intercept: float) -> PiecewisePolynomial:
    """OpenSim's ``LinearFunction`` with ``<coefficients>slope intercept</coefficients>``."""
    return _single(np.array([float(intercept), float(slope)]), "LinearFunction")


def polynomial(coefficients: np.ndarray) -> PiecewisePolynomial:
    """OpenSim's ``PolynomialFunction``: coefficients from the highest power down to the constant."""
    c = np.asarray(coefficients, dtype=float).reshape(-1)[::-1]
    if c.size == 0:
        c = np.zeros(1)
    return _single(c, "PolynomialFunction")


def _spline_pieces(x: np.ndarray, y: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
                   kind: str) -> PiecewisePolynomial:
    """Pieces of a cubic spline with linear extrapolation along the end slopes ``b[0]``, ``b[-1]``."""
    n = x.size
    coefs = np.zeros((n + 1, 4))
    origins = np.empty(n + 1)
    coefs[0, :2] = (y[0], b[0])
    origins[0] = x[0]
    coefs[1:n, 0], coefs[1:n, 1], coefs[1:n, 2], coefs[1:n, 3] = y[:-1], b[:-1], c[:-1], d[:-1]
    origins[1:n] = x[:-1]
    coefs[n, :2] = (y[-1], b[-1])
    origins[n] = x[-1]
    return PiecewisePolynomial(x, origins, coefs, kind)


def fmm_spline_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b, c, d)`` of the Forsythe–Malcolm–Moler cubic spline through ``(x, y)`` (n ≥ 2 points).

    On ``[x[i], x[i+1]]`` the spline is ``y[i] + b[i]·t + c[i]·t² + d[i]·t³`` with ``t = x − x[i]``;
    ``b[n-1]`` is the slope at the last knot. Intervals shorter than 1e-7 count as 1e-7, as in OpenSim.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    b, c, d = np.zeros(n), np.zeros(n), np.zeros(n)
    if n == 2:
        b[:] = (y[1] - y[0]) / max(TINY, x[1] - x[0])
        return b, c, d
    h = np.maximum(TINY, np.diff(x))  # interval lengths (the off-diagonal of the system)
    d[:-1] = h
    slopes = (y[1:] - y[:-1]) / h
    b[1:-1] = 2.0 * (h[:-1] + h[1:])  # diagonal
    c[1:-1] = slopes[1:] - slopes[:-1]  # right-hand side
    b[0], b[-1] = -h[0], -h[-1]
    if n > 3:
        # end conditions: the third derivative of the cubic through the first (last) four points,
        # from divided differences
        c0 = c[2] / max(TINY, x[3] - x[1]) - c[1] / max(TINY, x[2] - x[0])
        cn = c[n - 2] / max(TINY, x[n - 1] - x[n - 3]) - c[n - 3] / max(TINY, x[n - 2] - x[n - 4])
        c[0] = c0 * h[0] ** 2 / max(TINY, x[3] - x[0])
        c[-1] = -cn * h[-1] ** 2 / max(TINY, x[n - 1] - x[n - 4])
    for i in range(1, n):  # forward elimination of the tridiagonal system
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[-1] /= b[-1]
    for i in range(n - 2, -1, -1):  # back substitution
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[-1] = slopes[-1] + h[-1] * (c[-2] + 2.0 * c[-1])
    b[:-1] = slopes - h * (c[1:] + 2.0 * c[:-1])
    d[:-1] = (c[1:] - c[:-1]) / h
    c *= 3.0
    d[-1] = d[-2]
    return b, c, d


def _check_points(x: np.ndarray, y: np.ndarray, kind: str, minimum: int = 2) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if x.size != y.size:
        raise ValueError(f"{kind}: {x.size} x values but {y.size} y values")
    if x.size < minimum:
        raise ValueError(f"{kind}: needs at least {minimum} points, found {x.size}")
    if np.any(np.diff(x) < 0):
        raise ValueError(f"{kind}: x values must be increasing")
    return x, y


def simm_spline(x: np.ndarray, y: np.ndarray, kind: str = "SimmSpline") -> PiecewisePolynomial:
    """OpenSim's ``SimmSpline`` through ``(x, y)``, extrapolated along its end slopes."""
    x, y = _check_points(x, y, kind)
    return _spline_pieces(x, y, *fmm_spline_coefficients(x, y), kind)


def piecewise_linear(x: np.ndarray, y: np.ndarray) -> PiecewisePolynomial:
    """OpenSim's ``PiecewiseLinearFunction``: straight segments, the end segments extended."""
    x, y = _check_points(x, y, "PiecewiseLinearFunction")
    slopes = (y[1:] - y[:-1]) / np.maximum(TINY, np.diff(x))
    coefs = np.zeros((x.size + 1, 2))
    origins = np.concatenate([[x[0]], x[:-1], [x[-1]]])
    coefs[0] = (y[0], slopes[0])
    coefs[1:-1, 0], coefs[1:-1, 1] = y[:-1], slopes
    coefs[-1] = (y[-1], slopes[-1])
    return PiecewisePolynomial(x, origins, coefs, "PiecewiseLinearFunction")
