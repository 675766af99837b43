"""OpenSim function elements (``<SimmSpline>``, ``<LinearFunction>`` …) read into piecewise polynomials."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from mocap.osim import functions as fn
from mocap.osim.functions import PiecewisePolynomial
from mocap.osim.xmltext import Where, floats, number

__all__ = ["FUNCTION_TAGS", "find_function", "read_function"]

#: The function elements this reader understands.
FUNCTION_TAGS = ("Constant", "LinearFunction", "PolynomialFunction", "SimmSpline", "NaturalCubicSpline",
                 "PiecewiseLinearFunction", "MultiplierFunction")

#: OpenSim function elements that exist but are not supported here (named in the error).
_KNOWN_UNSUPPORTED = ("GCVSpline", "StepFunction", "PiecewiseConstantFunction", "ExpressionBasedFunction",
                      "MultivariatePolynomialFunction", "Sine", "SmoothSegmentedFunction")


def find_function(owner: ET.Element, where: Where, wrapper: str = "function") -> ET.Element | None:
    """The function element of ``owner``: a child ``<wrapper>`` holding one (OpenSim 3.x, and 4.x
    inside ``MultiplierFunction``), or a direct child function element (OpenSim 4.x)."""
    holder = owner.find(wrapper)
    candidates = list(holder) if holder is not None else list(owner)
    for child in candidates:
        if child.tag in FUNCTION_TAGS or child.tag in _KNOWN_UNSUPPORTED:
            return child
    if holder is not None and len(holder):
        raise where.inside(holder).error(
            f"unsupported function <{holder[0].tag}>; supported: {', '.join(FUNCTION_TAGS)}")
    return None


def read_function(element: ET.Element, where: Where) -> PiecewisePolynomial:
    """One function element as a :class:`PiecewisePolynomial`."""
    here = where.inside(element)
    tag = element.tag
    try:
        if tag == "Constant":
            return fn.constant(number(element, "value", here))
        if tag == "LinearFunction":
            c = floats(element, "coefficients", here, 2)
            return fn.linear(c[0], c[1])
        if tag == "PolynomialFunction":
            return fn.polynomial(floats(element, "coefficients", here))
        if tag in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction"):
            x, y = floats(element, "x", here), floats(element, "y", here)
            if tag == "PiecewiseLinearFunction":
                return fn.piecewise_linear(x, y)
            # OpenSim 4 renames NaturalCubicSpline to SimmSpline when it reads a file: the same spline
            return fn.simm_spline(x, y, tag)
        if tag == "MultiplierFunction":
            inner = find_function(element, here)
            if inner is None:
                raise here.error("MultiplierFunction has no <function>")
            return read_function(inner, here).scaled(number(element, "scale", here, 1.0))
    except ValueError as exc:
        raise here.error(str(exc)) from None
    raise here.error(f"unsupported function <{tag}>; supported: {', '.join(FUNCTION_TAGS)}")
