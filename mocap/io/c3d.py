"""C3D marker files: read into :class:`~mocap.markers.Trajectories` (analog data in ``meta``, a model's
outputs apart), write back.

Reading
-------
The header and the parameter section are parsed here (:mod:`mocap.io.c3d_params`), tolerating
what real exporters write and py-c3d or ezc3d accept: parameter records past the declared section
size, a section that claims 0 blocks, a parameter defined twice, unusual dimensions. Which counts
of points, analog values and frames the data section really holds is decided from the bytes
(:mod:`mocap.io.c3d_layout`): when the header and the parameters disagree but the data are
unambiguous, the data win and a :class:`~mocap.errors.FormatWarning` names every stated value and
the one used (also kept in ``meta["warnings"]``). Nothing is allocated before the counts are
checked against the file size (a header that declares a million frames in a 150 kB file is a
:class:`~mocap.errors.FormatError`, not a 1 GB array). The data section is decoded in one
vectorised pass with the arithmetic of py-c3d's ``Reader.read_frames`` (Intel, DEC with py-c3d's
F-float converter, MIPS; INT16 or float); ``engine="py-c3d"`` runs py-c3d itself, as a reference
for the tests, on the files py-c3d accepts.

Model outputs
-------------
POINTs that a model wrote (Plug-in Gait / CGM angles, forces, moments, powers, segment axes; see
:mod:`mocap.io.c3d_points`) are not markers: they go to ``Trajectories.model_outputs``
(:class:`~mocap.model_outputs.ModelOutputs`; angles etc. as stored, axes converted like markers)
unless ``model_outputs=False``. Model-computed joint centres (``LHJC``) stay markers and are listed
in ``meta["virtual_points"]`` (``virtual_as_markers=False`` moves them to the outputs).

Conventions
-----------
A sample whose residual word is negative is missing (NaN), as are non-finite coordinates. Exact
(0, 0, 0) samples with a valid residual are kept (Vicon writes gaps that way; ``zero_is_missing=True``
turns them into NaN, and :mod:`mocap.sample_validity` finds them and frozen or far samples).
Coordinates are in ``POINT:UNITS`` (``units=`` overrides it; INT16 data are multiplied by
``POINT:SCALE``), converted to metres; C3D labs are usually Z up, so ``up="Z"`` is the default
(``"Y"`` for Y-up labs, ``"auto"`` to guess). Labels are the first ``POINT:USED`` entries of
``POINT:LABELS`` (then ``LABELS2`` …), trimmed and made unique with
:func:`~mocap.markers.unique_names`.

``meta`` holds: ``processor`` (``"Intel"``, ``"DEC"``, ``"MIPS"``), ``storage`` (``"int16"`` or
``"float"``), ``header`` (raw header fields), ``point_scale``, ``residuals`` ``(F, M)`` (file units,
NaN where missing), ``cameras`` ``(F, M)`` uint8, ``analog`` (``labels``, ``rate``, ``values (S, A)``
scaled as ``(raw − OFFSET) · SCALE · GEN_SCALE``, ``units``) unless ``analog=False``, ``groups``,
``warnings``, ``layout`` (points, frames, analog words used) and ``virtual_points``.

Writing uses ``c3d.Writer``: Intel, float storage, ``POINT:UNITS`` ``units`` (default mm), the source
labels (duplicates allowed in C3D), the residuals and camera masks when ``meta`` has them for the same
shape, and the analog channels when they fit the frame count. C3D → C3D therefore preserves
coordinates to float32 precision. Model outputs are written after the markers with the POINT
groups that list them (``model_outputs=False`` writes markers only).
"""

from __future__ import annotations

import io
import math
import warnings
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError, FormatWarning, FrameWarning, SpecificationError
from mocap.frame_guess import guess_capture_frame
from mocap.io.axes import frame_notes, resolve_units, resolve_up
from mocap.io.c3d_layout import Layout, solve_layout
from mocap.io.c3d_params import (
    BLOCK,
    PROCESSORS,
    ParameterSection,
    parse_header,
    parse_parameters,
)
from mocap.io.c3d_points import classify_points, output_units, virtual_points
from mocap.io.textfile import Source, read_source
from mocap.markers import Trajectories, unique_names
from mocap.model_outputs import POSITION_KINDS, ModelOutputs

