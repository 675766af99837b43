"""Helpers shared by the mapping and transfer tests.

Synthetic motions come from :mod:`mocap.synth` (``generate_motion`` on the ``human`` rig, with the
truth contacts of its sole sites); real files from ``tests/data/real/bvh``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mocap.kinematics import forward_kinematics
from mocap.motion import Motion
from mocap.rigs import load_rig

REAL_BVH_DIR = Path(__file__).resolve().parents[1] / "data" / "real" / "bvh"
REAL_BVH = sorted(p.name for p in REAL_BVH_DIR.glob("*.bvh")) if REAL_BVH_DIR.is_dir() else []
#: BVH files whose units the reader cannot guess (the CMU conversions: 0.0254/0.45 m per unit)
BVH_UNITS = {"cmu_12_01_walk_cgspeed.bvh": 0.05644}


def synth_motion(name: str, *, seconds: float = 2.0, rate: float = 50.0, seed: int = 0
                 ) -> tuple[Motion, dict[str, np.ndarray]]:
    """A :mod:`mocap.synth` motion of the ``human`` rig as it is, and its truth contacts by sole site."""
    from mocap.synth import MotionSpec, make_motion

    m = make_motion(MotionSpec(name, seconds=seconds, rate=rate), rng=seed, subject=load_rig("human"))
    truth = dict(zip(m.meta["contact_sites"], np.asarray(m.meta["site_contacts"]).T))
    return m, truth


def real_bvh(name: str, *, frames: int = 120, rate: float = 60.0) -> Motion:
    """The first ``frames`` frames of a real BVH file, decimated to about ``rate`` Hz."""
    from mocap.io import load

    opts = {"units": BVH_UNITS[name]} if name in BVH_UNITS else {}
    m = load(REAL_BVH_DIR / name, **opts)
    step = max(1, round(m.rate / rate))
    return Motion(m.skeleton, m.q[: frames * step : step], m.rate / step, dict(m.meta))


def bone_directions(skeleton, q: np.ndarray, joints: list[str]) -> np.ndarray:
    """World unit vectors ``(F, len(joints), 3)`` from each named joint to its first child."""
    P = forward_kinematics(skeleton, q)[..., :3, 3]
    out = []
    for name in joints:
        j = skeleton.joint_index(name)
        c = skeleton.children(j)[0]
        d = P[:, c] - P[:, j]
        out.append(d / np.linalg.norm(d, axis=-1, keepdims=True))
    return np.stack(out, axis=1)


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (degrees) between unit vectors ``(..., 3)``."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def wrapped(d: np.ndarray) -> np.ndarray:
    """Angle differences wrapped into (-π, π]."""
    return (np.asarray(d) + np.pi) % (2 * np.pi) - np.pi
