"""Cross-validation on real captures: hide measured samples, fill them, compare with what was measured.

Slow: reads the shared real files (copies in tests/data of /work/shared/data/real/c3d/opensim_walking5.c3d
and /work/shared/data/opensim/subject01_walk1.trc).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocap.clean import CleanOptions, clean_trajectories, rigid_fill, spline_fill
from mocap.clean.segments import segment_of
from mocap.io import load

DATA = Path(__file__).resolve().parent / "data"


def _hide(present: np.ndarray, length: int, count: int, rng: np.random.Generator, ctx: int = 4) -> np.ndarray:
    F, M = present.shape
    hide = np.zeros_like(present)
    for _ in range(count * 50):
        if hide.sum() >= count * length:
            break
        m, a = int(rng.integers(M)), int(rng.integers(ctx, F - length - ctx))
        if present[a - ctx:a + length + ctx, m].all() and not hide[a - ctx:a + length + ctx, m].any():
            hide[a:a + length, m] = True
    return hide


def _cv(path, length: int, seed: int = 0):
    traj = load(path)
    r = clean_trajectories(traj, options=CleanOptions(fill=()))
    present = r.mask("measured")
    pos = np.where(present[..., None], r.trajectories.positions, np.nan)
    hide = _hide(present, length, 40, np.random.default_rng(seed))
    mates = segment_of(tuple(tuple(traj.index(n) for n in g) for g in r.report["segments"]), traj.n_markers)
    out = {}
    for name in ("spline", "rigid"):
        if name == "spline":
            v, u, got = spline_fill(pos, present & ~hide, hide, max_frames=length)
        else:
            v, u, got = rigid_fill(pos, present & ~hide, hide, mates)
        e = np.linalg.norm(v - pos, axis=-1)[got]
        out[name] = (float(np.sqrt(np.mean(e**2))) if e.size else np.nan, int(e.size),
                     float(np.sqrt(np.mean(u[got] ** 2))) if e.size else np.nan)
    return r, out


@pytest.mark.slow
def test_walking5_fills_hidden_samples_within_millimetres():
    r, out = _cv(DATA / "real/c3d/opensim_walking5.c3d", 10)
    assert r.events_of("swap") == ()
    rms, n, est = out["spline"]
    assert n >= 200 and rms < 0.002
    rms, n, est = out["rigid"]
    assert n >= 50 and rms < 0.003
    assert 0.3 < rms / est < 3.0  # the estimate is of the right size


@pytest.mark.slow
def test_subject01_trc_short_gaps():
    _, out = _cv(DATA / "opensim/subject01_walk1.trc", 2)
    rms, n, _ = out["spline"]
    assert n >= 40 and rms < 0.004