__all__ = ["ENGINES", "parse", "read", "to_bytes", "write"]

ENGINES = ("numpy", "py-c3d")


def read(path: str | Path, **options) -> Trajectories:
    """Read a C3D file; see :func:`parse` for the options."""
    return parse(read_source(path), source=path, **options)


def _labels(ps: ParameterSection, group: str, count: int) -> list[str]:
    """The first ``count`` labels of ``GROUP:LABELS``, ``LABELS2`` …, padded with "" if fewer."""
    out: list[str] = []
    k = 1
    while len(out) < count:
        key = f"{group}:LABELS" + ("" if k == 1 else str(k))
        if ps.get(key) is None:
            break
        out.extend(ps.strings(key) or [])
        k += 1
    return (out + [""] * count)[:count]


def _checked_strings(ps: ParameterSection, key: str, source: Source) -> list[str] | None:
    try:
        return ps.strings(key)
    except FormatError as exc:
        raise FormatError(source, exc.place, exc.problem) from None


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def parse(data: bytes, *, source: Source = None, up: str = "Z", units: str | float | None = None,
          analog: bool = True, zero_is_missing: bool = False, engine: str = "numpy",
          model_outputs: bool = True, virtual_as_markers: bool = True) -> Trajectories:
    """Parse C3D bytes into :class:`Trajectories` (metres, Z up); see the module docstring.

    Parameters
    ----------
    up : ``"Z"`` (default), ``"Y"`` or ``"auto"``
    units : override ``POINT:UNITS``
    analog : keep the analog channels in ``meta["analog"]``
    zero_is_missing : treat exact (0, 0, 0) marker samples as missing
    engine : ``"numpy"`` (vectorised, default) or ``"py-c3d"`` (``Reader.read_frames``, a reference)
    model_outputs : keep a model's outputs apart in ``model_outputs`` (default); ``False`` keeps every
        POINT as a marker, as the file lists them
    virtual_as_markers : keep model-computed joint centres (``LHJC``) as markers (default: a marker set
        may use them); ``False`` moves them to ``model_outputs`` with kind ``"virtual"``
    """
    if engine not in ENGINES:
        raise SpecificationError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    auto_up = str(up).strip().lower() == "auto"
    if not auto_up:
        resolve_up(up)
    ps = parse_parameters(data, source)
    header = parse_header(data, ps.processor)
    layout = solve_layout(data, header, ps, source)
    fields = _fields(ps, header, layout, source)
    notes = list(ps.warnings) + list(layout.notes) + fields["notes"]
    if engine == "numpy":
        xyz, invalid, residual, camera, analog_raw = _decode(data, ps.processor, layout, fields)
    else:
        xyz, invalid, residual, camera, analog_raw = _decode_pyc3d(data, layout, source)
    analog_meta = (_analog(ps, layout, fields, analog_raw, scaled=engine == "py-c3d")
                   if analog and analog_raw is not None else None)

    xyz = np.where(invalid[..., None], np.nan, xyz)
    residual = np.where(invalid, np.nan, residual)
    camera = np.where(invalid, 0, camera)  # the camera byte of a missing sample means nothing

    if units is None:
        unit_name, scale = _file_units(fields["units"] or "mm", notes, source)
    else:
        unit_name, scale = resolve_units(units)

    labels = fields["labels"]
    kinds: list[str | None] = classify_points(labels, ps) if model_outputs else [None] * len(labels)
    if model_outputs and not virtual_as_markers:
        virtual = set(virtual_points(labels))
        kinds = ["virtual" if k is None and lb in virtual else k for k, lb in zip(kinds, labels)]
    mk = [i for i, k in enumerate(kinds) if k is None]
    mo = [i for i, k in enumerate(kinds) if k is not None]
    if zero_is_missing:
        zero = np.all(xyz == 0.0, axis=-1)
        zero[:, mo] = False
        xyz = np.where(zero[..., None], np.nan, xyz)
        residual = np.where(zero, np.nan, residual)
    guess = guess_capture_frame(xyz[:, mk], [labels[i] for i in mk],
                                declared_metres_per_unit=scale if units is None and fields["units"] else None)
    guessed = guess.up if guess.up_confidence >= 0.5 else None
    if auto_up:
        up = guessed or "Z"
    up_letter, C = resolve_up(up)
    name = Path(source).name if source is not None else "<data>"
    for n in frame_notes(guess, up=up_letter, metres_per_unit=scale,
                         guessed=auto_up or (units is None and not fields["units"])):
        warnings.warn(FrameWarning(f"{name}: {n}"), stacklevel=2)
    outputs = None
    if mo:
        raw = xyz[:, mo]
        is_pos = np.array([kinds[i] in POSITION_KINDS for i in mo])
        values = np.where(is_pos[None, :, None], (raw * scale) @ C.T, raw)
        outputs = ModelOutputs(unique_names([labels[i] for i in mo]), tuple(str(kinds[i]) for i in mo), values,
                               output_units(ps))
    for n in notes:
        warnings.warn(FormatWarning(f"{name}: {n}"), stacklevel=2)
    n_blocks = data[(header.parameter_block - 1) * BLOCK + 2]
    meta: dict = {
        "source_format": "c3d",
        "processor": PROCESSORS[ps.processor],
        "storage": "float" if layout.word == 4 else "int16",
        "header": {"parameter_blocks": int(n_blocks), **header.as_dict()},
        "point_scale": fields["point_scale"],
        "residuals": _float32_clipped(residual[:, mk]),
        "cameras": camera[:, mk].astype(np.uint8),
        "groups": list(ps.groups),
        "warnings": notes,
        "up_guess": guessed,
        "frame_guess": guess.to_dict(),
        "file_units": fields["units"],
        "units_assumed": fields["units"] is None and units is None,
        "layout": {"points": layout.n_points, "frames": layout.n_frames, "analog_words": layout.analog_words},
        "virtual_points": virtual_points([labels[i] for i in mk]),
    }
    if analog_meta is not None:
        meta["analog"] = analog_meta
    marker_labels = [labels[i] for i in mk]
    return Trajectories(unique_names(marker_labels), (xyz[:, mk] * scale) @ C.T, fields["rate"],
                        source_units=unit_name, source_up=up_letter, source_names=tuple(marker_labels),
                        first_frame=layout.first_frame, meta=meta, model_outputs=outputs)


