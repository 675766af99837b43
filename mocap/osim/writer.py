"""Writing a scaled copy of an OpenSim 4 model file, which OpenSim opens.

The original XML is kept and edited in place, so everything this project does not model (muscles,
geometry, forces) stays as it was: each ``PhysicalOffsetFrame``'s translation is multiplied by the
factors of the body it is attached to, a CustomJoint's translation functions by the parent body's
factor along their axis (wrapped in a ``MultiplierFunction``, or its ``scale`` multiplied), the
``MarkerSet`` is written anew from the given markers, and coordinates' ``default_value`` can be set.
Masses, inertias and muscle geometry are not scaled (kinematics only). XML comments are dropped.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.io.textfile import read_source
from mocap.osim.frames import FrameTable, join_path
from mocap.osim.function_xml import FUNCTION_TAGS
from mocap.osim.model import Marker
from mocap.osim.scaling import axis_factor
from mocap.osim.xmltext import Where, child_text, floats

__all__ = ["scaled_osim_bytes", "write_scaled_osim"]


def _fmt(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in values)


def _children(element: ET.Element, path: str) -> list[ET.Element]:
    found = element.find(path)
    return [] if found is None else list(found)


def _frames(model_el: ET.Element, where: Where) -> tuple[FrameTable, list[tuple[str, ET.Element]]]:
    """The model's frame table and every offset frame element with its path."""
    table = FrameTable(where)
    table.add_body("/ground", "ground")
    found: list[tuple[str, ET.Element]] = []

    def add(container: ET.Element | None, owner: str, here: Where) -> None:
        table.add_offset_frames(container, owner, here)
        for el in [] if container is None else container.findall("PhysicalOffsetFrame"):
            found.append((join_path(owner, el.get("name") or ""), el))

    ground = model_el.find("Ground")
    if ground is not None:
        add(ground.find("components"), "/ground", where)
    add(model_el.find("components"), "/", where)
    for b in model_el.findall("BodySet/objects/Body"):
        name = b.get("name") or ""
        table.add_body(f"/bodyset/{name}", name)
        add(b.find("components"), f"/bodyset/{name}", where.inside(b))
    for j in _children(model_el, "JointSet/objects"):
        add(j.find("frames"), f"/jointset/{j.get('name')}", where.inside(j))
    return table, found


def _scale_translations(joint: ET.Element, s: np.ndarray, where: Where) -> None:
    for ax in joint.findall("SpatialTransform/TransformAxis"):
        if not (ax.get("name") or "").startswith("translation"):
            continue
        at = where.inside(ax)
        felem = next((c for c in ax if c.tag in FUNCTION_TAGS), None)
        if felem is None:
            continue
        if felem.tag == "LinearFunction":
            c = floats(felem, "coefficients", at, 2)
            if abs(c[0]) == 1.0 and c[1] == 0.0:
                continue  # the coordinate itself: a translational degree of freedom, not a length
        k = axis_factor(s, floats(ax, "axis", at, 3) / np.linalg.norm(floats(ax, "axis", at, 3)))
        if k == 1.0:
            continue
        if felem.tag == "MultiplierFunction":
            scale = felem.find("scale")
            if scale is None:
                scale = ET.SubElement(felem, "scale")
                scale.text = "1"
            scale.text = repr(float(scale.text or 1.0) * k)
            continue
        index = list(ax).index(felem)
        ax.remove(felem)
        wrapper = ET.Element("MultiplierFunction", {"name": felem.get("name", "function")})
        inner = ET.SubElement(wrapper, "function")
        felem.attrib.pop("name", None)
        inner.append(felem)
        ET.SubElement(wrapper, "scale").text = repr(k)
        ax.insert(index, wrapper)


def _marker_set(markers: Sequence[Marker]) -> ET.Element:
    ms = ET.Element("MarkerSet", {"name": "markerset"})
    objects = ET.SubElement(ms, "objects")
    for m in markers:
        el = ET.SubElement(objects, "Marker", {"name": m.name})
        ET.SubElement(el, "socket_parent_frame").text = "/ground" if m.body == "ground" else f"/bodyset/{m.body}"
        ET.SubElement(el, "location").text = _fmt(m.location)
        ET.SubElement(el, "fixed").text = "true" if m.fixed else "false"
    ET.SubElement(ms, "groups")
    return ms


def scaled_osim_bytes(source: bytes, factors: Mapping[str, np.ndarray], *, markers: Sequence[Marker] | None = None,
                      defaults: Mapping[str, float] | None = None, name: str | None = None,
                      path: str | Path | None = None) -> bytes:
    """The ``.osim`` bytes of ``source`` scaled by ``factors`` (body -> (3,)); ``markers`` replace the
    marker set; ``defaults`` set coordinates' default values (radians, metres)."""
    where = Where(path)
    root = ET.fromstring(source)
    model_el = root if root.tag == "Model" else root.find("Model")
    if model_el is None or model_el.find("JointSet") is None:
        raise where.error("writing scaled models needs an OpenSim 4 model (with a <JointSet>)")
    here = where.inside(model_el)
    one = np.ones(3)
    s = {b: np.asarray(v, dtype=float).reshape(3) for b, v in factors.items()}
    table, frames = _frames(model_el, here)
    for frame_path, el in frames:
        body, _ = table.resolve("/", frame_path, here)
        t = el.find("translation")
        if t is not None and body in s:
            t.text = _fmt(floats(el, "translation", here.inside(el), 3) * s[body])
    for j in _children(model_el, "JointSet/objects"):
        jh = here.inside(j)
        parent, _ = table.resolve(f"/jointset/{j.get('name')}", child_text(j, "socket_parent_frame", jh), jh)
        _scale_translations(j, s.get(parent, one), jh)
    if markers is not None:
        old = model_el.find("MarkerSet")
        index = list(model_el).index(old) if old is not None else len(model_el)
        if old is not None:
            model_el.remove(old)
        model_el.insert(index, _marker_set(markers))
    if defaults:
        for c in model_el.iter("Coordinate"):
            if c.get("name") in defaults:
                dv = c.find("default_value")
                if dv is None:
                    dv = ET.SubElement(c, "default_value")
                dv.text = repr(float(defaults[c.get("name") or ""]))
    if name is not None:
        model_el.set("name", name)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def write_scaled_osim(source_path: str | Path, output: str | Path, factors: Mapping[str, np.ndarray],
                      **options) -> None:
    """Read ``source_path``, scale it (see :func:`scaled_osim_bytes`) and write ``output`` atomically."""
    atomic_write_bytes(output, scaled_osim_bytes(read_source(source_path), factors, path=source_path, **options))
