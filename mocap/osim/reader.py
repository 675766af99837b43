"""Reading ``.osim`` files (OpenSim 4.x, and the 2.x/3.x layout with joints inside bodies) into an
:class:`~mocap.osim.model.OsimModel`.

Only kinematics is read: bodies, frames, joints, coordinates, coordinate couplers and markers.
Muscles, forces, geometry and controllers are ignored. Anything that changes the kinematics and is
not supported — a joint type, a function, an enforced constraint other than a coordinate coupler, a
closed loop — raises one :class:`~mocap.errors.FormatError` naming the file and the element.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mocap.errors import FormatError
from mocap.io.textfile import read_source
from mocap.osim.frames import FrameTable
from mocap.osim.function_xml import find_function, read_function
from mocap.osim.joint_xml import joint_axes, motion_types, read_coordinate
from mocap.osim.kinematics import transform_from_xyz
from mocap.osim.model import Coordinate, CoordinateCoupler, Joint, Marker, OsimModel
from mocap.osim.xmltext import Where, child_text, flag, floats, number

__all__ = ["parse_osim", "read_marker_set", "read_osim"]


def read_osim(path: str | Path) -> OsimModel:
    """Read an ``.osim`` file."""
    return parse_osim(read_source(path), source=Path(path))


def parse_osim(data: bytes, *, source: str | Path | None = None) -> OsimModel:
    """Parse ``.osim`` bytes."""
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise FormatError(source, f"line {exc.position[0]}", f"not well-formed XML: {exc}") from None
    where = Where(source)
    model_el = root if root.tag == "Model" else root.find("Model")
    if model_el is None:
        raise where.error(f"no <Model> element (the root is <{root.tag}>)")
    version = int(root.get("Version", "40000") or 40000) if root.tag == "OpenSimDocument" else 40000
    here = where.inside(model_el)
    if model_el.find("JointSet") is not None:
        bodies, joints, coords, markers = _read_v4(model_el, here)
    else:
        bodies, joints, coords, markers = _read_v3(model_el, here)
    couplers = _read_constraints(model_el, here, {c.name for c in coords})
    ordered = _topological(joints, bodies, here)
    coords_sorted = [c for j in ordered for c in coords if c.joint == j.name]
    return OsimModel(name=model_el.get("name") or "", bodies=tuple(["ground"] + [j.child for j in ordered]),
                     joints=tuple(ordered), coordinates=tuple(coords_sorted), markers=tuple(markers),
                     couplers=tuple(couplers), path=None if source is None else Path(source), version=version)


def _objects(parent: ET.Element, tag: str) -> list[ET.Element]:
    s = parent.find(tag)
    if s is None:
        return []
    objects = s.find("objects")
    return list(objects) if objects is not None else []


def _joint(el: ET.Element, parent: tuple[str, np.ndarray], child: tuple[str, np.ndarray], coord_els: list[ET.Element],
           here: Where) -> tuple[Joint, list[Coordinate]]:
    """A joint and its coordinates (with their motion types)."""
    name = el.get("name") or ""
    coords = [read_coordinate(c, name, here) for c in coord_els]
    names = [c.name for c in coords]
    axes = joint_axes(el, names, here)
    kinds = motion_types(axes, names)
    coords = [Coordinate(c.name, c.joint, kinds[c.name], c.default, c.range, c.clamped, c.locked) for c in coords]
    joint = Joint(name=name, kind=el.tag, parent=parent[0], child=child[0], parent_T_frame=parent[1],
                  child_T_frame=child[1], axes=tuple(axes), coordinates=tuple(names))
    return joint, coords


def _read_v4(model_el: ET.Element, where: Where):
    frames = FrameTable(where)
    ground = model_el.find("Ground")
    frames.add_body("/ground", "ground")
    if ground is not None:
        frames.add_offset_frames(ground.find("components"), "/ground", where.inside(ground))
    frames.add_offset_frames(model_el.find("components"), "/", where)
    bodies = []
    for b in _objects(model_el, "BodySet"):
        name = b.get("name") or ""
        if b.tag != "Body":
            raise where.inside(b).error(f"unsupported body type <{b.tag}>")
        bodies.append(name)
        frames.add_body(f"/bodyset/{name}", name)
        frames.add_offset_frames(b.find("components"), f"/bodyset/{name}", where.inside(b))
    elements = _objects(model_el, "JointSet")
    for el in elements:
        frames.add_offset_frames(el.find("frames"), f"/jointset/{el.get('name')}", where.inside(el))
    joints, coords = [], []
    for el in elements:
        here = where.inside(el)
        owner = f"/jointset/{el.get('name')}"
        parent = frames.resolve(owner, child_text(el, "socket_parent_frame", here), here)
        child = frames.resolve(owner, child_text(el, "socket_child_frame", here), here)
        holder = el.find("coordinates")
        joint, cs = _joint(el, parent, child, [] if holder is None else holder.findall("Coordinate"), here)
        joints.append(joint)
        coords += cs
    markers = []
    for m in _objects(model_el, "MarkerSet"):
        here = where.inside(m)
        body, body_T_frame = frames.resolve("/markerset/" + (m.get("name") or ""),
                                            child_text(m, "socket_parent_frame", here), here)
        loc = body_T_frame[:3, :3] @ floats(m, "location", here, 3) + body_T_frame[:3, 3]
        markers.append(Marker(m.get("name") or "", body, loc, flag(m, "fixed", here, False)))
    return bodies, joints, coords, markers


def _read_v3(model_el: ET.Element, where: Where):
    """Models before OpenSim 4: each body holds the joint to its parent."""
    bodies, joints, coords = [], [], []
    for b in _objects(model_el, "BodySet"):
        name = b.get("name") or ""
        if name == "ground":
            continue
        bodies.append(name)
        holder = b.find("Joint")
        here = where.inside(b)
        elements = [] if holder is None else list(holder)
        if not elements:
            raise here.error("the body has no joint")
        el = elements[0]
        jh = here.inside(el)
        if flag(el, "reverse", jh, False):
            raise jh.error("reversed joints are not supported")
        parent_T = transform_from_xyz(floats(el, "location_in_parent", jh, 3, [0, 0, 0]),
                                      floats(el, "orientation_in_parent", jh, 3, [0, 0, 0]))
        child_T = transform_from_xyz(floats(el, "location", jh, 3, [0, 0, 0]),
                                     floats(el, "orientation", jh, 3, [0, 0, 0]))
        cset = el.find("CoordinateSet/objects")
        coord_els = [] if cset is None else cset.findall("Coordinate")
        joint, cs = _joint(el, (child_text(el, "parent_body", jh), parent_T), (name, child_T), coord_els, jh)
        joints.append(joint)
        coords += cs
    markers = []
    for m in _objects(model_el, "MarkerSet"):
        here = where.inside(m)
        markers.append(Marker(m.get("name") or "", child_text(m, "body", here), floats(m, "location", here, 3),
                              flag(m, "fixed", here, False)))
    return bodies, joints, coords, markers


def _read_constraints(model_el: ET.Element, where: Where, coordinates: set[str]) -> list[CoordinateCoupler]:
    out = []
    for el in _objects(model_el, "ConstraintSet"):
        here = where.inside(el)
        enforced = flag(el, "isEnforced", here, True) and not flag(el, "isDisabled", here, False)
        if not enforced:
            continue
        if el.tag != "CoordinateCouplerConstraint":
            raise here.error(f"unsupported constraint <{el.tag}> (only CoordinateCouplerConstraint is supported)")
        independent = child_text(el, "independent_coordinate_names", here).split()
        dependent = child_text(el, "dependent_coordinate_name", here)
        if len(independent) != 1:
            raise here.error(f"a coupler of {len(independent)} independent coordinates is not supported")
        for name in (*independent, dependent):
            if name not in coordinates:
                raise here.error(f"coordinate {name!r} is not in the model")
        felem = find_function(el, here, "coupled_coordinates_function")
        if felem is None:
            raise here.error("<coupled_coordinates_function> is missing")
        out.append(CoordinateCoupler(el.get("name") or "", dependent, independent[0], read_function(felem, here),
                                     number(el, "scale_factor", here, 1.0)))
    return out


def _topological(joints: list[Joint], bodies: list[str], where: Where) -> list[Joint]:
    by_child: dict[str, Joint] = {}
    for j in joints:
        if j.child == "ground":
            raise where.error(f"joint {j.name!r} has ground as its child (reversed joints are not supported)")
        if j.child in by_child:
            raise where.error(f"body {j.child!r} is the child of two joints ({by_child[j.child].name}, {j.name}): "
                              "closed loops are not supported")
        by_child[j.child] = j
    for b in bodies:
        if b not in by_child:
            raise where.error(f"body {b!r} has no joint")
    ordered: list[Joint] = []
    placed = {"ground"}
    remaining = list(joints)
    while remaining:
        ready = [j for j in remaining if j.parent in placed]
        if not ready:
            raise where.error("joints do not connect every body to ground: "
                              + ", ".join(f"{j.name} (parent {j.parent!r})" for j in remaining))
        for j in ready:
            ordered.append(j)
            placed.add(j.child)
            remaining.remove(j)
    return ordered


def read_marker_set(path: str | Path) -> list[Marker]:
    """The markers of a marker-set file (OpenSim's ``<MarkerSet>`` document, 3.x ``<body>`` or 4.x
    ``<socket_parent_frame>/bodyset/NAME</socket_parent_frame>``; locations in the body's frame)."""
    where = Where(path)
    try:
        root = ET.fromstring(read_source(path))
    except ET.ParseError as exc:
        raise FormatError(path, f"line {exc.position[0]}", f"not well-formed XML: {exc}") from None
    ms = root if root.tag == "MarkerSet" else root.find("MarkerSet")
    if ms is None:
        raise where.error(f"no <MarkerSet> element (the root is <{root.tag}>)")
    out = []
    for m in ms.findall("objects/Marker"):
        here = where.inside(m)
        body = child_text(m, "body", here, "")
        if not body:
            frame = child_text(m, "socket_parent_frame", here)
            parts = frame.strip("/").split("/")
            if len(parts) == 2 and parts[0] == "bodyset":
                body = parts[1]
            elif parts == ["ground"]:
                body = "ground"
            else:
                raise here.error(f"marker frame {frame!r}: only bodies (/bodyset/NAME) are supported here")
        out.append(Marker(m.get("name") or "", body, floats(m, "location", here, 3), flag(m, "fixed", here, False)))
    return out