_UNIT_WORDS = ("meters", "metres", "millimeters", "millimetres", "centimeters", "centimetres")


def _float32_clipped(a: np.ndarray) -> np.ndarray:
    """float32 copy; values beyond float32's range (a corrupt POINT:SCALE) become ±inf without a warning."""
    with np.errstate(over="ignore", invalid="ignore"):
        return a.astype(np.float32)


def _file_units(text: str, notes: list[str], source: Source) -> tuple[str, float]:
    """``POINT:UNITS`` resolved; a name cut short by its dimensions (``"mete"``) is taken if only one unit fits."""
    try:
        return resolve_units(text)
    except SpecificationError as exc:
        fits = {resolve_units(w.replace("millimetres", "millimeters").replace("centimetres", "centimeters")
                              .replace("metres", "meters"))
                for w in _UNIT_WORDS if len(text) >= 3 and w.startswith(text.lower())}
        if len(fits) != 1:
            raise FormatError(source, "parameter POINT:UNITS", str(exc)) from None
        unit = fits.pop()
        notes.append(f"POINT:UNITS is {text!r}, a unit name cut short; read as {unit[0]}")
        return unit


def _fields(ps: ParameterSection, header, layout: Layout, source: Source) -> dict:
    """Scale, rate, units and labels, each from its parameter or, failing that, the header (with a note)."""
    notes: list[str] = []
    scale = ps.scalar("POINT:SCALE")
    if scale is None or not math.isfinite(scale) or scale == 0.0:
        if math.isfinite(header.scale) and header.scale != 0.0:
            if ps.get("POINT:SCALE") is not None:
                notes.append(f"POINT:SCALE is {scale!r}; the header's scale {header.scale:g} is used")
            scale = header.scale
        else:
            raise FormatError(source, "parameter POINT:SCALE", f"scale {scale!r} (must be finite and non-zero)")
    rate = ps.scalar("POINT:RATE")
    if rate is None or not (math.isfinite(rate) and rate > 0):
        if math.isfinite(header.frame_rate) and header.frame_rate > 0:
            if ps.get("POINT:RATE") is not None:
                notes.append(f"POINT:RATE is {rate!r}; the header's frame rate {header.frame_rate:g} Hz is used")
            rate = header.frame_rate
        else:
            raise FormatError(source, "parameter POINT:RATE", f"rate {rate!r} (must be positive)")
    for key in ("POINT:UNITS", "POINT:LABELS", "ANALOG:LABELS", "ANALOG:UNITS"):
        _checked_strings(ps, key, source)  # a non-character label array is refused here, naming it
    units = ps.text("POINT:UNITS") if ps.get("POINT:UNITS") is not None else None
    a_rate = ps.scalar("ANALOG:RATE")
    apf_rate = rate * layout.analog_per_frame
    if a_rate is None:  # no ANALOG:RATE: the layout says it
        a_rate = apf_rate
    elif layout.analog_used and layout.analog_per_frame and (
            not math.isfinite(a_rate) or abs(a_rate - apf_rate) > 1e-3 * apf_rate):
        notes.append(f"ANALOG:RATE says {a_rate!r} Hz but the data hold {layout.analog_per_frame} analog samples "
                     f"per frame at {rate:g} Hz; the analog rate is taken as {apf_rate:g} Hz")
        a_rate = apf_rate
    fmt = ps.text("ANALOG:FORMAT") if ps.get("ANALOG:FORMAT") is not None else None
    return {"point_scale": float(scale), "rate": float(rate), "units": units or None,
            "labels": _labels(ps, "POINT", layout.n_points), "notes": notes,
            "analog_rate": float(a_rate) if a_rate is not None else 0.0,
            "analog_unsigned": (fmt or "").strip().upper() == "UNSIGNED"}


