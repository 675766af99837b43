"""Built-in rigs (skeletons with marker sets and named sites) stored as JSON data files.

A rig file lists joints (name, parent, offset, optional ``rest_rotation`` 3×3, DOFs with axes and
limits), markers (name, joint, offset, weight) and sites (named points on joints: foot soles, hand tips,
end effectors), in the file's own ``units`` and ``up`` axis. :func:`rig_from_dict` converts everything
into the internal frame (metres, Z up) by conjugating with the axis change, so a Y-up rig keeps its shape.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mocap.errors import FormatError, SpecificationError
from mocap.markers import MarkerSet, MarkerSpec
from mocap.rotations import AXIS_VECTORS
from mocap.skeleton import ROTATION, TRANSLATION, Dof, Skeleton
from mocap.units import metres_per_unit, zup_from_up

__all__ = ["RIG_NAMES", "Rig", "Site", "load_rig", "rig_from_dict", "rig_from_file", "rig_to_dict"]

RIG_NAMES = ("human", "game", "humanoid_robot", "robot_arm", "car")


@dataclass(frozen=True)
class Site:
    """A named point rigidly attached to a joint (metres, joint frame)."""

    name: str
    joint: str
    offset: tuple[float, float, float]


@dataclass(frozen=True, eq=False)
class Rig:
    """A skeleton with its marker set and sites, plus what the file said about itself."""

    skeleton: Skeleton
    markers: MarkerSet
    sites: tuple[Site, ...] = ()
    source_units: str = "m"
    source_up: str = "Z"
    description: str = ""
    meta: dict = field(default_factory=dict)

    def site(self, name: str) -> Site:
        for s in self.sites:
            if s.name == name:
                return s
        raise SpecificationError(f"rig {self.skeleton.name!r} has no site {name!r}; sites: "
                                 f"{', '.join(s.name for s in self.sites) or 'none'}")

    def site_arrays(self, names: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(joint indices (P,), offsets (P, 3))`` of the named sites (all if None)."""
        sites = self.sites if names is None else tuple(self.site(n) for n in names)
        joints = np.array([self.skeleton.joint_index(s.joint) for s in sites], dtype=int)
        return joints, np.array([s.offset for s in sites], dtype=float).reshape(-1, 3)


def _axis(value, where: str) -> np.ndarray:
    if isinstance(value, str):
        key = value.strip().upper()
        sign = -1.0 if key.startswith("-") else 1.0
        key = key.lstrip("+-")
        if key not in AXIS_VECTORS:
            raise SpecificationError(f"{where}: unknown axis {value!r} (use X, Y, Z, -X, … or [x, y, z])")
        return sign * AXIS_VECTORS[key]
    a = np.asarray(value, dtype=float)
    if a.shape != (3,):
        raise SpecificationError(f"{where}: axis must be a letter or 3 numbers, got {value!r}")
    return a


def _limit(v, scale: float) -> float | None:
    return None if v is None else float(v) * scale


def rig_from_dict(data: dict, *, source: str = "<dict>") -> Rig:
    """Build a :class:`Rig` from the JSON structure (see the module docstring)."""
    try:
        units = data.get("units", "m")
        up = data.get("up", "Z")
        s = metres_per_unit(units)
        C = zup_from_up(up)
        rows = []
        for _ji, jd in enumerate(data["joints"]):
            jname = jd["name"]
            where = f"{source}: joint {jname!r}"
            offset = C @ (np.asarray(jd.get("offset", [0, 0, 0]), dtype=float) * s)
            R = jd.get("rest_rotation")
            R = np.eye(3) if R is None else np.asarray(R, dtype=float)
            if R.shape != (3, 3):
                raise SpecificationError(f"{where}: rest_rotation must be 3×3")
            # Conjugate so every frame is expressed in the Z-up world's basis.
            R = C @ R @ C.T
            dofs = []
            for dd in jd.get("dofs", []):
                kind = {"rotation": ROTATION, "translation": TRANSLATION}.get(dd.get("type"))
                if kind is None:
                    raise SpecificationError(f"{where}: DOF {dd.get('name')!r} has unknown type {dd.get('type')!r}")
                axis = C @ _axis(dd["axis"], f"{where}, DOF {dd['name']!r}")
                if kind == ROTATION:
                    lim = dd.get("limits_deg")
                    lo, hi = ((None, None) if lim is None
                              else (_limit(lim[0], math.pi / 180), _limit(lim[1], math.pi / 180)))
                    if lim is None and "limits" in dd:
                        lo, hi = (_limit(dd["limits"][0], 1.0), _limit(dd["limits"][1], 1.0))
                else:
                    lim = dd.get("limits", [None, None])
                    lo, hi = _limit(lim[0], s), _limit(lim[1], s)
                dofs.append(Dof(dd["name"], kind, tuple(axis), -math.inf if lo is None else lo,
                                math.inf if hi is None else hi))
            rows.append((jname, jd.get("parent"), offset, R, dofs))
        skeleton = Skeleton.from_parent_names(rows, name=data.get("name", source))
        markers = tuple(
            MarkerSpec(m["name"], m["joint"], tuple(C @ (np.asarray(m["offset"], float) * s)), m.get("weight", 1.0))
            for m in data.get("markers", [])
        )
        sites = tuple(Site(x["name"], x["joint"], tuple(C @ (np.asarray(x["offset"], float) * s)))
                      for x in data.get("sites", []))
        for site in sites:
            skeleton.joint_index(site.joint)
        postures = {name: _calibration_posture(section, skeleton, C, f"{source}: calibration_postures.{name}")
                    for name, section in data.get("calibration_postures", {}).items()}
        default_posture = data.get("calibration_posture")
        if default_posture is not None and default_posture not in postures:
            raise FormatError(source, "calibration_posture", f"names no posture of calibration_postures "
                                                             f"({', '.join(postures) or 'none'}): {default_posture!r}")
    except (KeyError, TypeError, IndexError) as exc:
        raise FormatError(source, None, f"malformed rig description ({type(exc).__name__}: {exc})") from None
    meta = dict(data.get("meta", {}), rest_pose=data.get("rest_pose", ""), forward=data.get("forward", "X"))
    if postures:
        meta["calibration_postures"] = postures
        meta["calibration_posture"] = default_posture
    return Rig(skeleton, MarkerSet(skeleton, markers), sites, units, up, data.get("description", ""), meta)


