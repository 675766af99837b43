"""Joint elements: OpenSim's joint types as spatial transforms, and the coordinates they own.

``CustomJoint`` gives its ``SpatialTransform`` explicitly. The other types are the fixed transforms
OpenSim builds for them (coordinate order as in the file's ``<coordinates>``):
``PinJoint`` rotation about Z; ``SliderJoint`` translation along X; ``UniversalJoint`` rotations
about X then Y; ``BallJoint`` and ``GimbalJoint`` rotations about X, Y, Z (body-fixed);
``FreeJoint`` those three rotations and translations along X, Y, Z; ``PlanarJoint`` a rotation
about Z and translations along X and Y; ``WeldJoint`` nothing.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from mocap.osim import functions as fn
from mocap.osim.function_xml import find_function, read_function
from mocap.osim.model import (
    COUPLED,
    ROTATIONAL,
    TRANSLATIONAL,
    Coordinate,
    TransformAxis,
)
from mocap.osim.xmltext import Where, child_text, flag, floats, number

__all__ = ["JOINT_TYPES", "joint_axes", "motion_types", "read_coordinate"]

_X, _Y, _Z = np.eye(3)

#: joint type -> (is_rotation, axis) per coordinate, in coordinate order
_STANDARD: dict[str, list[tuple[bool, np.ndarray]]] = {
    "WeldJoint": [],
    "PinJoint": [(True, _Z)],
    "SliderJoint": [(False, _X)],
    "UniversalJoint": [(True, _X), (True, _Y)],
    "BallJoint": [(True, _X), (True, _Y), (True, _Z)],
    "GimbalJoint": [(True, _X), (True, _Y), (True, _Z)],
    "FreeJoint": [(True, _X), (True, _Y), (True, _Z), (False, _X), (False, _Y), (False, _Z)],
    "PlanarJoint": [(True, _Z), (False, _X), (False, _Y)],
}

#: The joint elements this reader understands.
JOINT_TYPES = ("CustomJoint", *_STANDARD)

_AXIS_NAMES = ("rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3")


def read_coordinate(element: ET.Element, joint: str, where: Where) -> Coordinate:
    """A ``<Coordinate>`` (motion type set later from the joint's axes)."""
    here = where.inside(element)
    name = element.get("name")
    if not name:
        raise here.error("a Coordinate has no name")
    rng = floats(element, "range", here, 2, default=[-np.inf, np.inf])
    if flag(element, "prescribed", here, False):
        raise here.error("prescribed coordinates are not supported")
    return Coordinate(name=name, joint=joint, motion_type=ROTATIONAL,
                      default=number(element, "default_value", here, 0.0), range=rng,
                      clamped=flag(element, "clamped", here, False), locked=flag(element, "locked", here, False))


def _spatial_transform(element: ET.Element, where: Where) -> list[TransformAxis]:
    st = element.find("SpatialTransform")
    if st is None:
        raise where.error("CustomJoint has no <SpatialTransform>")
    here = where.inside(st)
    found = {ax.get("name"): ax for ax in st.findall("TransformAxis")}
    unknown = sorted(set(found) - set(_AXIS_NAMES), key=str)
    if unknown:
        raise here.error(f"unknown TransformAxis {unknown[0]!r}; expected {', '.join(_AXIS_NAMES)}")
    axes = []
    for k, name in enumerate(_AXIS_NAMES):
        if name not in found:
            continue
        ax = found[name]
        at = here.inside(ax)
        coords = child_text(ax, "coordinates", at, "").split()
        if len(coords) > 1:
            raise at.error(f"a TransformAxis of {len(coords)} coordinates ({' '.join(coords)}) is not supported")
        felem = find_function(ax, at)
        if felem is None:
            f = fn.linear(1.0, 0.0) if coords else fn.constant(0.0)  # OpenSim's defaults
        else:
            f = read_function(felem, at)
        coordinate = coords[0] if coords else None
        if coordinate is None or f.is_constant:
            value = float(f(np.zeros(1))[0])
            if value == 0.0:
                continue  # contributes nothing, whatever its axis
            coordinate, f = None, fn.constant(value)
        axis = floats(ax, "axis", at, 3)
        if not np.any(axis):
            raise at.error("the axis is zero")
        axes.append(TransformAxis(coordinate, axis, f, is_rotation=k < 3))
    return axes


def joint_axes(element: ET.Element, coordinates: list[str], where: Where) -> list[TransformAxis]:
    """The transform axes of a joint element of any supported type."""
    kind = element.tag
    if kind == "CustomJoint":
        axes = _spatial_transform(element, where)
        for ax in axes:
            if ax.coordinate is not None and ax.coordinate not in coordinates:
                raise where.error(f"TransformAxis uses coordinate {ax.coordinate!r}, which the joint does not own "
                                  f"(its coordinates: {', '.join(coordinates) or 'none'})")
        return axes
    if kind not in _STANDARD:
        raise where.error(f"unsupported joint type <{kind}>; supported: {', '.join(JOINT_TYPES)}")
    spec = _STANDARD[kind]
    if len(coordinates) != len(spec):
        raise where.error(f"a {kind} has {len(spec)} coordinates, found {len(coordinates)}")
    identity = fn.linear(1.0, 0.0)
    return [TransformAxis(c, axis, identity, is_rotation=rot) for c, (rot, axis) in zip(coordinates, spec)]


def motion_types(axes: list[TransformAxis], coordinates: list[str]) -> dict[str, str]:
    """OpenSim's motion type of each coordinate: rotational (translational) if the first rotation
    (else translation) axis it drives takes it as it is (``LinearFunction`` of slope ±1, intercept 0),
    coupled if through any other function (the patella's angle through a spline, a linear function
    of slope 0.5); a coordinate that drives nothing counts as rotational. Checked against OpenSim."""
    out = {}
    for name in coordinates:
        used = [ax for ax in axes if ax.coordinate == name]
        rot = [ax for ax in used if ax.is_rotation]
        first = rot[0] if rot else (used[0] if used else None)
        if first is None:
            out[name] = ROTATIONAL
        elif not first.function.is_unit_linear:
            out[name] = COUPLED
        else:
            out[name] = ROTATIONAL if rot else TRANSLATIONAL
    return out