def _decode(data: bytes, proc: int, layout: Layout, f: dict):
    """Vectorised decoding of the data section (the arithmetic of ``Reader.read_frames``)."""
    from c3d.c3d import DEC_to_IEEE_BYTES

    F, M = layout.n_frames, layout.n_points
    n_words = 4 * M + layout.analog_words
    chunk = data[layout.start:layout.start + F * layout.frame_bytes]
    scale_mag = abs(f["point_scale"])
    e = ">" if proc == 86 else "<"
    with np.errstate(all="ignore"):
        if layout.word == 4:
            if proc == 85:
                words = np.asarray(DEC_to_IEEE_BYTES(chunk), dtype=np.float32).reshape(F, n_words)
            else:
                words = np.frombuffer(chunk, dtype=e + "f4").reshape(F, n_words)
            pts = words[:, :4 * M].reshape(F, M, 4)
            xyz = pts[..., :3].astype(float)
            w = pts[..., 3].astype(float)
            ok = np.isfinite(w) & (np.abs(w) < 2.0**31)
            last = np.where(ok, w, -1.0).astype(np.int64)  # truncation, like astype(int32)
            analog_raw = words[:, 4 * M:].astype(float)
        else:
            words = np.frombuffer(chunk, dtype=e + "i2").reshape(F, n_words)
            pts = words[:, :4 * M].reshape(F, M, 4)
            xyz = pts[..., :3].astype(float) * scale_mag
            last = pts[..., 3].astype(np.int64)
            a = words[:, 4 * M:]
            if f.get("analog_unsigned"):
                a = a.view(e + "u2")
            analog_raw = a.astype(float)
        invalid = (last < 0) | ~np.isfinite(xyz).all(axis=-1)
        residual = (last & 0xFF) * scale_mag
        camera = (last & 0x7F00) >> 8
    A, apf = layout.analog_used, layout.analog_per_frame
    analog = analog_raw.reshape(F * apf, A) if A and apf and layout.analog_decodable else None
    return xyz, invalid, residual.astype(float), camera, analog


