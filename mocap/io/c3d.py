"""C3D marker files: read into :class:`~mocap.markers.Trajectories` (with analog data in ``meta``), write back.

Why py-c3d
----------
C3D files come from three processor families: Intel (little-endian IEEE), DEC (VAX F-floats) and
SGI/MIPS (big-endian), each with INT16 or float storage. py-c3d (``import c3d``, 0.6.0) reads all of
them and writes C3D, in pure Python with numpy; ezc3d, the other maintained library, refuses MIPS
files ("MIPS processor type not supported yet"), which rules out C3D.org's own sample set
(``Eb015sr.c3d``). py-c3d parses the header and the parameter section here: processor type,
byte order, DEC float conversion, groups and parameters, the frame range (``TRIAL:ACTUAL_*_FIELD``,
``POINT:FRAMES``/``LONG_FRAMES``) and its own consistency checks.

Bounded reading
---------------
py-c3d trusts the file. Before it runs, :func:`parse` checks the header and walks the parameter
section itself, so a record that runs past its section or a parameter whose dimensions claim more
bytes than it holds is refused with the byte offset and the parameter's name; after it, every
count is checked against the file size *before* anything is allocated (a header that declares a
million frames in a 150 kB file is a :class:`~mocap.errors.FormatError`, not a 1 GB array). Anything
py-c3d raises on garbage (``AssertionError``, ``struct.error``, ``KeyError``, …) becomes a
``FormatError`` too, and its warnings go to ``meta["warnings"]`` instead of the console.

The data section is then decoded in one vectorised pass with py-c3d's data types and DEC converter:
the same arithmetic as ``c3d.Reader.read_frames`` (which loops over frames in Python and is ~30×
slower; ``engine="py-c3d"`` uses it, and the tests check that both agree on every sample file).

Conventions
-----------
A sample whose residual word is negative is missing (NaN), as are non-finite coordinates. Exact
(0, 0, 0) samples with a valid residual are kept (Vicon writes gaps that way; ``zero_is_missing=True``
turns them into NaN). Coordinates are in ``POINT:UNITS`` (``units=`` overrides it; INT16 data are
multiplied by ``POINT:SCALE``), converted to metres; C3D labs are usually Z up, so ``up="Z"`` is the
default (``"Y"`` for Y-up labs, ``"auto"`` to guess). Labels are the first ``POINT:USED`` entries of
``POINT:LABELS`` (then ``LABELS2`` …), trimmed and made unique with
:func:`~mocap.markers.unique_names`.

``meta`` holds: ``processor`` (``"Intel"``, ``"DEC"``, ``"MIPS"``), ``storage`` (``"int16"`` or
``"float"``), ``header`` (raw header fields), ``point_scale``, ``residuals`` ``(F, M)`` (file units,
NaN where missing), ``cameras`` ``(F, M)`` uint8, ``analog`` (``labels``, ``rate``, ``values (S, A)``
scaled as ``(raw − OFFSET) · SCALE · GEN_SCALE``, ``units``) unless ``analog=False``, ``groups``
and ``warnings``.

Writing uses ``c3d.Writer``: Intel, float storage, ``POINT:UNITS`` ``units`` (default mm), the source
labels (duplicates allowed in C3D), the residuals and camera masks when ``meta`` has them for the same
shape, and the analog channels when they fit the frame count. C3D → C3D therefore preserves
coordinates to float32 precision.
"""

from __future__ import annotations

import io
import math
import struct
import warnings
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError, SpecificationError
from mocap.io.axes import guess_up, resolve_units, resolve_up
from mocap.io.textfile import Source, read_source
from mocap.markers import Trajectories, unique_names

__all__ = ["read", "parse", "write", "to_bytes", "ENGINES"]

ENGINES = ("numpy", "py-c3d")
_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
_BLOCK = 512


def read(path: str | Path, **options) -> Trajectories:
    """Read a C3D file; see :func:`parse` for the options."""
    return parse(read_source(path), source=path, **options)


