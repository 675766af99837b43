"""The forward kinematics of an OpenSim model (:mod:`mocap.osim`) as CasADi expressions.

Every transform-axis function and coordinate coupler is the same piecewise polynomial that
:mod:`mocap.osim.functions` evaluates in numpy, written as nested ``if_else`` over its pieces, so
splines are exact (not resampled) and CasADi's derivatives are the pieces' own derivatives. Results
are in the model's ground frame (metres; Y up for OpenSim's models), like :mod:`mocap.osim.kinematics`.
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca
import numpy as np

from mocap.osim.functions import PiecewisePolynomial
from mocap.osim.model import OsimModel

__all__ = ["ModelSymbols", "fk_function", "full_coordinates_sx", "model_sx", "piecewise_sx", "rotation_sx"]


def piecewise_sx(f: PiecewisePolynomial, x: ca.SX) -> ca.SX:
    """``f(x)`` as an expression: piece ``k`` where ``breaks[k-1] ≤ x < breaks[k]``."""

    def piece(k: int) -> ca.SX:
        dx = x - float(f.origins[k])
        out = ca.SX(float(f.coefs[k, -1]))
        for p in range(f.coefs.shape[1] - 2, -1, -1):
            out = out * dx + float(f.coefs[k, p])
        return out

    K = f.origins.shape[0]
    expr = piece(K - 1)
    for k in range(K - 2, -1, -1):
        expr = ca.if_else(x < float(f.breaks[k]), piece(k), expr)
    return expr


def rotation_sx(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """The 3×3 rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    x, y, z = (float(v) for v in axis)
    c, s = ca.cos(angle), ca.sin(angle)
    t = 1 - c
    return ca.vertcat(
        ca.horzcat(t * x * x + c, t * x * y - s * z, t * x * z + s * y),
        ca.horzcat(t * x * y + s * z, t * y * y + c, t * y * z - s * x),
        ca.horzcat(t * x * z - s * y, t * y * z + s * x, t * z * z + c))


class ModelSymbols(NamedTuple):
    """Expressions of one model's kinematics.

    rotations, positions : per body (ground first), ``ground_R_body`` (3, 3) and origin (3, 1)
    markers : (3, M), marker positions in ground
    """

    rotations: list
    positions: list
    markers: ca.SX


def model_sx(model: OsimModel, q: ca.SX) -> ModelSymbols:
    """Body poses and marker positions for the full coordinate vector ``q`` (C×1, model order)."""
    index = {c.name: i for i, c in enumerate(model.coordinates)}
    body = {b: i for i, b in enumerate(model.bodies)}
    R: list = [ca.SX.eye(3)] + [None] * (len(model.bodies) - 1)
    p: list = [ca.SX.zeros(3, 1)] + [None] * (len(model.bodies) - 1)
    for joint in model.joints:
        k = body[joint.parent]
        PF = joint.parent_T_frame
        R_F = R[k] @ ca.DM(PF[:3, :3])
        p_F = p[k] + R[k] @ ca.DM(PF[:3, 3])
        R_M = ca.SX.eye(3)
        t_M = ca.SX.zeros(3, 1)
        for ax in joint.axes:
            x = q[index[ax.coordinate]] if ax.coordinate is not None else ca.SX(0.0)
            v = piecewise_sx(ax.function, x)
            if ax.is_rotation:
                R_M = R_M @ rotation_sx(ax.axis, v)
            else:
                t_M = t_M + v * ca.DM(ax.axis)
        CM = np.linalg.inv(joint.child_T_frame)  # child frame M -> child body
        Rg = R_F @ R_M
        c = body[joint.child]
        R[c] = Rg @ ca.DM(CM[:3, :3])
        p[c] = p_F + R_F @ t_M + Rg @ ca.DM(CM[:3, 3])
    cols = [p[body[m.body]] + R[body[m.body]] @ ca.DM(m.location) for m in model.markers]
    markers = ca.horzcat(*cols) if cols else ca.SX.zeros(3, 0)
    return ModelSymbols(R, p, markers)


def full_coordinates_sx(model: OsimModel, free: list[int], x: ca.SX, fixed: ca.SX) -> ca.SX:
    """The full coordinate vector ``q`` (C×1) from the free coordinates ``x`` (len(free)×1), the fixed
    values ``fixed`` (C×1, used where a coordinate is neither free nor coupled) and the couplers."""
    index = {c.name: i for i, c in enumerate(model.coordinates)}
    entries = [fixed[i] for i in range(len(model.coordinates))]
    for j, i in enumerate(free):
        entries[i] = x[j]
    for _ in range(max(1, len(model.couplers))):  # couplers of coupled coordinates settle in as many rounds
        for cc in model.couplers:
            entries[index[cc.dependent]] = cc.scale * piecewise_sx(cc.function, entries[index[cc.independent]])
    return ca.vertcat(*entries)


def fk_function(model: OsimModel) -> ca.Function:
    """``osim_fk(q) -> (markers (3, M), origins (3, B))`` for the full coordinate vector ``q`` (C×1)."""
    q = ca.SX.sym("q", len(model.coordinates))
    s = model_sx(model, q)
    return ca.Function("osim_fk", [q], [s.markers, ca.horzcat(*s.positions)], ["q"], ["markers", "origins"])