def _decode_pyc3d(data: bytes, layout: Layout, source: Source):
    """Decoding through ``c3d.Reader.read_frames`` (slow; the reference the tests compare with)."""
    import c3d as pyc3d

    F, M, apf, A = layout.n_frames, layout.n_points, layout.analog_per_frame, layout.analog_used
    pts = np.zeros((F, M, 5))
    analog = np.zeros((F * apf, A)) if A and apf and layout.analog_decodable else None
    got = 0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            reader = pyc3d.Reader(io.BytesIO(data))
            # read_frames always applies the analog OFFSET/SCALE/GEN_SCALE (its flag is ignored in 0.6.0)
            for i, (_, p, a) in enumerate(reader.read_frames(copy=True, check_nan=True)):
                if i >= F:
                    break
                pts[i] = p
                if analog is not None:
                    analog[i * apf:(i + 1) * apf] = np.asarray(a).T
                got = i + 1
        except Exception as exc:  # noqa: BLE001 - py-c3d raises anything on a damaged file; it is the file's fault
            raise FormatError(source, "data section", f"py-c3d: {type(exc).__name__}: {exc}") from None
    if got != F:
        raise FormatError(source, "data section", f"py-c3d read {got} of {F} frames")
    invalid = pts[..., 3] < 0
    return pts[..., :3], invalid, pts[..., 3], pts[..., 4], analog


def _analog(ps: ParameterSection, layout: Layout, f: dict, raw: np.ndarray, *, scaled: bool = False) -> dict:
    """Analog channels scaled as ``(raw − OFFSET) · SCALE · GEN_SCALE`` (missing entries: 0 and 1)."""
    A = layout.analog_used
    offsets = np.zeros(A)
    o = ps.ints("ANALOG:OFFSET", unsigned=f.get("analog_unsigned", False))
    if o is not None:
        offsets[:min(A, o.size)] = o[:A]
    scales = np.ones(A)
    s = ps.floats("ANALOG:SCALE")
    if s is not None:
        scales[:min(A, s.size)] = s[:A]
    gen = ps.scalar("ANALOG:GEN_SCALE")
    gen = 1.0 if gen is None else gen
    if scaled:
        values = raw
    else:
        with np.errstate(all="ignore"):
            values = (raw - offsets) * (scales * float(gen))
    units_text = tuple(ps.strings("ANALOG:UNITS") or ()) if ps.get("ANALOG:UNITS") is not None else ()
    return {"labels": tuple(_labels(ps, "ANALOG", A)), "rate": f["analog_rate"], "values": values,
            "units": units_text, "per_frame": layout.analog_per_frame}


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def write(trajectories: Trajectories, path: str | Path, **options) -> None:
    """Write ``trajectories`` as C3D (atomically); see :func:`to_bytes` for the options."""
    atomic_write_bytes(path, to_bytes(trajectories, source=path, **options))


