"""Shared helpers of the OpenSim tests: a model with every joint type, whether OpenSim can be run."""

from __future__ import annotations

import subprocess
import sys
import tempfile

import numpy as np
import pytest

from support.paths import shared_data_dir as shared_data  # noqa: F401 - re-exported for the OpenSim tests


def _opensim_importable() -> bool:
    return subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True, check=False,
                          cwd=tempfile.gettempdir()).returncode == 0


HAS_OPENSIM = _opensim_importable()
needs_opensim = pytest.mark.skipif(not HAS_OPENSIM, reason="the opensim package is not importable (pip install opensim)")


def run_opensim_script(script: str, *args: str) -> str:
    """Run ``script`` with OpenSim in a child process (its bundled CasADi cannot share a process with
    the project's); its standard output."""
    proc = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=False,
                          cwd=tempfile.gettempdir())  # importing opensim creates opensim.log in the cwd
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def _frame(name: str, parent: str, t, o) -> str:
    return (f"<PhysicalOffsetFrame name='{name}'><socket_parent>{parent}</socket_parent>"
            f"<translation>{' '.join(map(str, t))}</translation><orientation>{' '.join(map(str, o))}</orientation>"
            "</PhysicalOffsetFrame>")


def _coords(names: list[str], locked: set[str] = frozenset(), clamp: bool = True) -> str:
    return "".join(f"<Coordinate name='{n}'><default_value>0.1</default_value><range>-1.2 1.3</range>"
                   f"<clamped>{'true' if clamp else 'false'}</clamped>"
                   f"<locked>{'true' if n in locked else 'false'}</locked></Coordinate>" for n in names)


_FUNCTIONS = {
    "simm": "<SimmSpline name='function'><x>-1.5 -0.5 0 0.7 1.5</x><y>-0.4 0.1 0.2 -0.3 0.5</y></SimmSpline>",
    "natural": ("<NaturalCubicSpline name='function'><x>-1.5 -0.4 0.3 1.5</x><y>0.02 -0.01 0.03 0.05</y>"
                "</NaturalCubicSpline>"),
    "linear": "<LinearFunction name='function'><coefficients>0.5 0.1</coefficients></LinearFunction>",
    "poly": "<PolynomialFunction name='function'><coefficients>0.2 -0.1 0.3 0.05</coefficients></PolynomialFunction>",
    "pwl": ("<PiecewiseLinearFunction name='function'><x>-1 0 1</x><y>0.01 -0.02 0.04</y>"
            "</PiecewiseLinearFunction>"),
    "mult": ("<MultiplierFunction name='function'><function><SimmSpline><x>-1.5 0 1.5</x><y>0.1 -0.05 0.2</y>"
             "</SimmSpline></function><scale>0.3</scale></MultiplierFunction>"),
}


def _axis(name: str, coord: str, axis, function: str) -> str:
    return (f"<TransformAxis name='{name}'><coordinates>{coord}</coordinates><axis>{' '.join(map(str, axis))}</axis>"
            f"{_FUNCTIONS[function]}</TransformAxis>")


def all_joints_model(rng: np.random.Generator) -> str:
    """Ground → Free → Custom (every function, non-orthogonal axes) → Pin → Slider → Universal →
    Ball → Planar → Gimbal → Weld, random offset frames, markers on every body and on a body's own
    offset frame, a coordinate coupler and a locked coordinate."""
    chain = [("FreeJoint", 6), ("CustomJoint", 3), ("PinJoint", 1), ("SliderJoint", 1), ("UniversalJoint", 2),
             ("BallJoint", 3), ("PlanarJoint", 3), ("GimbalJoint", 3), ("WeldJoint", 0), ("PinJoint", 1)]
    bodies, joints, markers = [], [], []
    parent = "/ground"
    for k, (kind, n) in enumerate(chain, 1):
        b = f"b{k}"
        site = _frame("site", "..", rng.uniform(-0.1, 0.1, 3).round(4), rng.uniform(-1, 1, 3).round(4))
        bodies.append(f"<Body name='{b}'><mass>1</mass><mass_center>0 0 0</mass_center>"
                      f"<inertia>0.1 0.1 0.1 0 0 0</inertia><components>{site}</components></Body>")
        names = [f"j{k}_q{i}" for i in range(n)]
        frames = (_frame("p", parent, rng.uniform(-0.3, 0.3, 3).round(4), rng.uniform(-1, 1, 3).round(4))
                  + _frame("c", f"/bodyset/{b}", rng.uniform(-0.2, 0.2, 3).round(4), rng.uniform(-1, 1, 3).round(4)))
        extra = ""
        if kind == "CustomJoint":
            a, bq, c = names
            extra = ("<SpatialTransform>" + _axis("rotation1", a, (0, 0, 1), "simm")
                     + _axis("rotation2", bq, (1, 0.3, 0), "linear") + _axis("rotation3", c, (0.2, 1, 0.5), "poly")
                     + _axis("translation1", a, (1, 0, 0), "natural") + _axis("translation2", bq, (0, 1, 0), "pwl")
                     + _axis("translation3", c, (0, 0, 1), "mult") + "</SpatialTransform>")
        locked = {names[0]} if kind == "SliderJoint" else set()
        joints.append(f"<{kind} name='j{k}'><socket_parent_frame>p</socket_parent_frame>"
                      f"<socket_child_frame>c</socket_child_frame><coordinates>{_coords(names, locked, kind != 'FreeJoint')}"
                      f"</coordinates><frames>{frames}</frames>{extra}</{kind}>")
        markers.append(f"<Marker name='m{k}'><socket_parent_frame>/bodyset/{b}</socket_parent_frame>"
                       f"<location>{' '.join(map(str, rng.uniform(-0.1, 0.1, 3).round(4)))}</location></Marker>")
        markers.append(f"<Marker name='s{k}'><socket_parent_frame>/bodyset/{b}/site</socket_parent_frame>"
                       f"<location>0.01 0.02 0.03</location></Marker>")
        parent = f"/bodyset/{b}/site" if k % 2 else f"/bodyset/{b}"
    coupler = ("<CoordinateCouplerConstraint name='cc'><isEnforced>true</isEnforced><coupled_coordinates_function>"
               "<SimmSpline><x>-1.5 0 1.5</x><y>-0.5 0.05 0.6</y></SimmSpline></coupled_coordinates_function>"
               "<independent_coordinate_names>j3_q0</independent_coordinate_names>"
               "<dependent_coordinate_name>j10_q0</dependent_coordinate_name><scale_factor>1.5</scale_factor>"
               "</CoordinateCouplerConstraint>")
    return ("<?xml version='1.0' encoding='UTF-8'?><OpenSimDocument Version='40000'><Model name='all_joints'>"
            "<Ground name='ground'/>"
            f"<BodySet name='bodyset'><objects>{''.join(bodies)}</objects></BodySet>"
            f"<JointSet name='jointset'><objects>{''.join(joints)}</objects></JointSet>"
            f"<ConstraintSet name='constraintset'><objects>{coupler}</objects></ConstraintSet>"
            f"<MarkerSet name='markerset'><objects>{''.join(markers)}</objects></MarkerSet>"
            "</Model></OpenSimDocument>")


