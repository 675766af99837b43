"""OpenSim models (``.osim``): their kinematics read into numpy, and forward kinematics.

>>> from mocap.osim import read_osim, marker_positions
>>> model = read_osim("subject01_simbody.osim")                          # doctest: +SKIP
>>> marker_positions(model, default_coordinates(model)).shape                     # doctest: +SKIP
(39, 3)
"""

from mocap.osim.functions import PiecewisePolynomial
from mocap.osim.kinematics import (
    apply_couplers,
    body_origins,
    body_transforms,
    default_coordinates,
    joint_transforms,
    marker_positions,
    rotation_about_axis,
    transform_from_xyz,
)
from mocap.osim.model import (
    COUPLED,
    ROTATIONAL,
    TRANSLATIONAL,
    Coordinate,
    CoordinateCoupler,
    Joint,
    Marker,
    OsimModel,
    TransformAxis,
)
from mocap.osim.reader import parse_osim, read_osim

__all__ = [
    "COUPLED",
    "ROTATIONAL",
    "TRANSLATIONAL",
    "Coordinate",
    "CoordinateCoupler",
    "Joint",
    "Marker",
    "OsimModel",
    "PiecewisePolynomial",
    "TransformAxis",
    "apply_couplers",
    "body_origins",
    "body_transforms",
    "default_coordinates",
    "joint_transforms",
    "marker_positions",
    "parse_osim",
    "read_osim",
    "rotation_about_axis",
    "transform_from_xyz",
]