def to_bytes(trajectories: Trajectories, *, units: str | float = "mm", up: str = "Z", analog: bool = True,
             model_outputs: bool = True, source: Source = None) -> bytes:
    """The bytes of a C3D file (Intel, float storage) holding ``trajectories``.

    Parameters
    ----------
    units : ``POINT:UNITS`` of the output (default ``"mm"``)
    up : ``"Z"`` (default) or ``"Y"``
    analog : also write ``meta["analog"]`` when it has ``frames × samples-per-frame`` rows
    model_outputs : also write ``trajectories.model_outputs`` as POINTs after the markers, listed in
        ``POINT:ANGLES`` … and ``POINT:TYPE_GROUPS`` as Vicon does, so that they read back apart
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
    out_groups: dict[str, list[str]] = {}
    mo = t.model_outputs if model_outputs else None
    if mo is not None and mo.names:
        pts, labels, out_groups = _with_outputs(pts, labels, mo, C, s)
        if len(labels) > 255:
            raise FormatError(source, "parameter POINT:LABELS",
                              f"C3D stores at most 255 points; {M} markers and {len(mo.names)} model outputs are more")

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
            _write_output_groups(w, out_groups, mo.units if mo is not None else {})
            if A:
                assert an is not None and values is not None  # A > 0 only with analog values
                w.set_analog_labels([str(x)[:255].encode("ascii", "replace").decode("ascii") or " "
                                     for x in (list(an.get("labels", ())) + [""] * A)[:A]])
            w.set_start_frame(max(1, int(t.first_frame)))
            empty = np.zeros((0, 0))
            frames = []
            for i in range(F):
                a = values[i * apf:(i + 1) * apf].T if A and values is not None else empty
                frames.append((pts[i], a))
            w.add_frames(frames)
            buf = io.BytesIO()
            w.write(buf)
        except Exception as exc:  # noqa: BLE001 - py-c3d's writer refuses what C3D cannot hold in any way it likes
            raise FormatError(source, "writing", f"py-c3d cannot write it ({type(exc).__name__}: {exc})") from None
    return buf.getvalue()


_GROUP_OF_KIND = {"angle": ("ANGLES", "ANGLE"), "force": ("FORCES", "FORCE"), "moment": ("MOMENTS", "MOMENT"),
                  "power": ("POWERS", "POWER"), "scalar": ("SCALARS", "SCALAR"),
                  "reaction": ("REACTIONS", "REACTION"), "other": ("OTHERS", "OTHER")}


def _with_outputs(pts: np.ndarray, labels: list[str], mo: ModelOutputs, C: np.ndarray,
                  s: float) -> tuple[np.ndarray, list[str], dict[str, list[str]]]:
    """Marker points ``(F, M, 5)`` followed by the model outputs (position kinds back in file units and axes)."""
    is_pos = np.array([k in POSITION_KINDS for k in mo.kinds])
    with np.errstate(all="ignore"):
        vals = np.where(is_pos[None, :, None], (mo.values @ C) / s, mo.values)  # (F, K, 3)
    inv = np.asarray(np.isnan(vals).any(axis=-1), dtype=bool)  # (F, K)
    extra = np.zeros(vals.shape[:2] + (5,), dtype=np.float32)
    extra[..., :3] = np.where(inv[..., None], 0.0, vals)
    extra[inv, 3] = -1.0
    names = [n.encode("ascii", "replace").decode("ascii") or " " for n in mo.names]
    groups: dict[str, list[str]] = {}
    for n, k in zip(names, mo.kinds):
        if k in _GROUP_OF_KIND:
            groups.setdefault(k, []).append(n)
    return np.concatenate([pts, extra], axis=1), labels + names, groups


def _write_output_groups(w, groups: dict[str, list[str]], units: dict) -> None:
    """``POINT:TYPE_GROUPS``, one label list per kind and the kinds' units, as Nexus writes them."""
    import c3d as pyc3d

    if not groups:
        return
    g = w.point_group
    pairs = [name for k in groups for name in _GROUP_OF_KIND[k]]
    text, width = pyc3d.Writer.pack_labels(pairs)
    g.add_str("TYPE_GROUPS", "model output groups (plural, singular)", text, width, len(pairs))
    for kind, names in groups.items():
        text, width = pyc3d.Writer.pack_labels(names)
        g.add_str(_GROUP_OF_KIND[kind][0], f"{kind} outputs", text, width, len(names))
    for kind, unit in units.items():
        if kind in _GROUP_OF_KIND and unit:
            g.add_str(f"{_GROUP_OF_KIND[kind][1]}_UNITS", f"{kind} units", str(unit), len(str(unit)))