# --------------------------------------------------------------------------------------------
# structural validation, before py-c3d sees the bytes
# --------------------------------------------------------------------------------------------
def _check_structure(data: bytes, source: Source) -> tuple[int, int, int]:
    """Validate the header and walk the parameter section; returns (param block, n blocks, processor)."""
    size = len(data)
    if size < _BLOCK:
        raise FormatError(source, "header (block 1)",
                          f"the file has {size} bytes; a C3D file starts with a 512-byte header")
    if data[1] != 0x50:
        raise FormatError(source, "header (block 1), byte 2",
                          f"key byte is 0x{data[1]:02X}, not 0x50: not a C3D file")
    pblock = data[0]
    start = (pblock - 1) * _BLOCK
    if pblock < 2:
        raise FormatError(source, "header (block 1), byte 1",
                          f"parameter section at block {pblock} (it follows the header: block 2 or later)")
    if start + 4 > size:
        raise FormatError(source, "header (block 1), byte 1",
                          f"parameter section at block {pblock} is outside the file ({size} bytes)")
    n_blocks, proc = data[start + 2], data[start + 3]
    if proc not in _PROCESSORS:
        raise FormatError(source, f"parameter section (block {pblock}), byte 4",
                          f"processor type {proc} is not Intel (84), DEC (85) or MIPS (86)")
    end = start + n_blocks * _BLOCK
    if n_blocks == 0 or end > size:
        raise FormatError(source, f"parameter section (block {pblock}), byte 3",
                          f"the section claims {n_blocks} blocks (to byte {end}) in a file of {size} bytes")
    (data_block,) = struct.unpack_from(">H" if proc == 86 else "<H", data, 16)
    if data_block < pblock + n_blocks:
        raise FormatError(source, "header (block 1), words 1 and 9",
                          f"the parameter section (blocks {pblock}-{pblock + n_blocks - 1}) overlaps the data, "
                          f"which starts at block {data_block}")
    i16 = ">h" if proc == 86 else "<h"
    pos = start + 4
    group_names: dict[int, str] = {}
    seen: set[tuple[int, str]] = set()
    while pos + 2 <= end:
        nchars, gid = struct.unpack_from("bb", data, pos)
        if nchars == 0 or gid == 0:
            break
        name_end = pos + 2 + abs(nchars)
        if name_end + 2 > end:
            raise FormatError(source, f"parameter section, byte {pos}", "a record name runs past the section's end")
        name = data[pos + 2:name_end].decode("latin-1").upper()
        if not name.isprintable():  # a damaged name must not put control characters into the message
            name = ascii(name)
        where = (f"parameter {group_names.get(abs(gid), f'group {abs(gid)}')}:{name} (byte {pos})" if gid > 0
                 else f"group {name} (byte {pos})")
        if gid < 0:
            group_names[-gid] = name
        (offset,) = struct.unpack_from(i16, data, name_end)
        if offset == 0:
            rec_end = end
        elif offset < 2:
            raise FormatError(source, where, f"offset to the next record is {offset}")
        else:
            rec_end = name_end + offset
        if rec_end > end:
            raise FormatError(source, where, f"the record runs past the parameter section (to byte {rec_end}, "
                                             f"section ends at {end})")
        body = data[name_end + 2:rec_end]
        if gid > 0:
            key = (gid, name)
            if key in seen:
                raise FormatError(source, where, "parameter defined twice")
            seen.add(key)
            if len(body) < 2:
                raise FormatError(source, where, "truncated parameter record")
            bpe, ndim = struct.unpack_from("bB", body, 0)
            if bpe not in (-1, 1, 2, 4, 8):
                raise FormatError(source, where, f"{bpe} bytes per element (expected -1, 1, 2 or 4)")
            if 2 + ndim > len(body):
                raise FormatError(source, where, f"{ndim} dimensions do not fit in the record")
            dims = body[2:2 + ndim]
            total = abs(bpe) * math.prod(dims)
            if 2 + ndim + total + 1 > len(body):
                raise FormatError(source, where, f"dimensions {list(dims)} need {total} bytes; the record holds "
                                                 f"{max(0, len(body) - 3 - ndim)}")
            desc = body[2 + ndim + total]
            if 2 + ndim + total + 1 + desc > len(body):
                raise FormatError(source, where, "the description runs past the record")
        else:
            if len(body) < 1 or 1 + body[0] > len(body):
                raise FormatError(source, where, "the group description runs past the record")
        if offset == 0:
            break
        pos = rec_end
    return pblock, n_blocks, proc