def _calibration_posture(section, skeleton: Skeleton, C: np.ndarray, source: str) -> dict:
    """One of the rig's ``calibration_postures`` (``degrees``, ``level``, …), level directions turned to Z up.

    What a subject holds while a calibration takes it as known (``retarget.calibration.posture`` reads
    it); the names are checked here so a typo is reported with the file.
    """
    if not isinstance(section, dict):
        raise FormatError(source, None, "a calibration posture must be an object with 'degrees' and/or 'level'")
    out = dict(section)
    unknown = [n for n in section.get("degrees", {}) if n not in skeleton.dof_names]
    unknown += [j for j in section.get("level", {}) if j not in skeleton.joint_names]
    if unknown:
        raise FormatError(source, None, f"names no DOF or joint of the rig: {', '.join(unknown)}")
    out["level"] = {j: [list(C @ np.asarray(d, dtype=float)) for d in dirs]
                    for j, dirs in section.get("level", {}).items()}
    return out


def rig_from_file(path: str | Path) -> Rig:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(path, None, f"cannot read rig JSON: {exc}") from None
    return rig_from_dict(data, source=path.name)


def load_rig(name: str) -> Rig:
    """A built-in rig by name (``human``, ``game``, ``humanoid_robot``, ``robot_arm``, ``car``) or a path."""
    if name in RIG_NAMES:
        text = resources.files("mocap.rigs").joinpath(f"{name}.json").read_text()
        return rig_from_dict(json.loads(text), source=f"{name}.json")
    p = Path(name)
    if p.suffix.lower() == ".json":
        if not p.exists():  # a path the user meant as a file: say so, not "unknown rig"
            raise SpecificationError(f"{name}: no such rig file (built-in rigs: {', '.join(RIG_NAMES)})")
        return rig_from_file(p)
    raise SpecificationError(f"unknown rig {name!r}; available: {', '.join(RIG_NAMES)} (or a rig .json file)")


def rig_to_dict(skeleton: Skeleton, markers: MarkerSet | None = None, sites=(), *, description: str = "",
                meta: dict | None = None) -> dict:
    """The JSON structure of a rig in the internal frame (metres, Z up, radians as ``limits``)."""
    joints = []
    for j, jn in enumerate(skeleton.joint_names):
        p = int(skeleton.parents[j])
        d: dict[str, Any] = {"name": jn, "parent": None if p < 0 else skeleton.joint_names[p],
             "offset": [float(v) for v in skeleton.offsets[j]], "dofs": []}
        R = skeleton.rest_rotations[j]
        if not np.allclose(R, np.eye(3), atol=1e-12):
            d["rest_rotation"] = R.tolist()
        for dof in skeleton.joint_dofs[j]:
            lim = [None if math.isinf(dof.lower) else dof.lower, None if math.isinf(dof.upper) else dof.upper]
            d["dofs"].append({"name": dof.name, "type": dof.kind, "axis": list(dof.axis), "limits": lim})
        joints.append(d)
    out: dict[str, Any] = {
        "name": skeleton.name, "description": description, "units": "m", "up": "Z", "joints": joints,
        "markers": [] if markers is None else [
            {"name": m.name, "joint": m.joint, "offset": list(m.offset), "weight": m.weight}
            for m in markers.markers],
        "sites": [{"name": s.name, "joint": s.joint, "offset": list(s.offset)} for s in sites]}
    if meta:
        out["meta"] = meta
    return out
