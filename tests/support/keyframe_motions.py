"""Test motions for the keyframe, interpolation and glTF tests.

* :func:`make_motion` — small procedural motions on the ``human`` rig with their true foot contacts,
  independent of :mod:`mocap.synth`: ``walk`` and ``run`` (legs by planar two-link IK, stance feet
  planted), ``jump`` and ``sway`` (standing, arms waving);
* :func:`synth_motions` — every motion of :mod:`mocap.synth` with its true contacts;
* :func:`bvh_files`, :func:`load_bvh` — the real BVH files copied into ``tests/data/real/bvh``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import mocap.synth as synth
from mocap import Motion, load_rig
from mocap.io import load

HERE = Path(__file__).resolve().parents[1]
BVH_DIRS = (HERE / "data" / "real" / "bvh",)
MOTION_NAMES = ("walk", "run", "jump", "sway")

L_THIGH, L_SHANK, ANKLE_H = 0.43, 0.42, 0.08


def _smoothstep(s):
    """Minimum-jerk profile from 0 to 1 on ``s`` in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (s * (6 * s - 15) + 10)


def _leg_ik(hip_x, hip_z, ank_x, ank_z):
    """Sagittal two-link IK: hip flexion and knee flexion (radians) putting the ankle at the target."""
    dx, dz = ank_x - hip_x, ank_z - hip_z
    D = np.clip(np.hypot(dx, dz), 0.2, 0.998 * (L_THIGH + L_SHANK))
    cos_k = (L_THIGH ** 2 + L_SHANK ** 2 - D ** 2) / (2 * L_THIGH * L_SHANK)
    knee = np.pi - np.arccos(np.clip(cos_k, -1, 1))
    beta = np.arctan2(dx, -dz)
    cos_a = (L_THIGH ** 2 + D ** 2 - L_SHANK ** 2) / (2 * L_THIGH * D)
    hip = beta + np.arccos(np.clip(cos_a, -1, 1))
    return hip, knee


def _gait(t, period, speed, duty, clearance, base, bob, low_phase):
    """Pelvis (x, z) and per-leg ankle (x, z), contact for a periodic gait."""
    L = speed * period
    px = speed * t
    pz = base - bob * np.cos(4 * np.pi * (t / period - low_phase))
    out = []
    for offset in (0.0, 0.5):
        phase = (t / period + offset) % 1.0
        n = np.floor(t / period + offset)  # stride index: strike at (n - offset) * period
        strike = (n - offset) * period
        x_plant = speed * strike + 0.52 * duty * L
        stance = phase < duty
        s = (phase - duty) / (1 - duty)
        ax = np.where(stance, x_plant, x_plant + L * _smoothstep(s))
        az = np.where(stance, ANKLE_H, ANKLE_H + clearance * np.sin(np.pi * np.clip(s, 0, 1)) ** 2)
        out.append((ax, az, stance, np.where(stance, 0.0, np.sin(np.pi * np.clip(s, 0, 1)) ** 2)))
    return px, pz, out


def _set(q, sk, name, value):
    q[:, sk.dof_index(name)] = value


def _soft_limits(q, lower, upper, margin=0.1):
    """Values pushed smoothly (C¹) inside ``[lower, upper]``: unchanged away from the limits."""
    q = q.copy()
    for lo_side in (False, True):
        lim = lower if lo_side else upper
        sign = -1.0 if lo_side else 1.0
        knee = lim - sign * margin
        over = sign * (q - knee)  # > 0 past the knee of the curve
        finite = np.isfinite(lim)
        soft = knee + sign * margin * np.tanh(np.maximum(over, 0.0) / margin)
        q = np.where(finite & (over > 0), soft, q)
    return q