def _char_array(p, key: str, source: Source) -> list[str]:
    """The strings of a character-array parameter (dimensions ``[width, count, …]``), trimmed."""
    dims = list(p.dimensions)
    raw = p.bytes or b""
    if not dims or p.bytes_per_element != -1:
        raise FormatError(source, f"parameter {key}", "expected a character array")
    width = dims[0]
    n = math.prod(dims[1:]) if len(dims) > 1 else 1
    if width * n != len(raw):
        raise FormatError(source, f"parameter {key}", f"dimensions {dims} do not match its {len(raw)} bytes")
    out = []
    for i in range(n):
        chunk = raw[i * width:(i + 1) * width]
        try:
            text = chunk.decode("utf-8")
        except UnicodeDecodeError:
            text = chunk.decode("latin-1")
        out.append(text.strip().strip("\x00").strip())
    return out


def _labels(reader, group: str, count: int, source: Source) -> list[str]:
    """The first ``count`` labels of ``GROUP:LABELS``, ``LABELS2`` …, padded with "" if fewer."""
    out: list[str] = []
    k = 1
    while len(out) < count:
        key = f"{group}:LABELS" + ("" if k == 1 else str(k))
        p = reader.get(key)
        if p is None:
            break
        out.extend(_char_array(p, key, source))
        k += 1
    return (out + [""] * count)[:count]


def _text_param(reader, key: str) -> str | None:
    p = reader.get(key)
    if p is None:
        return None
    raw = p.bytes or b""
    try:
        return raw.decode("utf-8").strip().strip("\x00").strip()
    except UnicodeDecodeError:
        return raw.decode("latin-1").strip().strip("\x00").strip()


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def parse(data: bytes, *, source: Source = None, up: str = "Z", units: str | float | None = None,
          analog: bool = True, zero_is_missing: bool = False, engine: str = "numpy") -> Trajectories:
    """Parse C3D bytes into :class:`Trajectories` (metres, Z up); see the module docstring.

    Parameters
    ----------
    up : ``"Z"`` (default), ``"Y"`` or ``"auto"``
    units : override ``POINT:UNITS``
    analog : keep the analog channels in ``meta["analog"]``
    zero_is_missing : treat exact (0, 0, 0) samples as missing
    engine : ``"numpy"`` (vectorised, default) or ``"py-c3d"`` (``Reader.read_frames``, a reference)
    """
    import c3d as pyc3d

    if engine not in ENGINES:
        raise SpecificationError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    auto_up = str(up).strip().lower() == "auto"
    if not auto_up:
        resolve_up(up)
    pblock, n_blocks, proc = _check_structure(data, source)
    caught: list[str] = []
    with warnings.catch_warnings(record=True) as wlist, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        try:
            reader = pyc3d.Reader(io.BytesIO(data))
        except Exception as exc:  # py-c3d raises whatever its parsing hits on garbage
            raise FormatError(source, "header/parameter section",
                              f"py-c3d cannot read it ({type(exc).__name__}: {exc})") from None
        try:
            fields = _fields(reader, data, source, pblock, n_blocks)
        except FormatError:
            raise
        except Exception as exc:
            raise FormatError(source, "parameter section",
                              f"inconsistent parameters ({type(exc).__name__}: {exc})") from None
        if engine == "numpy":
            xyz, invalid, residual, camera, analog_raw = _decode(data, reader, fields)
        else:
            xyz, invalid, residual, camera, analog_raw = _decode_pyc3d(reader, fields, source)
        analog_meta = (_analog(reader, fields, analog_raw, source, scaled=engine == "py-c3d")
                       if analog and analog_raw is not None else None)
        caught.extend(str(w.message) for w in wlist)

    if zero_is_missing:
        invalid = invalid | np.all(xyz == 0.0, axis=-1)
    xyz = np.where(invalid[..., None], np.nan, xyz)
    residual = np.where(invalid, np.nan, residual)
    camera = np.where(invalid, 0, camera)  # the camera byte of a missing sample means nothing

    if units is None:
        unit_text = fields["units"] or "mm"
        try:
            unit_name, scale = resolve_units(unit_text)
        except SpecificationError as exc:
            raise FormatError(source, "parameter POINT:UNITS", str(exc)) from None
    else:
        unit_name, scale = resolve_units(units)
    guessed = None
    if auto_up:
        guessed = guess_up(xyz)
        up = guessed or "Z"
    up_letter, C = resolve_up(up)
    positions = (xyz * scale) @ C.T

    meta: dict = {
        "source_format": "c3d",
        "processor": _PROCESSORS[proc],
        "storage": "float" if fields["is_float"] else "int16",
        "header": fields["header"],
        "point_scale": fields["point_scale"],
        "residuals": residual.astype(np.float32),
        "cameras": camera.astype(np.uint8),
        "groups": fields["groups"],
        "warnings": caught,
        "up_guess": guessed,
        "file_units": fields["units"],
        "units_assumed": fields["units"] is None and units is None,
    }
    if analog_meta is not None:
        meta["analog"] = analog_meta
    labels = fields["labels"]
    return Trajectories(unique_names(labels), positions, fields["rate"], source_units=unit_name,
                        source_up=up_letter, source_names=tuple(labels), first_frame=fields["first_frame"],
                        meta=meta)


