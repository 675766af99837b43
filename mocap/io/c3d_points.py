"""Which C3D POINTs are markers and which are a model's outputs (angles, forces, moments, powers, axes).

Vicon Nexus (Plug-in Gait), CGM and similar pipelines write their results as POINTs and say so in the
POINT group: ``POINT:TYPE_GROUPS`` pairs a plural and a singular name (``ANGLES``/``ANGLE``, …) and
``POINT:ANGLES``, ``POINT:FORCES``, ``POINT:MOMENTS``, ``POINT:POWERS`` (``SCALARS``, ``REACTIONS``)
list the labels of each kind. Segment axes carry no such list; they come as four points per segment,
``<seg>O``/``P``/``A``/``L`` (origin, proximal, anterior, lateral: ``PELO PELP PELA PELL``) or
``ORIGIN<seg>``/``AXISX<seg>``/``AXISY<seg>``/``AXISZ<seg>`` or ``o_<seg>``/``x_``/``y_``/``z_<seg>``,
and only a complete set of four is taken as axes (a marker set seldom has four names that differ
only by those letters).

Joint centres computed by a model (``LHJC``, ``RKJC``, ``LCalJC``) stay markers — a marker set can
use them as virtual markers at a joint's origin — but are listed by :func:`virtual_points`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from mocap.io.c3d_params import ParameterSection

__all__ = ["classify_points", "output_units", "virtual_points"]

# plural group name in POINT -> kind (when TYPE_GROUPS is absent these are looked up anyway)
_KNOWN = {"ANGLES": "angle", "FORCES": "force", "MOMENTS": "moment", "POWERS": "power", "SCALARS": "scalar",
          "REACTIONS": "reaction"}
_UNITS = {"angle": "POINT:ANGLE_UNITS", "force": "POINT:FORCE_UNITS", "moment": "POINT:MOMENT_UNITS",
          "power": "POINT:POWER_UNITS", "scalar": "POINT:SCALAR_UNITS", "reaction": "POINT:REACTION_UNITS"}
_JC = re.compile(r"JC\d*$", re.IGNORECASE)
# origin and three axis points of a segment, by prefix (upper case): ORIGINPelvis/AXISXPelvis…, o_Trunk/x_Trunk…
_AXIS_FAMILIES = (("ORIGIN", "AXISX", "AXISY", "AXISZ"), ("O_", "X_", "Y_", "Z_"))


def _type_groups(ps: ParameterSection) -> dict[str, str]:
    groups = dict(_KNOWN)
    declared = ps.strings("POINT:TYPE_GROUPS") if ps.get("POINT:TYPE_GROUPS") is not None else None
    if declared:
        for plural in declared[0::2]:
            key = plural.strip().upper()
            if key and key not in groups:
                groups[key] = "other"
    return groups


def classify_points(labels: Sequence[str], ps: ParameterSection) -> list[str | None]:
    """Per label, the model-output kind (``"angle"``, …, ``"segment_axis"``) or ``None`` for a marker."""
    kinds: list[str | None] = [None] * len(labels)
    by_label: dict[str, list[int]] = {}
    for i, lb in enumerate(labels):
        by_label.setdefault(lb.strip().upper(), []).append(i)
    for group, kind in _type_groups(ps).items():
        key = f"POINT:{group}"
        p = ps.get(key)
        if p is None or p.bytes_per_element != -1:
            continue
        for name in ps.strings(key) or []:
            for i in by_label.get(name.strip().upper(), []):
                kinds[i] = kind
    present = set(by_label)
    for i, lb in enumerate(labels):
        if kinds[i] is None and _is_axis_point(lb.strip().upper(), present):
            kinds[i] = "segment_axis"
    return kinds


def _is_axis_point(label: str, present: set[str]) -> bool:
    if len(label) >= 4 and label[-1] in "OPAL":
        base = label[:-1]
        if all(base + c in present for c in "OPAL"):
            return True
    for family in _AXIS_FAMILIES:
        for head in family:
            if label.startswith(head) and len(label) > len(head):
                seg = label[len(head):]
                if all(h + seg in present for h in family):
                    return True
    return False


def virtual_points(labels: Sequence[str]) -> tuple[str, ...]:
    """Labels that name model-computed joint centres (``…JC``, ``…JC2``): kept as markers, listed apart."""
    return tuple(lb for lb in labels if _JC.search(lb.strip()))


def output_units(ps: ParameterSection) -> dict[str, str]:
    """Units the POINT group states for each model-output kind (``{"angle": "deg", "force": "N"}``)."""
    out = {}
    for kind, key in _UNITS.items():
        p = ps.get(key)
        if p is not None and p.bytes_per_element == -1:
            text = ps.text(key)
            if text:
                out[kind] = text
    return out
