"""Reading OpenSim's XML values: numbers, vectors and flags, with errors that name the place."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mocap.errors import FormatError

__all__ = ["Where", "child_text", "describe", "flag", "floats", "number"]


def describe(element: ET.Element) -> str:
    """``CustomJoint 'knee_r'`` (the tag and, if it has one, the name)."""
    name = element.get("name")
    return f"{element.tag} {name!r}" if name else element.tag


class Where:
    """A file and a path of elements inside it, for error messages."""

    def __init__(self, path: str | Path | None, place: str = ""):
        self.path = path
        self.place = place

    def inside(self, element: ET.Element | str) -> Where:
        part = element if isinstance(element, str) else describe(element)
        return Where(self.path, f"{self.place} / {part}" if self.place else part)

    def error(self, problem: str) -> FormatError:
        return FormatError(self.path, self.place or None, problem)


def child_text(element: ET.Element, tag: str, where: Where, default: str | None = None) -> str:
    """The stripped text of ``element``'s child ``tag``; ``default`` when absent (an error if None)."""
    child = element.find(tag)
    if child is None:
        if default is None:
            raise where.error(f"<{tag}> is missing")
        return default
    return (child.text or "").strip()


def _parse_float(token: str, where: Where, tag: str) -> float:
    low = token.lower()
    if low in ("inf", "infinity", "+inf"):
        return math.inf
    if low in ("-inf", "-infinity"):
        return -math.inf
    try:
        return float(token)
    except ValueError:
        raise where.error(f"<{tag}>: {token!r} is not a number") from None


def floats(element: ET.Element, tag: str, where: Where, count: int | None = None,
           default: list[float] | None = None) -> np.ndarray:
    """The whitespace-separated numbers of child ``tag`` (``count`` of them when given)."""
    child = element.find(tag)
    if child is None:
        if default is None:
            raise where.error(f"<{tag}> is missing")
        return np.array(default, dtype=float)
    values = np.array([_parse_float(t, where, tag) for t in (child.text or "").split()], dtype=float)
    if count is not None and values.size != count:
        raise where.error(f"<{tag}> must hold {count} numbers, found {values.size}")
    return values


def number(element: ET.Element, tag: str, where: Where, default: float | None = None) -> float:
    """The single number of child ``tag``."""
    values = floats(element, tag, where, None, None if default is None else [default])
    if values.size != 1:
        raise where.error(f"<{tag}> must hold one number, found {values.size}")
    return float(values[0])


def flag(element: ET.Element, tag: str, where: Where, default: bool) -> bool:
    """A ``true``/``false`` child (OpenSim also writes ``1``/``0``)."""
    child = element.find(tag)
    if child is None or not (child.text or "").strip():
        return default
    token = (child.text or "").strip().lower()
    if token in ("true", "1", "yes"):
        return True
    if token in ("false", "0", "no"):
        return False
    raise where.error(f"<{tag}> must be true or false, found {token!r}")