def _fields(reader, data: bytes, source: Source, pblock: int, n_blocks: int) -> dict:
    """Everything needed to decode the data section, checked against the file size."""
    hdr = reader.header
    M = int(reader.point_used)
    scale = float(reader.point_scale)
    if not math.isfinite(scale) or scale == 0.0:
        raise FormatError(source, "parameter POINT:SCALE", f"scale {scale!r} (must be finite and non-zero)")
    rate = float(reader.point_rate)
    if not (math.isfinite(rate) and rate > 0):
        raise FormatError(source, "parameter POINT:RATE", f"rate {rate!r} (must be positive)")
    try:
        first, last = int(reader.first_frame), int(reader.last_frame)
    except Exception as exc:
        raise FormatError(source, "frame range (header, TRIAL:ACTUAL_*_FIELD, POINT:FRAMES)",
                          f"unreadable ({type(exc).__name__}: {exc})") from None
    n_frames = last - first + 1
    if n_frames < 0:
        raise FormatError(source, "header, frame range", f"last frame {last} is before first frame {first}")
    is_float = scale < 0
    word = 4 if is_float else 2
    apf = int(hdr.analog_per_frame)
    n_analog_words = int(hdr.analog_count)
    analog_used = int(reader.analog_used)
    if n_analog_words != analog_used * apf:
        raise FormatError(source, "header, analog count",
                          f"{n_analog_words} analog values per frame but ANALOG:USED {analog_used} × {apf} per frame")
    frame_bytes = (4 * M + n_analog_words) * word
    data_block = int(hdr.data_block)
    if data_block <= pblock:
        raise FormatError(source, "header, data start block",
                          f"data block {data_block} is not after the parameter section (block {pblock})")
    start = (data_block - 1) * _BLOCK
    need = start + n_frames * frame_bytes
    if need > len(data):
        raise FormatError(source, "data section",
                          f"{n_frames} frames × {frame_bytes} bytes from block {data_block} need {need} bytes; "
                          f"the file has {len(data)}")
    units = _text_param(reader, "POINT:UNITS")
    header = {"parameter_block": pblock, "parameter_blocks": n_blocks, "points": int(hdr.point_count),
              "analog_values_per_frame": n_analog_words, "first_frame": int(hdr.first_frame),
              "last_frame": int(hdr.last_frame), "max_interp_gap": int(hdr.max_gap),
              "scale": float(hdr.scale_factor), "data_block": data_block,
              "analog_samples_per_frame": apf, "frame_rate": float(hdr.frame_rate)}
    return {"n_points": M, "point_scale": scale, "rate": rate, "first_frame": first, "n_frames": n_frames,
            "is_float": is_float, "word": word, "apf": apf, "n_analog_words": n_analog_words,
            "analog_used": analog_used, "start": start, "frame_bytes": frame_bytes,
            "units": units or None, "labels": _labels(reader, "POINT", M, source),
            "groups": [str(k) for k in reader.group_keys()], "header": header}