def make_motion(name: str, *, rate: float = 120.0, duration: float | None = None) -> tuple[Motion, np.ndarray]:
    """A smooth test motion on the human rig and its true contacts ``(F, 2)`` (left, right)."""
    sk = load_rig("human").skeleton
    if name not in MOTION_NAMES:
        raise ValueError(f"unknown test motion {name!r}; available: {', '.join(MOTION_NAMES)}")
    duration = {"walk": 4.0, "run": 3.0, "jump": 2.5, "sway": 4.0}[name] if duration is None else duration
    F = round(duration * rate) + 1
    t = np.arange(F) / rate
    q = np.zeros((F, sk.n_dofs))
    contacts = np.zeros((F, 2), dtype=bool)
    w = 2 * np.pi
    # arms down by the sides, elbows a little bent
    for side in ("l", "r"):
        _set(q, sk, f"shoulder_{side}_abd", np.radians(-78))
        _set(q, sk, f"elbow_{side}_flex", np.radians(15))
    if name in ("walk", "run"):
        period, speed, duty, clr, base, bob, low = ((1.0, 1.1, 0.6, 0.07, 0.85, 0.025, 0.05) if name == "walk"
                                                    else (0.72, 2.6, 0.38, 0.15, 0.86, 0.03, 0.19))
        px, pz, legs = _gait(t, period, speed, duty, clr, base, bob, low)
        # the pelvis faces forward and stays level, so the sagittal leg IK plants the stance foot exactly
        _set(q, sk, "pelvis_tx", px)
        _set(q, sk, "pelvis_tz", pz - 0.93)
        _set(q, sk, "spine_mid_twist", -np.radians(5) * np.sin(w * t / period))
        _set(q, sk, "spine_upper_bend", np.radians(2) * np.sin(w * t / period))
        _set(q, sk, "spine_lower_flex", np.radians(4 if name == "walk" else 10))
        for side, (ax, az, stance, swing) in zip(("l", "r"), legs):
            hip, knee = _leg_ik(px, pz, ax, az)
            _set(q, sk, f"hip_{side}_flex", hip)
            _set(q, sk, f"knee_{side}_flex", knee)
            flat = knee - hip  # foot level with the floor
            _set(q, sk, f"ankle_{side}_dorsi", (1 - swing) * flat + swing * np.radians(5))
            _set(q, sk, f"toe_{side}_flex", np.radians(20) * swing)
            contacts[:, 0 if side == "l" else 1] = stance
        arm = np.sin(w * t / period)
        amp = np.radians(20 if name == "walk" else 35)
        _set(q, sk, "shoulder_l_flex", -amp * arm)
        _set(q, sk, "shoulder_r_flex", amp * arm)
        _set(q, sk, "elbow_l_flex", np.radians(15 if name == "walk" else 80) - 0.2 * arm)
        _set(q, sk, "elbow_r_flex", np.radians(15 if name == "walk" else 80) + 0.2 * arm)
        _set(q, sk, "neck_flex", np.radians(3) * np.sin(2 * w * t / period))
    elif name == "jump":
        # crouch (0.6 s), push off, flight of 0.4 s, land and recover
        t0, t1, t2 = 0.5, 1.1, 1.5
        crouch = np.where(t < t1, 0.07 * np.sin(np.pi * np.clip((t - t0) / (t1 - t0), 0, 1)) ** 2, 0.0)
        g = 9.81
        v0 = g * (t2 - t1) / 2
        flight = np.where((t >= t1) & (t <= t2), v0 * (t - t1) - 0.5 * g * (t - t1) ** 2, 0.0)
        land = np.where(t > t2, 0.06 * np.sin(np.pi * np.clip((t - t2) / 0.6, 0, 1)), 0.0)
        pz = 0.90 - crouch + flight - land
        px = np.full(F, 0.0)
        for side in ("l", "r"):
            ank_z = np.where((t >= t1) & (t <= t2), ANKLE_H + np.maximum(flight - 0.03, 0.0), ANKLE_H)
            hip, knee = _leg_ik(px, pz, np.zeros(F), ank_z)
            _set(q, sk, f"hip_{side}_flex", hip)
            _set(q, sk, f"knee_{side}_flex", knee)
            _set(q, sk, f"ankle_{side}_dorsi", knee - hip)
            contacts[:, 0 if side == "l" else 1] = ~((t > t1 + 0.02) & (t < t2 - 0.02))
        _set(q, sk, "pelvis_tz", pz - 0.93)
        arms = np.radians(-78) + np.radians(150) * np.clip(flight / max(flight.max(), 1e-9), 0, 1)
        _set(q, sk, "shoulder_l_abd", arms)
        _set(q, sk, "shoulder_r_abd", arms)
        _set(q, sk, "spine_lower_flex", np.radians(25) * crouch / 0.07)
    else:  # sway: standing, weight shift, left arm waving, head turning
        _set(q, sk, "pelvis_ty", 0.03 * np.sin(w * 0.3 * t))
        _set(q, sk, "pelvis_tz", -0.005)
        _set(q, sk, "pelvis_list", np.radians(2) * np.sin(w * 0.3 * t))
        _set(q, sk, "shoulder_l_abd", np.radians(60))
        _set(q, sk, "elbow_l_flex", np.radians(70) + np.radians(35) * np.sin(w * 1.2 * t))
        _set(q, sk, "forearm_l_pron", np.radians(30) * np.sin(w * 1.2 * t + 1))
        _set(q, sk, "wrist_l_flex", np.radians(20) * np.sin(w * 2.4 * t))
        _set(q, sk, "head_twist", np.radians(40) * np.sin(w * 0.25 * t))
        _set(q, sk, "spine_mid_twist", np.radians(10) * np.sin(w * 0.25 * t))
        contacts[:] = True
    q = _soft_limits(q, sk.lower, sk.upper)
    return Motion(sk, q, rate, {"source": f"test motion {name}"}), contacts


def synth_motions(rate: float = 120.0, seconds: float = 4.0) -> list[tuple[str, Motion, np.ndarray]]:
    """``(name, motion, contacts (F, 2))`` for every motion of :mod:`mocap.synth`, whose motions carry
    their true foot contacts in ``meta["contacts"]``."""
    out = []
    for n in synth.MOTION_NAMES:
        m = synth.make_motion(synth.MotionSpec(name=n, seconds=seconds, rate=rate), rng=0)
        contacts = np.asarray(m.meta.get("contacts", np.zeros((m.n_frames, 2), bool)), dtype=bool)
        out.append((str(n), m, contacts))
    return out


# --- BVH -----------------------------------------------------------------------------------------
def bvh_files() -> list[Path]:
    files: list[Path] = []
    for d in BVH_DIRS:
        if d.is_dir():
            files.extend(sorted(d.glob("*.bvh")))
    return files


def load_bvh(path: Path) -> Motion:
    """A real BVH file as a :class:`Motion` (metres, Z up)."""
    m = load(path)
    assert isinstance(m, Motion), f"{path.name} holds {type(m).__name__}"
    return m
