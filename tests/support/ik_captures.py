"""Synthetic captures with ground truth for the IK tests and bench/ik.py.

Small and independent of :mod:`mocap.synth` (whose own captures other tests use): smooth joint
trajectories (walking, running or random) strictly inside the limits, markers placed with
``MarkerSet.positions``, then seeded noise, gaps and spikes. Everything takes an ``rng: np.random.Generator``.
"""

from __future__ import annotations

import numpy as np

from mocap import load_rig
from mocap.markers import MarkerSet, Trajectories
from mocap.skeleton import Skeleton

DEG = np.pi / 180


def _set(q: np.ndarray, sk: Skeleton, name: str, values_deg_or_m: np.ndarray, *, metres: bool = False) -> None:
    q[:, sk.dof_index(name)] = values_deg_or_m if metres else values_deg_or_m * DEG


def _smooth_noise(rng: np.random.Generator, t: np.ndarray, n: int, *, f_max: float = 1.2) -> np.ndarray:
    """``(F, n)`` smooth signals in about [−1, 1]: sums of 4 sinusoids with random frequencies/phases."""
    out = np.zeros((t.size, n))
    for _ in range(4):
        f = rng.uniform(0.1, f_max, n)
        ph = rng.uniform(0, 2 * np.pi, n)
        out += np.sin(2 * np.pi * f * t[:, None] + ph) / 4
    return out


def gait_q(sk: Skeleton, frames: int, rate: float, *, kind: str = "walk",
           rng: np.random.Generator) -> np.ndarray:
    """Joint trajectories ``q (F, D)`` of a walk or run along +X on the ``human`` rig, with smooth
    random variation, clipped 0.5° inside every limit."""
    t = np.arange(frames) / rate
    run = kind == "run"
    stride = 1.4 if run else 0.95  # strides per second
    speed = 3.2 if run else 1.3  # m/s
    ph = 2 * np.pi * stride * t + rng.uniform(0, 2 * np.pi)
    q = np.zeros((frames, sk.n_dofs))
    _set(q, sk, "pelvis_tx", speed * t, metres=True)
    _set(q, sk, "pelvis_ty", 0.02 * np.sin(ph), metres=True)
    _set(q, sk, "pelvis_tz", (-0.08 if run else -0.03) + (0.04 if run else 0.015) * np.cos(2 * ph), metres=True)
    _set(q, sk, "pelvis_yaw", 5 * np.sin(ph))
    _set(q, sk, "pelvis_tilt", (8 if run else 3) + 3 * np.sin(2 * ph))
    _set(q, sk, "pelvis_list", 4 * np.sin(ph))
    for side, off in (("l", 0.0), ("r", np.pi)):
        p = ph + off
        _set(q, sk, f"hip_{side}_flex", (25 + 35 * np.sin(p)) if run else (10 + 25 * np.sin(p)))
        _set(q, sk, f"hip_{side}_abd", 3 + 3 * np.sin(p + 1.0))
        _set(q, sk, f"hip_{side}_rot", 5 * np.sin(p + 0.5))
        knee = (60 + 45 * np.sin(p + 1.2)) if run else (32 + 28 * np.sin(p + 1.2) + 6 * np.sin(2 * p))
        _set(q, sk, f"knee_{side}_flex", knee)
        _set(q, sk, f"ankle_{side}_dorsi", (5 + 15 * np.sin(p - 0.6)) if run else (2 + 10 * np.sin(p - 0.6)))
        _set(q, sk, f"ankle_{side}_inv", 4 * np.sin(p + 0.3))
        _set(q, sk, f"toe_{side}_flex", 10 + 15 * np.sin(p - 1.5))
        arm = p + np.pi  # arms swing against the leg on their side
        _set(q, sk, f"shoulder_{side}_abd", -75 + 4 * np.sin(arm))
        _set(q, sk, f"shoulder_{side}_flex", (30 if run else 20) * np.sin(arm))
        _set(q, sk, f"shoulder_{side}_rot", 10 + 5 * np.sin(arm))
        _set(q, sk, f"elbow_{side}_flex", (90 + 15 * np.sin(arm)) if run else (25 + 10 * np.sin(arm)))
        _set(q, sk, f"forearm_{side}_pron", 20 + 10 * np.sin(arm))
        _set(q, sk, f"wrist_{side}_flex", 10 * np.sin(arm))
        _set(q, sk, f"wrist_{side}_dev", 5 * np.sin(arm))
        _set(q, sk, f"clavicle_{side}_elev", 5 + 3 * np.sin(arm))
        _set(q, sk, f"clavicle_{side}_prot", 4 * np.sin(arm))
    _set(q, sk, "spine_lower_flex", 5 + 2 * np.sin(2 * ph))
    _set(q, sk, "spine_mid_twist", -4 * np.sin(ph))
    _set(q, sk, "spine_upper_twist", -4 * np.sin(ph))
    _set(q, sk, "head_twist", 3 * np.sin(ph))
    # smooth variation on every rotation DOF (±4°), so no two strides are identical
    rot = sk.dof_is_rotation
    q[:, rot] += 4 * DEG * _smooth_noise(rng, t, int(rot.sum()))
    return np.clip(q, sk.lower + 0.5 * DEG, sk.upper - 0.5 * DEG)