def _decode(data: bytes, reader, f: dict):
    """Vectorised decoding of the data section (the arithmetic of ``Reader.read_frames``)."""
    from c3d.c3d import DEC_to_IEEE_BYTES

    F, M, apf = f["n_frames"], f["n_points"], f["apf"]
    n_words = 4 * M + f["n_analog_words"]
    dt = reader._dtypes
    chunk = data[f["start"]:f["start"] + F * f["frame_bytes"]]
    scale_mag = abs(f["point_scale"])
    with np.errstate(all="ignore"):
        if f["is_float"]:
            if dt.is_dec:
                words = DEC_to_IEEE_BYTES(chunk).reshape(F, n_words)
            else:
                words = np.frombuffer(chunk, dtype=dt.float32).reshape(F, n_words)
            pts = words[:, :4 * M].reshape(F, M, 4)
            xyz = pts[..., :3].astype(float)
            w = pts[..., 3].astype(float)
            ok = np.isfinite(w) & (np.abs(w) < 2.0**31)
            last = np.where(ok, w, -1.0).astype(np.int64)  # truncation, like astype(int32)
            analog_raw = words[:, 4 * M:].astype(float)
        else:
            words = np.frombuffer(chunk, dtype=dt.int16).reshape(F, n_words)
            pts = words[:, :4 * M].reshape(F, M, 4)
            xyz = pts[..., :3].astype(float) * scale_mag
            last = pts[..., 3].astype(np.int64)
            a = words[:, 4 * M:]
            if reader.analog_format_unsigned:
                a = a.view(dt.uint16)
            analog_raw = a.astype(float)
        invalid = (last < 0) | ~np.isfinite(xyz).all(axis=-1)
        residual = (last & 0xFF) * scale_mag
        camera = (last & 0x7F00) >> 8
    analog = analog_raw.reshape(F * apf, f["analog_used"]) if f["analog_used"] and apf else None
    return xyz, invalid, residual.astype(float), camera, analog


def _decode_pyc3d(reader, f: dict, source: Source):
    """Decoding through ``c3d.Reader.read_frames`` (slow; the reference the tests compare with)."""
    F, M, apf, A = f["n_frames"], f["n_points"], f["apf"], f["analog_used"]
    pts = np.zeros((F, M, 5))
    analog = np.zeros((F * apf, A)) if A and apf else None
    got = 0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            # read_frames always applies the analog OFFSET/SCALE/GEN_SCALE (its flag is ignored in 0.6.0)
            for i, (_, p, a) in enumerate(reader.read_frames(copy=True, check_nan=True)):
                pts[i] = p
                if analog is not None:
                    analog[i * apf:(i + 1) * apf] = np.asarray(a).T
                got = i + 1
        except Exception as exc:
            raise FormatError(source, "data section", f"py-c3d: {type(exc).__name__}: {exc}") from None
    if got != F:
        raise FormatError(source, "data section", f"py-c3d read {got} of {F} frames")
    invalid = pts[..., 3] < 0
    return pts[..., :3], invalid, pts[..., 3], pts[..., 4], analog


def _analog(reader, f: dict, raw: np.ndarray, source: Source, *, scaled: bool = False) -> dict:
    A = f["analog_used"]
    try:
        gen, scales, offsets = reader.get_analog_transform_parameters()
        rate = float(reader.analog_rate)
    except Exception as exc:
        raise FormatError(source, "parameters ANALOG:SCALE/OFFSET/GEN_SCALE/RATE",
                          f"unreadable ({type(exc).__name__}: {exc})") from None
    if scaled:
        values = raw
    else:
        with np.errstate(all="ignore"):
            values = (raw - np.asarray(offsets, dtype=float)) * (np.asarray(scales, dtype=float) * float(gen))
    p = reader.get("ANALOG:UNITS")
    units_text = tuple(_char_array(p, "ANALOG:UNITS", source)) if p is not None else ()
    return {"labels": tuple(_labels(reader, "ANALOG", A, source)), "rate": rate, "values": values,
            "units": units_text, "per_frame": f["apf"]}


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def write(trajectories: Trajectories, path: str | Path, **options) -> None:
    """Write ``trajectories`` as C3D (atomically); see :func:`to_bytes` for the options."""
    atomic_write_bytes(path, to_bytes(trajectories, source=path, **options))


