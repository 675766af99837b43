"""Read OpenSim marker sets (``<MarkerSet>`` XML, or the one inside an ``.osim`` model) onto our rigs.

An OpenSim marker is ``(name, body, location)`` with ``location`` in the body's frame (metres, Y up,
X forward, Z to the right). To ride on one of our joints instead, each OpenSim body is mapped to a joint
of our rig and to an *anchor*: a point both skeletons share (the hip centre for the femur, the knee
for the tibia, the ankle for the talus and the calcaneus, the lumbar joint for the torso, the middle of
the hip centres for the pelvis). With both models in their default (zero) pose,

    x_ours = anchor_ours + C · (p_opensim − anchor_opensim)
    offset = R_jᵀ (x_ours − o_j)

where ``C`` is :data:`mocap.units.ZUP_FROM_YUP` (OpenSim Y up → our Z up), ``p_opensim`` the marker in
OpenSim's ground frame, and ``(R_j, o_j)`` our joint's world rotation and origin. OpenSim's body
origins come from the model's joints evaluated at the coordinates' default values
(:func:`opensim_body_transforms`; knee translations are splines of the knee angle); without a model,
:data:`GAIT2354_DEFAULT_POSE` holds those of the generic ``gait2354_simbody.osim``.

Everything here reads files; the conversion is a pure function of arrays.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.arrays import vector3
from mocap.errors import FormatError, SpecificationError
from mocap.kinematics import rest_transforms
from mocap.markers import MarkerSpec
from mocap.rotations import matrix_from_axis_angle
from mocap.skeleton import Skeleton
from mocap.units import ZUP_FROM_YUP

__all__ = [
    "GAIT2354_BODY_MAP",
    "GAIT2354_DEFAULT_POSE",
    "GAIT2354_JOINT_OVERRIDES",
    "OpenSimMarker",
    "body_origins_from_model",
    "opensim_body_transforms",
    "read_marker_set",
    "to_marker_specs",
]


class OpenSimMarker(NamedTuple):
    """One OpenSim marker: ``location (3,)`` metres in the frame of ``body`` (OpenSim's Y-up axes)."""

    name: str
    body: str
    location: np.ndarray
    fixed: bool


#: Each gait2354 body → (our joint, OpenSim anchor, our anchor). An anchor is a body or joint name (its
#: origin) or a tuple of names (the middle of their origins).
GAIT2354_BODY_MAP: dict[str, tuple[str, str | tuple[str, ...], str | tuple[str, ...]]] = {
    "pelvis": ("pelvis", ("femur_r", "femur_l"), ("hip_r", "hip_l")),
    "torso": ("spine_upper", "torso", "spine_lower"),
    **{f"{b}_{s}": (f"{j}_{s}", f"{a}_{s}", f"{j}_{s}")
       for s in ("r", "l")
       for b, j, a in (("femur", "hip", "femur"), ("tibia", "knee", "tibia"), ("patella", "knee", "tibia"),
                       ("talus", "ankle", "talus"), ("calcn", "ankle", "talus"), ("toes", "toe", "toes"))},
}

#: Markers whose OpenSim body is coarser than our rig: the torso carries the acromia and the head.
GAIT2354_JOINT_OVERRIDES = {"R.Acromium": "clavicle_r", "L.Acromium": "clavicle_l", "Top.Head": "head"}

#: Body origins (OpenSim ground, Y up, metres) of the generic gait2354 model at its default pose
#: (``pelvis_ty`` = 0.95; every body is then aligned with the ground), computed from
#: ``gait2354_simbody.osim`` (opensim-models 20a888b) by :func:`opensim_body_transforms` and rounded
#: to 10 µm; ``tests/test_calibrate_opensim.py`` checks them against the file.
GAIT2354_DEFAULT_POSE: dict[str, tuple[float, float, float]] = {
    "pelvis": (0.0, 0.95, 0.0),
    "femur_r": (-0.0707, 0.8839, 0.0835), "femur_l": (-0.0707, 0.8839, -0.0835),
    "tibia_r": (-0.0752, 0.48808, 0.0835), "tibia_l": (-0.0752, 0.48808, -0.0835),
    "talus_r": (-0.0752, 0.05808, 0.0835), "talus_l": (-0.0752, 0.05808, -0.0835),
    "calcn_r": (-0.12397, 0.01613, 0.09142), "calcn_l": (-0.12397, 0.01613, -0.09142),
    "toes_r": (0.05483, 0.01413, 0.0925), "toes_l": (0.05483, 0.01413, -0.0925),
    "torso": (-0.1007, 1.0315, 0.0),
}


# --- reading --------------------------------------------------------------------------------------
def _floats(text: str | None, n: int, where: str, path: Path) -> np.ndarray:
    try:
        v = np.array([float(t) for t in (text or "").split()], dtype=float)
    except ValueError:
        raise FormatError(path, where, f"expected {n} numbers, found {text!r}") from None
    if v.size != n or not np.all(np.isfinite(v)):
        raise FormatError(path, where, f"expected {n} finite numbers, found {text!r}")
    return v


def _parse(path: str | Path) -> tuple[Path, ET.Element]:
    path = Path(path)
    try:
        return path, ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise FormatError(path, None, f"cannot read OpenSim XML: {exc}") from None


def read_marker_set(path: str | Path) -> list[OpenSimMarker]:
    """The markers of an OpenSim ``MarkerSet`` file or of the ``MarkerSet`` inside an ``.osim`` model.

    Handles both the 3.x form (``<body>`` names the body) and the 4.x form (``<socket_parent_frame>``
    holds a path such as ``/bodyset/femur_r``).
    """
    path, root = _parse(path)
    out = []
    for mk in root.iter("Marker"):
        name = (mk.get("name") or "").strip()
        where = f"marker {name!r}"
        body_el = mk.find("body")
        if body_el is None:
            body_el = mk.find("socket_parent_frame")
        text = "" if body_el is None else (body_el.text or "").strip()
        if not text:
            raise FormatError(path, where, "no <body> or <socket_parent_frame>")
        body = text.rstrip("/").split("/")[-1]
        loc = _floats(mk.findtext("location"), 3, where + ", <location>", path)
        fixed = (mk.findtext("fixed") or "false").strip().lower() == "true"
        out.append(OpenSimMarker(name, body, loc, fixed))
    if not out:
        raise FormatError(path, None, "no <Marker> elements")
    return out


def _function_value(fn: ET.Element, x: float, where: str, path: Path) -> float:
    """Value of an OpenSim Function element at ``x`` (Constant, LinearFunction, splines, multiplier)."""
    for child in fn.iter():
        tag = child.tag
        if tag == "Constant":
            return float(child.findtext("value", "0"))
        if tag == "LinearFunction":
            a, b = _floats(child.findtext("coefficients"), 2, where, path)
            return a * x + b
        if tag == "MultiplierFunction":
            inner = child.find("function")
            if inner is None:
                raise FormatError(path, where, "MultiplierFunction without <function>")
            return float(child.findtext("scale", "1")) * _function_value(inner, x, where, path)
        if tag in ("SimmSpline", "NaturalCubicSpline", "GCVSpline"):
            xs = np.array(child.findtext("x", "").split(), dtype=float)
            ys = np.array(child.findtext("y", "").split(), dtype=float)
            if xs.size < 2 or xs.size != ys.size:
                raise FormatError(path, where, f"{tag} needs matching <x> and <y>")
            from scipy.interpolate import CubicSpline

            return float(CubicSpline(xs, ys, bc_type="natural")(x))
        if tag == "PolynomialFunction":
            c = np.array(child.findtext("coefficients", "0").split(), dtype=float)
            return float(np.polyval(c, x))
    raise FormatError(path, where, "unsupported OpenSim function")


def _rotation_xyz(angles: np.ndarray) -> np.ndarray:
    """OpenSim's frame orientation: body-fixed X-Y-Z rotations."""
    R = np.eye(3)
    for axis, a in zip(np.eye(3), angles):
        R = R @ matrix_from_axis_angle(axis, a)
    return R


def _transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _joint_frame(joint: ET.Element, tag: str, frames: dict) -> tuple[str, np.ndarray]:
    """(body, body_T_frame) of a joint's parent or child frame: one of its offset frames, or a body."""
    name = (joint.findtext(tag) or "").strip()
    if name in frames:
        return frames[name]
    return name.rstrip("/").split("/")[-1], np.eye(4)


def opensim_body_transforms(path: str | Path) -> dict[str, np.ndarray]:
    """World transforms ``(4, 4)`` of every body of an OpenSim 4 ``.osim`` model at its default pose.

    Joints are read from the ``JointSet`` (frames offset from their bodies by ``PhysicalOffsetFrame``
    translations and X-Y-Z orientations); a ``CustomJoint``'s spatial transform is evaluated at the
    coordinates' ``default_value`` (so the knee's spline translations are included). Ground is the
    identity, in OpenSim's axes (Y up).
    """
    path, root = _parse(path)
    defaults = {c.get("name"): float(c.findtext("default_value", "0")) for c in root.iter("Coordinate")}
    world: dict[str, np.ndarray] = {"ground": np.eye(4)}
    joints = [j for js in root.iter("JointSet") for objects in [js.find("objects")] if objects is not None
              for j in objects]
    if not joints:
        raise FormatError(path, None, "no <JointSet> joints (only OpenSim 4 models are supported)")
    pending = list(joints)
    while pending:
        progressed = False
        for j in list(pending):
            where = f"joint {j.get('name')!r}"
            frames = {}
            for f in j.iter("PhysicalOffsetFrame"):
                body = (f.findtext("socket_parent") or "").strip().rstrip("/").split("/")[-1]
                t = _floats(f.findtext("translation"), 3, where, path)
                o = _floats(f.findtext("orientation"), 3, where, path)
                frames[f.get("name")] = (body, _transform(_rotation_xyz(o), t))

            parent, P_T_F = _joint_frame(j, "socket_parent_frame", frames)
            child, C_T_M = _joint_frame(j, "socket_child_frame", frames)
            if parent not in world:
                continue
            F_T_M = np.eye(4)
            st = j.find("SpatialTransform")
            if st is not None:
                R, t = np.eye(3), np.zeros(3)
                for axis_el in st:
                    axis = _floats(axis_el.findtext("axis"), 3, where, path)
                    coords = (axis_el.findtext("coordinates") or "").split()
                    x = defaults.get(coords[0], 0.0) if coords else 0.0
                    fn = next((c for c in axis_el if c.tag not in ("coordinates", "axis")), None)
                    v = 0.0 if fn is None else _function_value(fn, x, where, path)
                    if axis_el.get("name", "").startswith("rotation"):
                        R = R @ matrix_from_axis_angle(axis / np.linalg.norm(axis), v)
                    else:
                        t = t + v * axis
                F_T_M = _transform(R, t)
            world[child] = world[parent] @ P_T_F @ F_T_M @ np.linalg.inv(C_T_M)
            pending.remove(j)
            progressed = True
        if not progressed:
            names = ", ".join(str(j.get("name")) for j in pending)
            raise FormatError(path, None, f"joints whose parent body is never reached: {names}")
    return world


# --- conversion -----------------------------------------------------------------------------------
def _anchor(spec: str | tuple[str, ...], origins: Mapping[str, np.ndarray], kind: str) -> np.ndarray:
    names = (spec,) if isinstance(spec, str) else tuple(spec)
    missing = [n for n in names if n not in origins]
    if missing:
        raise SpecificationError(f"{kind} anchor {', '.join(missing)} unknown; known: {', '.join(origins)}")
    return np.mean([np.asarray(origins[n], float) for n in names], axis=0)


def to_marker_specs(markers: list[OpenSimMarker], skeleton: Skeleton, *,
                    body_map: Mapping[str, tuple] = GAIT2354_BODY_MAP,
                    joint_overrides: Mapping[str, str] = GAIT2354_JOINT_OVERRIDES,
                    body_origins: Mapping[str, np.ndarray] | None = None,
                    weights: Mapping[str, float] | None = None) -> list[MarkerSpec]:
    """OpenSim markers as :class:`MarkerSpec` on ``skeleton`` (see the module docstring for the maths).

    Parameters
    ----------
    body_map : OpenSim body → (our joint, OpenSim anchor, our anchor)
    joint_overrides : marker name → our joint, where a body spans several of our segments
    body_origins : OpenSim body → origin ``(3,)`` in ground at the default pose (Y up); default
        :data:`GAIT2354_DEFAULT_POSE`. Bodies are assumed aligned with the ground at that pose, as in
        the gait models.
    weights : marker name → weight (default 1)
    """
    origins_os = {k: np.asarray(v, float) for k, v in (body_origins or GAIT2354_DEFAULT_POSE).items()}
    T = rest_transforms(skeleton)  # (J, 4, 4)
    ours = {n: T[j, :3, 3] for j, n in enumerate(skeleton.joint_names)}
    out = []
    for mk in markers:
        if mk.body not in body_map:
            raise SpecificationError(f"marker {mk.name!r}: OpenSim body {mk.body!r} has no joint in the map; "
                                     f"mapped bodies: {', '.join(body_map)}")
        joint, a_os, a_ours = body_map[mk.body]
        joint = joint_overrides.get(mk.name, joint)
        if mk.body not in origins_os:
            raise SpecificationError(f"marker {mk.name!r}: no default-pose origin for body {mk.body!r}")
        p_os = origins_os[mk.body] + mk.location
        x = _anchor(a_ours, ours, "our") + ZUP_FROM_YUP @ (p_os - _anchor(a_os, origins_os, "OpenSim"))
        j = skeleton.joint_index(joint)
        offset = T[j, :3, :3].T @ (x - T[j, :3, 3])
        w = 1.0 if weights is None else float(weights.get(mk.name, 1.0))
        out.append(MarkerSpec(mk.name, joint, vector3(offset), w))
    return out


def body_origins_from_model(path: str | Path) -> dict[str, np.ndarray]:
    """Default-pose body origins ``(3,)`` of an ``.osim`` model, for :func:`to_marker_specs`."""
    T = opensim_body_transforms(path)
    tilted = [b for b, M in T.items() if not np.allclose(M[:3, :3], np.eye(3), atol=math.radians(1))]
    if tilted:
        raise SpecificationError(f"{Path(path).name}: bodies not aligned with the ground at the default pose "
                                 f"({', '.join(tilted)}); convert their markers by hand")
    return {b: M[:3, 3] for b, M in T.items()}
