"""TRC marker files (Motion Analysis / OpenSim): read into :class:`~mocap.markers.Trajectories`, write back.

Layout: line 1 ``PathFileType 4 (X/Y/Z) name``; lines 2–3 header names and values (``DataRate``,
``NumFrames``, ``NumMarkers``, ``Units`` are required); line 4 ``Frame# Time`` and the marker names;
line 5 ``X1 Y1 Z1 …``; then one row per frame: frame number, time, x y z per marker. Fields are
tab-separated (whitespace-separated files are read too). A blank field or the token ``NaN`` is a
missing coordinate, and a sample with any missing coordinate is missing as a whole.

Tolerated quirks of real files: header values padded with spaces (``"       151"``), a trailing tab
on every row, a marker-name row shifted by one column (``opensim_std_walking5_markers.trc``: names are
taken as the non-empty fields after ``Time``, in order), and a time column that does not follow the
DataRate (the same file was decimated without updating DataRate): the file's times are kept in
``meta["times"]`` and ``meta["uniform_times"]`` says whether they match ``DataRate``. The counts are
checked: ``NumMarkers`` must equal the names and ``NumFrames`` the data rows.

Units come from the ``Units`` header (``units=`` overrides it). The up axis is not in the file:
OpenSim's convention is Y up, so ``up="Y"`` is the default for reading and writing; give ``up="Z"``
for files exported from Z-up labs (``opensim_std_walking5_markers.trc`` and
``opensim_dataWithBlanksForMissingMarkers.trc`` are Z up, like the C3D they came from) or
``up="auto"`` to guess from the figure (:func:`mocap.io.axes.guess_up`; falls back to Y).
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError, FormatWarning, FrameWarning, SpecificationError
from mocap.frame_guess import guess_capture_frame
from mocap.io.axes import frame_notes, resolve_units, resolve_up
from mocap.io.textfile import Source, decode_text, parse_float, parse_int, read_source
from mocap.markers import Trajectories, unique_names

__all__ = ["REQUIRED_HEADER", "parse", "read", "to_text", "write"]

REQUIRED_HEADER = ("DataRate", "NumFrames", "NumMarkers", "Units")


def read(path: str | Path, **options) -> Trajectories:
    """Read a TRC file; see :func:`parse` for the options."""
    return parse(read_source(path), source=path, **options)


def _fields(line: str) -> list[str]:
    return line.split("\t") if "\t" in line else line.split()


def _header(lines: list[str], source: Source) -> tuple[dict[str, str], dict[str, str]]:
    """The header of lines 2–3 as ``{name: value}``, and ``{lower-case name: name}``."""
    if not lines[0].strip().lower().startswith("pathfiletype"):
        raise FormatError(source, "line 1", f"not a TRC file: expected 'PathFileType', found {lines[0][:40]!r}")
    if len(lines) < 5:
        raise FormatError(source, f"line {len(lines)}", "the file ends inside the 5 header lines")
    keys = [k.strip() for k in _fields(lines[1])]
    vals = [v.strip() for v in _fields(lines[2])]
    while keys and not keys[-1]:
        keys.pop()
    filled = [v for v in vals if v]
    if len(vals) != len(keys) and len(filled) == len(keys):
        # "100.0\t\t100.0\t\t153 ...": doubled tabs between the values of line 3, single ones in line 2
        vals = filled
    if len(vals) < len(keys):
        raise FormatError(source, "line 3", f"{len(vals)} header values for the {len(keys)} names of line 2")
    header = {k: v for k, v in zip(keys, vals) if k}
    lower = {k.lower(): k for k in header}
    missing = [k for k in REQUIRED_HEADER if k.lower() not in lower]
    if missing:
        raise FormatError(source, "line 2", f"header lacks {', '.join(missing)}; found {', '.join(header) or 'nothing'}")

    return header, lower


def parse(data: bytes, *, source: Source = None, up: str = "Y", units: str | float | None = None) -> Trajectories:
    """Parse TRC bytes into :class:`Trajectories` (metres, Z up).

    Parameters
    ----------
    up : ``"Y"`` (default, OpenSim), ``"Z"`` or ``"auto"``
    units : override the file's ``Units`` header (a name or metres per unit)
    """
    auto_up = str(up).strip().lower() == "auto"
    if not auto_up:
        resolve_up(up)
    text = decode_text(data, source)
    lines = text.splitlines()
    if not lines or not text.strip():
        raise FormatError(source, "line 1", "empty file")
    header, lower = _header(lines, source)

    def h(name: str) -> str:
        return header[lower[name.lower()]]

    rate = parse_float(h("DataRate"), source, "line 3", "DataRate")
    if rate <= 0:
        raise FormatError(source, "line 3", f"DataRate must be positive, found {h('DataRate')!r}")
    n_frames = parse_int(h("NumFrames"), source, "line 3", "NumFrames")
    n_markers = parse_int(h("NumMarkers"), source, "line 3", "NumMarkers", minimum=1)
    file_units = h("Units")
    try:
        unit_name, scale = resolve_units(file_units if units is None else units)
    except SpecificationError as exc:
        if units is not None:
            raise
        raise FormatError(source, "line 3", f"Units: {exc}") from None

    name_fields = _fields(lines[3])
    labels = [f.strip() for f in name_fields[2:] if f.strip()]
    rows = [i for i in range(5, len(lines)) if lines[i].strip()]
    notes: list[str] = []
    if len(labels) != n_markers:
        # the widest row up to its last non-blank field (rows may end in blank fields or a tab)
        width_used = max((max((k + 1 for k, x in enumerate(_row_fields(lines[i])) if x.strip()), default=0)
                          for i in rows), default=0)
        if width_used == 2 + 3 * len(labels):
            notes.append(f"line 3: NumMarkers says {n_markers} but the name row and the data rows hold "
                         f"{len(labels)} markers; read {len(labels)}")
            n_markers = len(labels)
        else:
            raise FormatError(source, "line 4", f"NumMarkers is {n_markers} but the name row has {len(labels)} names")

    width = 2 + 3 * n_markers
    if len(rows) != n_frames:
        # OpenSim goes by the rows too; hand-edited headers keep the NumFrames of the original trial
        notes.append(f"line 3: NumFrames says {n_frames} but the file holds {len(rows)} data rows; read {len(rows)}")
        n_frames = len(rows)
    tokens: list[str] = []
    frame_tok: list[str] = []
    time_tok: list[str] = []
    for i in rows:
        f = _row_fields(lines[i])
        if len(f) < width:
            raise FormatError(source, f"line {i + 1}", f"expected {width} fields (Frame#, Time and 3 per marker), "
                                                       f"found {len(f)}")
        if any(x.strip() for x in f[width:]):
            raise FormatError(source, f"line {i + 1}", f"more than {width} fields (NumMarkers is {n_markers})")
        frame_tok.append(f[0])
        time_tok.append(f[1])
        tokens.extend(f[2:width])
    values = _numbers(tokens, rows, labels, source).reshape(n_frames, n_markers, 3)
    inf = np.isinf(values)
    if inf.any():
        r, m, c = np.argwhere(inf)[0]
        raise FormatError(source, f"line {rows[r] + 1}", f"marker {labels[m]!r} {'XYZ'[c]} is infinite")
    frames = np.array([parse_float(t, source, f"line {i + 1}", "Frame#") for t, i in zip(frame_tok, rows)])
    times = np.array([parse_float(t, source, f"line {i + 1}", "Time") for t, i in zip(time_tok, rows)])

    name = Path(source).name if source is not None else "<data>"
    guess = guess_capture_frame(values, labels, declared_metres_per_unit=scale if units is None else None)
    guessed = guess.up if guess.up_confidence >= 0.5 else None
    if auto_up:
        up = guessed or "Y"
    up_letter, C = resolve_up(up)
    for n in frame_notes(guess, up=up_letter, metres_per_unit=scale, guessed=auto_up):
        warnings.warn(FrameWarning(f"{name}: {n}"), stacklevel=2)
    positions = (values * scale) @ C.T
    steps = np.diff(times)
    rate, note = _rate_from_times(rate, steps, rows)
    if note:
        notes.append(note)
    uniform = bool(np.all(np.abs(steps - 1.0 / rate) <= 0.5 / rate)) if steps.size else True
    for n in notes:
        warnings.warn(FormatWarning(f"{name}, {n}"), stacklevel=2)
    first = int(frames[0]) if n_frames and float(frames[0]).is_integer() and abs(frames[0]) < 2**31 else 1
    meta = {
        "source_format": "trc",
        "header": dict(header),
        "path_file_type": lines[0].strip(),
        "times": times,
        "frame_numbers": frames,
        "uniform_times": uniform,
        "up_guess": guessed,
        "frame_guess": guess.to_dict(),
        "file_units": file_units,
        "warnings": notes,
    }
    return Trajectories(unique_names(labels), positions, rate, source_units=unit_name, source_up=up_letter,
                        source_names=tuple(labels), first_frame=first, meta=meta)


def _row_fields(line: str) -> list[str]:
    f = _fields(line)
    if f and f[-1].isspace():  # "\t \n" ends rows of some writers: a blank last field
        f[-1] = ""
    return f


def _rate_from_times(rate: float, steps: np.ndarray, rows: list[int]) -> tuple[float, str | None]:
    """The frame rate the time column shows, when it disagrees with DataRate by more than 5 %.

    A file decimated (or resampled) without updating its header keeps the old DataRate; its
    times are the truth about when each row was sampled, so a motion fitted to it plays at the
    right speed. A time column that is not increasing at a steady step decides nothing.
    """
    finite = steps[np.isfinite(steps)]
    if finite.size < 2 or np.any(finite <= 0):
        return rate, None
    step = float(np.median(finite))
    steady = float(np.mean(np.abs(finite - step) <= 0.05 * step))
    if abs(step * rate - 1.0) <= 0.05 or steady < 0.9:
        return rate, None
    if abs(step * rate / 1000.0 - 1.0) <= 0.05:  # times in milliseconds agree with DataRate: not a rate problem
        return rate, (f"line {rows[0] + 1}: the Time column steps by {step:g} at DataRate {rate:g} Hz: it looks "
                      "like milliseconds; DataRate is kept")
    new = float(f"{1.0 / step:.9g}")  # 1 / 0.04 is 24.99999999999998
    return new, (f"line {rows[0] + 1}: DataRate says {rate:g} Hz but the Time column steps by {step:g} s "
                 f"({new:g} Hz) in {steady:.0%} of its rows; the rate is taken from the Time column: {new:g} Hz")


def _numbers(tokens: list[str], rows: list[int], labels: list[str], source: Source) -> np.ndarray:
    """Floats of the coordinate fields, blank ones NaN; the error names the line and the marker."""
    try:
        return np.array([t or "nan" for t in tokens], dtype=float)
    except (ValueError, OverflowError):
        pass
    try:  # fields padded with spaces
        return np.array([t.strip() or "nan" for t in tokens], dtype=float)
    except (ValueError, OverflowError):
        pass
    per_row = 3 * len(labels)
    for r, i in enumerate(rows):
        chunk = [t.strip() or "nan" for t in tokens[r * per_row:(r + 1) * per_row]]
        try:
            np.array(chunk, dtype=float)
        except (ValueError, OverflowError):
            for c, t in enumerate(chunk):
                parse_float(t, source, f"line {i + 1}", f"marker {labels[c // 3]!r} {'XYZ'[c % 3]}", finite=False)
    raise FormatError(source, f"line {rows[0] + 1}", "cannot read the coordinates")


def write(trajectories: Trajectories, path: str | Path, **options) -> None:
    """Write ``trajectories`` as TRC (atomically); see :func:`to_text` for the options."""
    path = Path(path)
    options.setdefault("name", path.name)
    atomic_write_bytes(path, to_text(trajectories, **options).encode("utf-8"))


def to_text(trajectories: Trajectories, *, units: str | float = "mm", up: str = "Y", precision: int = 6,
            missing: str = "NaN", name: str = "markers.trc") -> str:
    """The TRC text of ``trajectories``.

    Parameters
    ----------
    units : output unit, default ``"mm"`` (OpenSim's)
    up : ``"Y"`` (default, OpenSim) or ``"Z"``; a Z-up point (x, y, z) is written (x, z, −y) for Y up
    precision : decimals of the coordinates (and of the time column)
    missing : token for a missing coordinate, ``"NaN"`` (default) or ``""`` (blank fields)
    name : file name written on line 1

    The time column is the source's (``meta["times"]``) when it has one time per frame, else
    ``i / rate``; frame numbers likewise (``meta["frame_numbers"]``, else from ``first_frame``).
    """
    if missing not in ("NaN", "nan", ""):
        raise SpecificationError(f"missing must be 'NaN' or '' (blank), got {missing!r}")
    unit_name, s = resolve_units(units)
    _, C = resolve_up(up)
    t = trajectories
    F, M = t.n_frames, t.n_markers
    if M == 0:
        raise SpecificationError("a TRC file needs at least one marker")
    meta = t.meta or {}
    times = np.asarray(meta.get("times", ()), dtype=float).reshape(-1)
    if times.shape != (F,) or not np.all(np.isfinite(times)):
        times = np.arange(F) / t.rate
    frames = np.asarray(meta.get("frame_numbers", ()), dtype=float).reshape(-1)
    if frames.shape != (F,) or not np.all(np.isfinite(frames)):
        frames = t.first_frame + np.arange(F, dtype=float)
    header = meta.get("header", {}) if meta.get("source_format") == "trc" else {}
    rate_text = f"{t.rate:.10g}"
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        "\t".join([rate_text, rate_text, str(F), str(M), unit_name,
                   str(header.get("OrigDataRate", rate_text)).strip(),
                   str(header.get("OrigDataStartFrame", t.first_frame)).strip(),
                   str(header.get("OrigNumFrames", F)).strip()]),
        "\t".join(["Frame#", "Time"] + [x for nm in t.names for x in (nm, "", "")]),
        "\t".join(["", ""] + [f"{a}{k + 1}" for k in range(M) for a in "XYZ"]),
        "",
    ]
    raw = (np.asarray(t.positions, dtype=float) @ C) / s  # (F, M, 3) file axes and units
    table = np.concatenate([frames[:, None], times[:, None], raw.reshape(F, 3 * M)], axis=1)
    buf = io.StringIO()
    p = int(precision)
    if F:
        np.savetxt(buf, np.round(table, p) + 0.0, fmt=["%d", f"%.{p}f"] + [f"%.{p}f"] * (3 * M), delimiter="\t")
    body = buf.getvalue().replace("nan", missing)
    return "\n".join(head) + "\n" + body
