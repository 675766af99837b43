"""Scaling an OpenSim model's kinematics by per-body factors, as OpenSim's ScaleTool does.

A body's factors ``s = (sx, sy, sz)`` stretch its own frame: every fixed point given in the body —
its joint frames' origins (parent and child side), its markers — is multiplied component-wise by
``s``; a CustomJoint's translation functions are multiplied by the *parent* body's factor along
their axis (OpenSim wraps them in a ``MultiplierFunction``; the knee's spline translations grow with
the femur). Translations that are a coordinate itself (slope ±1, like ``pelvis_tx``) are not scaled.
Rotations are unchanged. Masses and inertias are not kinematics and are not handled here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from mocap.osim.model import Marker, OsimModel, TransformAxis

__all__ = ["axis_factor", "measurement_factor", "scale_model"]


def axis_factor(s: np.ndarray, axis: np.ndarray) -> float:
    """The stretch of unit ``axis`` under the body factors ``s`` (``s[k]`` for a coordinate axis)."""
    return float(np.linalg.norm(np.asarray(s) * np.asarray(axis)))


def _scaled_frame(T: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = np.array(T, dtype=float)
    out[:3, 3] *= s
    return out


def scale_model(model: OsimModel, factors: Mapping[str, np.ndarray]) -> OsimModel:
    """A copy of ``model`` with the bodies in ``factors`` (body -> (3,)) scaled; other bodies keep 1."""
    one = np.ones(3)
    s = {b: np.asarray(factors.get(b, one), dtype=float).reshape(3) for b in model.bodies}
    joints = []
    for j in model.joints:
        axes = []
        for ax in j.axes:
            if ax.is_rotation or ax.function.is_unit_linear:
                axes.append(ax)
            else:
                k = axis_factor(s[j.parent], ax.axis)
                axes.append(TransformAxis(ax.coordinate, ax.axis, ax.function.scaled(k), False))
        joints.append(dataclasses.replace(j, parent_T_frame=_scaled_frame(j.parent_T_frame, s[j.parent]),
                                          child_T_frame=_scaled_frame(j.child_T_frame, s[j.child]),
                                          axes=tuple(axes)))
    markers = [Marker(m.name, m.body, m.location * s[m.body], m.fixed) for m in model.markers]
    return dataclasses.replace(model, joints=tuple(joints), markers=tuple(markers))


def measurement_factor(model_positions: Mapping[str, np.ndarray], trial_positions: Mapping[str, np.ndarray],
                       pairs: list[tuple[str, str]] | tuple[tuple[str, str], ...]) -> float:
    """OpenSim's measurement: the mean over marker pairs of (distance in the trial / distance in the
    model). ``trial_positions`` holds each marker's positions over the scaler's frames, ``(F, 3)``
    (or ``(3,)``), metres: the trial's distance is the mean of the per-frame distances (frames where
    either marker is missing are left out), as OpenSim computes it — not the distance between mean
    positions. The model's positions are those of its default pose. Pairs with a marker missing
    from either are skipped."""
    ratios = []
    for a, b in pairs:
        if a in model_positions and b in model_positions and a in trial_positions and b in trial_positions:
            d_model = float(np.linalg.norm(model_positions[a] - model_positions[b]))
            d = np.linalg.norm(np.atleast_2d(trial_positions[a]) - np.atleast_2d(trial_positions[b]), axis=-1)
            d = d[np.isfinite(d)]
            if d_model > 0 and d.size:
                ratios.append(float(np.mean(d)) / d_model)
    if not ratios:
        raise ValueError(f"no marker pair of {list(pairs)} is in both the model and the trial")
    return float(np.mean(ratios))


