"""A cleaned capture written back into its own C3D file: only the marker samples change.

Why patch the original instead of writing a new file
----------------------------------------------------
A lab's C3D holds much more than markers: analog channels (force plates, EMG), force-plate geometry,
events, subject parameters, manufacturer groups. ``c3d.Writer`` rebuilds the parameter section
from what it understands and re-encodes analog samples through float scale factors (``astype`` on
INT16 data truncates, so a round trip can move a sample by one count). Here the original bytes are
copied and only the 3-D point words of the data section are rewritten, in the file's own storage
(INT16 × ``POINT:SCALE`` or float32) and byte order. Header, parameters, analog samples and any
trailing blocks stay bit-identical.

py-c3d (``c3d.Reader``) supplies the layout: where the data start, how many points, the scale, the
frame count and the analog words per frame; the result re-reads with py-c3d and
:func:`mocap.io.load`.

What each sample becomes
------------------------
* measured: the four words of the input sample it came from (``source_marker``: an undone label
  swap moves the residual and camera mask with the coordinates), unchanged;
* filled: the new coordinates, a residual carrying the fill's error estimate in file units
  (rounded to the file's residual resolution ``|POINT:SCALE|``, clipped to 1…255 steps, so a
  filled sample never reads as "no residual"), and an empty camera mask — no camera saw it;
* missing: residual word −1 and zero coordinates, the C3D convention for an invalid point.

DEC (VAX) float files are refused: writing VAX floats is not supported.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError
from mocap.io.axes import resolve_units, resolve_up
from mocap.markers import Trajectories

__all__ = ["cleaned_c3d_bytes", "write_cleaned_c3d"]

_INTEL, _DEC, _MIPS = 84, 85, 86


class _Layout(NamedTuple):
    proc: int
    points: int
    scale: float
    frames: int
    is_float: bool
    word: int
    frame_bytes: int
    start: int


def _layout(data: bytes, source) -> _Layout:
    """Where the point words are, from py-c3d's reading of the header and parameters."""
    import c3d as pyc3d

    if len(data) < 512 or data[1] != 0x50:
        raise FormatError(source, "header (block 1)", "not a C3D file")
    pblock = data[0]
    proc = data[(pblock - 1) * 512 + 3] if (pblock - 1) * 512 + 3 < len(data) else 0
    if proc not in (_INTEL, _DEC, _MIPS):
        raise FormatError(source, f"parameter section (block {pblock}), byte 4", f"processor type {proc} unknown")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            r = pyc3d.Reader(io.BytesIO(data))
            points, scale = int(r.point_used), float(r.point_scale)
            frames = int(r.last_frame) - int(r.first_frame) + 1
            analog_words, data_block = int(r.header.analog_count), int(r.header.data_block)
        except Exception as exc:  # noqa: BLE001 -- py-c3d raises whatever its parsing hits on a bad file
            raise FormatError(source, "header/parameter section",
                              f"py-c3d cannot read it ({type(exc).__name__}: {exc})") from None
    is_float = scale < 0
    word = 4 if is_float else 2
    frame_bytes = (4 * points + analog_words) * word
    start = (data_block - 1) * 512
    if start + frames * frame_bytes > len(data):
        raise FormatError(source, "data section", "the data section runs past the end of the file")
    if proc == _DEC and is_float:
        raise FormatError(source, "parameter section, processor type",
                          "DEC (VAX) float files cannot be rewritten; convert them with mocap.io.save first")
    return _Layout(proc, points, scale, frames, is_float, word, frame_bytes, start)


def cleaned_c3d_bytes(original: bytes, trajectories: Trajectories, source_marker: np.ndarray, filled: np.ndarray,
                      uncertainty: np.ndarray, *, source=None) -> bytes:
    """The bytes of ``original`` with its point samples replaced (see the module docstring).

    Parameters
    ----------
    original : the C3D file the capture was read from
    trajectories : the cleaned capture, metres, in the internal frame; its ``source_units`` and
        ``source_up`` are how the file was read, and are inverted here
    source_marker : ndarray (F, M) int, the input label whose measured sample each sample is (−1: not measured)
    filled : ndarray (F, M) bool
    uncertainty : ndarray (F, M) metres, the error estimate of filled samples
    """
    lay = _layout(original, source)
    F, M = trajectories.n_frames, trajectories.n_markers
    if (F, M) != (lay.frames, lay.points):
        raise FormatError(source, "data section", f"the file has {lay.frames} frames × {lay.points} points, "
                                                  f"the cleaned capture {F} × {M}")
    src = np.asarray(source_marker, dtype=np.int64)
    filled = np.asarray(filled, dtype=bool)
    if src.shape != (F, M) or filled.shape != (F, M) or np.shape(uncertainty) != (F, M):
        raise FormatError(source, "arguments", f"source_marker, filled and uncertainty must have shape ({F}, {M})")
    _, s = resolve_units(trajectories.source_units)
    _, C = resolve_up(trajectories.source_up)
    xyz = (np.asarray(trajectories.positions, dtype=float) @ C) / s  # file axes and units
    big = lay.proc == _MIPS
    n_words = lay.frame_bytes // lay.word
    dt: np.dtype = np.dtype((">f4" if big else "<f4") if lay.is_float else (">i2" if big else "<i2"))
    chunk = np.frombuffer(original, dtype=dt, count=F * n_words, offset=lay.start).reshape(F, n_words)
    words = chunk.copy()
    pts_in = chunk[:, :4 * M].reshape(F, M, 4)
    pts = pts_in.copy()
    rows = np.arange(F)[:, None]
    measured = src >= 0
    pts[measured] = pts_in[rows, np.clip(src, 0, M - 1)][measured]
    scale_mag = abs(lay.scale)
    res_steps = np.clip(np.rint(np.nan_to_num(np.asarray(uncertainty, float) / s / scale_mag, nan=255.0)), 1, 255)
    fill = filled & ~measured & np.isfinite(xyz).all(axis=-1)
    coords = xyz if lay.is_float else np.rint(xyz / scale_mag)
    if not lay.is_float and np.any(np.abs(coords[fill]) > 32767):
        raise FormatError(source, "data section", "a filled sample lies outside the INT16 range of POINT:SCALE")
    pts[fill, :3] = coords[fill]
    pts[fill, 3] = res_steps[fill]  # camera mask 0: no camera saw it
    gone = ~measured & ~fill
    pts[gone, :3] = 0
    pts[gone, 3] = -1
    words[:, :4 * M] = pts.reshape(F, 4 * M)
    out = bytearray(original)
    out[lay.start:lay.start + F * lay.frame_bytes] = words.astype(dt).tobytes()
    return bytes(out)


def write_cleaned_c3d(original: str | Path, path: str | Path, trajectories: Trajectories, source_marker: np.ndarray,
                      filled: np.ndarray, uncertainty: np.ndarray) -> None:
    """Write ``trajectories`` into a copy of the C3D file ``original`` at ``path`` (atomically)."""
    original = Path(original)
    try:
        data = original.read_bytes()
    except OSError as exc:
        raise FormatError(original, None, f"cannot read it ({exc.strerror})") from None
    atomic_write_bytes(path, cleaned_c3d_bytes(data, trajectories, source_marker, filled, uncertainty, source=original))