def to_bytes(trajectories: Trajectories, *, units: str | float = "mm", up: str = "Z", analog: bool = True,
             source: Source = None) -> bytes:
    """The bytes of a C3D file (Intel, float storage) holding ``trajectories``.

    Parameters
    ----------
    units : ``POINT:UNITS`` of the output (default ``"mm"``)
    up : ``"Z"`` (default) or ``"Y"``
    analog : also write ``meta["analog"]`` when it has ``frames × samples-per-frame`` rows
    """
    import c3d as pyc3d

    unit_name, s = resolve_units(units)
    _, C = resolve_up(up)
    t = trajectories
    F, M = t.n_frames, t.n_markers
    if F == 0 or M == 0:
        raise FormatError(source, "data section", f"C3D needs at least one frame and one marker (got {F}, {M})")
    labels = list(t.source_names) if len(t.source_names) == M else list(t.names)
    labels = [lb.encode("ascii", "replace").decode("ascii") or " " for lb in labels]  # " " reads back as ""
    if M > 255 or max(len(lb) for lb in labels) > 255:
        raise FormatError(source, "parameter POINT:LABELS", "C3D stores at most 255 labels of up to 255 characters")
    meta = t.meta or {}
    raw = (np.asarray(t.positions, dtype=float) @ C) / s  # (F, M, 3) file axes and units
    invalid = np.isnan(raw).any(axis=-1)
    pts = np.zeros((F, M, 5), dtype=np.float32)
    pts[..., :3] = np.where(invalid[..., None], 0.0, raw)
    residual = np.asarray(meta.get("residuals", np.zeros(0)))
    point_scale = -1.0
    if residual.shape == (F, M) and meta.get("source_format") == "c3d":
        point_scale = -abs(float(meta.get("point_scale", 1.0))) or -1.0
        pts[..., 3] = np.where(np.isfinite(residual), residual, 0.0)
        cams = np.asarray(meta.get("cameras", np.zeros(0)))
        if cams.shape == (F, M):
            pts[..., 4] = cams
    pts[invalid, 3] = -1.0

    an = meta.get("analog") if analog else None
    apf, A, values = 0, 0, None
    if an is not None:
        values = np.asarray(an.get("values", np.zeros((0, 0))), dtype=float)
        rate32 = np.float32(t.rate)
        per_frame = int(an.get("per_frame", 0))
        if values.ndim == 2 and values.shape[1] > 0 and per_frame > 0 and values.shape[0] == F * per_frame:
            apf, A = per_frame, values.shape[1]
            if np.float32(rate32 * np.float32(apf)) / rate32 != apf or A > 255:
                apf, A, values = 0, 0, None
        else:
            values = None
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            w = pyc3d.Writer(point_rate=t.rate, analog_rate=t.rate * apf, point_scale=point_scale,
                             point_units=unit_name)
            w.set_point_labels(labels)
            if A:
                w.set_analog_labels([str(x)[:255].encode("ascii", "replace").decode("ascii") or " "
                                     for x in (list(an.get("labels", ())) + [""] * A)[:A]])
            w.set_start_frame(max(1, int(t.first_frame)))
            empty = np.zeros((0, 0))
            frames = []
            for i in range(F):
                a = values[i * apf:(i + 1) * apf].T if A else empty
                frames.append((pts[i], a))
            w.add_frames(frames)
            buf = io.BytesIO()
            w.write(buf)
        except Exception as exc:
            raise FormatError(source, "writing", f"py-c3d cannot write it ({type(exc).__name__}: {exc})") from None
    return buf.getvalue()