def random_q(sk: Skeleton, frames: int, rate: float, *, amplitude: float = 0.35,
             rng: np.random.Generator) -> np.ndarray:
    """Smooth random trajectories: each rotation DOF moves over ``amplitude`` of its range around the
    range's centre (±45° where unlimited); the root wanders and turns."""
    t = np.arange(frames) / rate
    lo = np.where(np.isfinite(sk.lower), sk.lower, -np.pi / 4)
    hi = np.where(np.isfinite(sk.upper), sk.upper, np.pi / 4)
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q = mid + amplitude * half * _smooth_noise(rng, t, sk.n_dofs, f_max=0.8)
    root = sk.dof_joint == sk.roots[0]
    trans = root & ~sk.dof_is_rotation
    q[:, trans] = 0.5 * _smooth_noise(rng, t, int(trans.sum()), f_max=0.3)
    yaw = sk.dof_index("pelvis_yaw") if "pelvis_yaw" in sk.dof_names else None
    if yaw is not None:
        q[:, yaw] = rng.uniform(-np.pi, np.pi) + 1.5 * _smooth_noise(rng, t, 1, f_max=0.2)[:, 0]
    return np.clip(q, sk.lower + 0.5 * DEG, sk.upper - 0.5 * DEG)


def add_gaps(positions: np.ndarray, fraction: float, rng: np.random.Generator, *,
             min_len: int = 5, max_len: int = 40) -> np.ndarray:
    """Copy of ``positions (F, M, 3)`` with contiguous gaps (NaN) until ``fraction`` of samples are gone."""
    out = np.array(positions, dtype=float, copy=True)
    F, M = out.shape[:2]
    missing = np.zeros((F, M), dtype=bool)
    while missing.mean() < fraction:
        m = rng.integers(M)
        n = rng.integers(min_len, max_len + 1)
        s = rng.integers(0, max(1, F - n))
        missing[s:s + n, m] = True
    out[missing] = np.nan
    return out


def add_spikes(positions: np.ndarray, count: int, size: float, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray]:
    """Copy with ``count`` single-sample spikes of ``size`` metres in random directions at present
    samples; returns ``(positions, spikes (count, 2) [frame, marker])``."""
    out = np.array(positions, dtype=float, copy=True)
    ok = np.argwhere(~np.isnan(out[..., 0]))
    pick = ok[rng.choice(len(ok), size=count, replace=False)]
    d = rng.normal(size=(count, 3))
    d *= size / np.linalg.norm(d, axis=1, keepdims=True)
    out[pick[:, 0], pick[:, 1]] += d
    return out, pick


def capture(marker_set: MarkerSet, q: np.ndarray, rate: float, *, noise: float = 0.0, gaps: float = 0.0,
            spikes: int = 0, spike_size: float = 0.05, rng: np.random.Generator) -> Trajectories:
    """Markers of ``q`` with Gaussian noise ``noise`` (m, per coordinate), gaps and spikes."""
    x = marker_set.positions(q)
    if noise:
        x = x + rng.normal(0.0, noise, x.shape)
    if gaps:
        x = add_gaps(x, gaps, rng)
    if spikes:
        x, _ = add_spikes(x, spikes, spike_size, rng)
    return Trajectories(marker_set.names, x, rate)


def human():
    rig = load_rig("human")
    return rig.skeleton, rig.markers


# --- checks of the generator itself -------------------------------------------------------------------
