"""Soft-tissue artifact: markers on skin and flesh move a few millimetres relative to the bone.

Two effects, both scaled per segment (a thigh or upper-arm marker moves most, a head or foot marker
least; :data:`SOFTNESS`):

* **wobble**: the flesh under a marker is a damped spring (8–16 Hz, damping ratio 0.3–0.5, drawn
  per marker) driven by the marker's acceleration — it lags and rings after a heel strike; the
  displacement saturates (tanh) at the segment's amplitude;
* **skin sliding**: the skin slides over the bone as the nearby joints move, along a fixed random
  direction tangent to the body, in proportion to the joint angle.

``amplitude`` is the scale of each effect for a fully soft marker: the wobble reaches 76 % of it at a
10 m/s² acceleration, the sliding at half a radian of joint motion; so a marker moves at most twice
the amplitude from its rigid position. Real studios see a few millimetres.
"""

from __future__ import annotations

import re

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi

from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton

__all__ = ["SOFTNESS", "soft_tissue"]

#: How soft each segment is (by joint name without the side), 1 = thigh.
SOFTNESS = {"pelvis": 0.4, "spine_lower": 0.5, "spine_mid": 0.5, "spine_upper": 0.5, "neck": 0.3, "head": 0.15,
            "clavicle": 0.3, "shoulder": 1.0, "elbow": 0.5, "forearm": 0.5, "wrist": 0.2, "hip": 1.0, "knee": 0.6,
            "ankle": 0.15, "toe": 0.15}

_A_REF = 10.0  # m/s²
_ANGLE_REF = 0.5  # rad
_SIDE = re.compile(r"_[lr]$")


def _second_order_lowpass(x: np.ndarray, rate: float, f_n: float, zeta: float) -> np.ndarray:
    """Unit-DC-gain damped spring ``ω² / (s² + 2ζωs + ω²)`` applied along axis 0, started at rest."""
    w = 2.0 * np.pi * min(f_n, 0.4 * rate)
    b, a = bilinear([w * w], [1.0, 2.0 * zeta * w, w * w], fs=rate)
    zi = lfilter_zi(b, a)[:, None] * x[0][None, :]
    y, _ = lfilter(b, a, x, axis=0, zi=zi)
    return y


def soft_tissue(skeleton: Skeleton, markers: MarkerSet, q: np.ndarray, world_T_joint: np.ndarray,
                markers_clean: np.ndarray, rate: float, *, amplitude_m: float,
                rng: np.random.Generator) -> np.ndarray:
    """``(F, M, 3)`` metres: displacement of each marker from its rigid position.

    Parameters
    ----------
    q : (F, D); world_T_joint : (F, J, 4, 4); markers_clean : (F, M, 3) rigid marker positions
    amplitude_m : see the module docstring (0 returns zeros but still draws, keeping the stream aligned)
    """
    F, M = int(markers_clean.shape[0]), int(markers_clean.shape[1])
    f_n = rng.uniform(8.0, 16.0, M)
    zeta = rng.uniform(0.3, 0.5, M)
    direction = rng.normal(size=(M, 3))
    out = np.zeros((F, M, 3))
    if amplitude_m <= 0 or F < 3:
        return out
    dt = 1.0 / rate
    acc = np.gradient(np.gradient(markers_clean, dt, axis=0), dt, axis=0)  # (F, M, 3)
    for m in range(M):
        j = int(markers.joints[m])
        soft = SOFTNESS.get(_SIDE.sub("", skeleton.joint_names[j]), 0.5) * amplitude_m
        a_f = _second_order_lowpass(acc[:, m], rate, f_n[m], zeta[m])
        mag = np.linalg.norm(a_f, axis=1, keepdims=True)
        # linear for small accelerations, saturating at `soft` (flesh does not stretch without end)
        wobble = -soft * np.tanh(mag / _A_REF) * a_f / np.maximum(mag, 1e-12)
        # skin sliding along a direction tangent to the body (perpendicular to the marker's offset)
        o = markers.offsets[m]
        u = direction[m] - (direction[m] @ o) / max(o @ o, 1e-12) * o
        u /= max(np.linalg.norm(u), 1e-12)
        cols = [i for i in np.flatnonzero(skeleton.dof_joint == j) if skeleton.dof_is_rotation[i]]
        kids = skeleton.children(j)
        if kids:
            cols += [i for i in np.flatnonzero(skeleton.dof_joint == kids[0]) if skeleton.dof_is_rotation[i]][:1]
        angle = q[:, cols].sum(axis=1) if cols else np.zeros(F)
        slide_local = soft * np.tanh((angle - angle.mean()) / _ANGLE_REF)[:, None] * u  # (F, 3), joint frame
        slide = np.einsum("fab,fb->fa", world_T_joint[:, j, :3, :3], slide_local)
        out[:, m] = wobble + slide
    return out
