"""Cleaned captures written back: C3D into a copy of its original (everything else kept), and TRC."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
import pytest

from mocap.clean import CleanOptions, clean_trajectories, write_cleaned, write_report
from mocap.errors import FormatError
from mocap.io import load

DATA = Path(__file__).resolve().parent / "data"

INT16 = DATA / "real/c3d/c3dorg_sample01_Eb015pi.c3d"  # Intel, INT16 points, 16 analog channels
MIPS = DATA / "real/c3d/c3dorg_sample01_Eb015sr.c3d"  # SGI/MIPS big-endian floats
DEC = DATA / "real/c3d/c3dorg_sample01_Eb015vr.c3d"  # DEC VAX floats
WALKING5 = DATA / "real/c3d/opensim_walking5.c3d"  # Intel floats, 12 analog channels at 2000 Hz


def _pyc3d_points(path):
    import c3d

    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = c3d.Reader(fh)
        pts = np.array([p for _, p, _ in r.read_frames(copy=True)])
        return pts, float(r.point_scale)


def _check(original, out, result):
    """The written file re-reads (py-c3d and mocap.io) to the cleaned values; all else is the original's."""
    before, after = original.read_bytes(), out.read_bytes()
    import c3d

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data_start = (int(c3d.Reader(io.BytesIO(after)).header.data_block) - 1) * 512
    assert len(after) == len(before) and after[:data_start] == before[:data_start]  # header + parameters
    src, back = load(original), load(out)
    t = result.trajectories
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(t.positions))
    pts, scale = _pyc3d_points(out)
    tol = max(abs(scale), 1e-3) * 0.51 * 1e-3 + 1e-6  # INT16 files quantise to POINT:SCALE (mm)
    assert np.nanmax(np.abs(back.positions - t.positions)) < tol
    # py-c3d agrees with this project's reader, in file millimetres, Z up
    valid = pts[..., 3] >= 0
    np.testing.assert_array_equal(valid, ~np.isnan(back.positions[..., 0]))
    np.testing.assert_allclose(pts[valid, :3] / 1000.0, back.positions[valid], atol=1e-6)
    # analog data identical
    np.testing.assert_array_equal(back.meta["analog"]["values"], src.meta["analog"]["values"])
    # filled samples: residual ≥ one step and no camera; measured ones keep their residual and cameras
    filled = result.filled
    assert filled.any()
    assert np.all(pts[filled, 3] >= abs(scale) * 0.99) and np.all(pts[filled, 4] == 0)
    measured = result.mask("measured")
    same = measured & (result.source_marker == np.arange(t.n_markers))
    np.testing.assert_array_equal(back.meta["residuals"][same], src.meta["residuals"][same])
    np.testing.assert_array_equal(back.meta["cameras"][same], src.meta["cameras"][same])


def test_cleaned_int16_c3d_keeps_the_rest_of_the_file(tmp_path):
    src = load(INT16)
    r = clean_trajectories(src, options=CleanOptions(swaps=False))
    out = tmp_path / "clean.c3d"
    write_cleaned(r, out, original=INT16)
    _check(INT16, out, r)
    # error estimates in the residual field: the file's residual step is POINT:SCALE (1/12 mm)
    back = load(out)
    est = r.uncertainty[r.filled] * 1000.0
    np.testing.assert_allclose(back.meta["residuals"][r.filled], np.clip(est, 1 / 12, 255 / 12), atol=1 / 24 + 1e-4)


@pytest.mark.slow
def test_big_endian_file_is_rewritten_and_dec_floats_are_refused(tmp_path):
    src = load(MIPS)
    r = clean_trajectories(src, options=CleanOptions(swaps=False))
    write_cleaned(r, tmp_path / "mips.c3d", original=MIPS)
    _check(MIPS, tmp_path / "mips.c3d", r)
    rd = clean_trajectories(load(DEC), options=CleanOptions(swaps=False))
    with pytest.raises(FormatError, match="DEC"):
        write_cleaned(rd, tmp_path / "dec.c3d", original=DEC)
    assert not (tmp_path / "dec.c3d").exists()


def test_frame_count_must_match_the_original(tmp_path):
    r = clean_trajectories(load(INT16).frames(slice(0, 100)), options=CleanOptions(swaps=False))
    with pytest.raises(FormatError, match="frames"):
        write_cleaned(r, tmp_path / "x.c3d", original=INT16)


def test_trc_and_report(tmp_path, cleaned_walk):
    out = tmp_path / "clean.trc"
    write_cleaned(cleaned_walk, out)
    back = load(out)  # written Y up (OpenSim), read back the same way
    t = cleaned_walk.trajectories
    np.testing.assert_array_equal(np.isnan(back.positions), np.isnan(t.positions))
    np.testing.assert_allclose(back.positions, t.positions, atol=1e-6)
    write_report(cleaned_walk, tmp_path / "r.json")
    import json

    assert json.loads((tmp_path / "r.json").read_text())["counts"] == cleaned_walk.report["counts"]


@pytest.mark.slow
def test_walking5_cleaned_c3d_rereads_to_the_same_values(tmp_path):
    """The shared real file (tests/data copy of /work/shared/data/real/c3d/opensim_walking5.c3d)."""
    r = clean_trajectories(load(WALKING5))
    out = tmp_path / "walking5_clean.c3d"
    write_cleaned(r, out, original=WALKING5)
    _check(WALKING5, out, r)
    assert r.events_of("swap") == ()  # nothing in this file looks like a mislabel
