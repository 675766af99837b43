"""OpenSim motion files (``.mot``, also ``.sto``): a table of generalized coordinates over time.

Layout: a header of free text and ``key=value`` lines (``version=1``, ``nRows=73``, ``nColumns=24``,
``inDegrees=yes``) closed by ``endheader``, then a row of column names starting with ``time``, then
one row of numbers per time. The result is a :class:`CoordinateTable`: values in radians for
rotational coordinates and metres for translational ones.

Which columns are angles is not in the file (OpenSim knows it from the model). A column is taken as
a translation when its name ends in ``_tx``, ``_ty`` or ``_tz`` (OpenSim's naming, ``pelvis_tx``);
pass ``translations=`` to say otherwise. With ``inDegrees=yes`` the other columns are converted from
degrees; with ``inDegrees=no`` (or no such line) they are already radians.
"""

from __future__ import annotations

import io
import math
import re
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.arrays import frozen_array
from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError, SpecificationError
from mocap.io.textfile import Source, decode_text, parse_float, parse_int, read_source

__all__ = ["MAX_ABS_VALUE", "CoordinateTable", "is_translation_name", "parse", "read", "to_text", "write"]

#: Largest magnitude of a time (s) or value (rad, m, or the file's unit) read: larger is corruption.
MAX_ABS_VALUE = 1e9
_TRANSLATION = re.compile(r".*_t[xyz]$", re.IGNORECASE)


def is_translation_name(name: str) -> bool:
    """OpenSim's naming: ``pelvis_tx`` is a translation, ``hip_flexion_r`` an angle."""
    return bool(_TRANSLATION.fullmatch(name))


@dataclass(frozen=True, eq=False)
class CoordinateTable:
    """Generalized coordinates over time, as in an OpenSim ``.mot``.

    Attributes
    ----------
    names : tuple of str, length C, the coordinate columns (``time`` excluded)
    values : ndarray (F, C); radians for angles, metres for translations
    times : ndarray (F,), seconds
    rate : float, frames per second (from the time column; NaN with fewer than 2 rows)
    is_translation : ndarray (C,) bool
    name : str, the header's first line (``"Coordinates"``)
    in_degrees : bool, whether the source stored angles in degrees
    meta : dict, the header's ``key=value`` pairs and free text
    """

    names: tuple[str, ...]
    values: np.ndarray
    times: np.ndarray
    rate: float
    is_translation: np.ndarray
    name: str = "Coordinates"
    in_degrees: bool = True
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        if len(set(names)) != len(names):
            raise SpecificationError("coordinate names must be unique")
        values = np.asarray(self.values, dtype=float)
        if values.ndim != 2 or values.shape[1] != len(names):
            raise SpecificationError(f"values must have shape (F, {len(names)}), got {values.shape}")
        times = np.asarray(self.times, dtype=float).reshape(-1)
        if times.shape != (values.shape[0],):
            raise SpecificationError(f"times must have shape ({values.shape[0]},), got {times.shape}")
        trans = np.asarray(self.is_translation, dtype=bool).reshape(-1)
        if trans.shape != (len(names),):
            raise SpecificationError(f"is_translation must have shape ({len(names)},), got {trans.shape}")
        rate = float(self.rate)
        if not (math.isnan(rate) or (math.isfinite(rate) and rate > 0)):
            raise SpecificationError(f"rate must be positive (or NaN for a single row), got {self.rate}")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "values", frozen_array(values))
        object.__setattr__(self, "times", frozen_array(times))
        object.__setattr__(self, "is_translation", frozen_array(trans, bool))
        object.__setattr__(self, "rate", rate)

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    def column(self, name: str) -> np.ndarray:
        """One coordinate over time, ``(F,)``; the error lists the names."""
        if name not in self.names:
            raise SpecificationError(f"no coordinate {name!r}; coordinates: {', '.join(self.names)}")
        return self.values[:, self.names.index(name)]


def read(path: str | Path, **options) -> CoordinateTable:
    """Read a ``.mot``/``.sto`` file; see :func:`parse` for the options."""
    return parse(read_source(path), source=path, **options)


def parse(data: bytes, *, source: Source = None, translations: Iterable[str] | None = None) -> CoordinateTable:
    """Parse an OpenSim motion file (see the module docstring).

    translations : names of the translational columns (default: names ending in ``_tx/_ty/_tz``)
    """
    text = decode_text(data, source)
    lines = text.splitlines()
    if not text.strip():
        raise FormatError(source, "line 1", "empty file")
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise FormatError(source, f"line {len(lines)}", "no 'endheader' line")
    keys: dict[str, str] = {}
    key_line: dict[str, str] = {}  # key -> "line N", for messages
    free: list[str] = []
    for n, ln in enumerate(lines[:end]):
        if "=" in ln:
            key, _, v = ln.partition("=")
            keys[key.strip()] = v.strip()
            key_line[key.strip()] = f"line {n + 1}"
        elif ln.strip():
            free.append(ln.strip())
    name = free[0] if free else "Coordinates"
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k >= len(lines):
        raise FormatError(source, f"line {k}", "no column names after 'endheader'")
    columns = [c.strip() for c in (lines[k].split("\t") if "\t" in lines[k] else lines[k].split())]
    while columns and not columns[-1]:
        columns.pop()
    if not columns or columns[0].lower() != "time":
        raise FormatError(source, f"line {k + 1}", f"the first column must be 'time', found {columns[:1]}")
    if any(not c for c in columns) or len(set(columns)) != len(columns):
        raise FormatError(source, f"line {k + 1}", "column names must be non-empty and unique")
    ncol = len(columns)
    if "nColumns" in keys:
        declared = parse_int(keys["nColumns"], source, key_line["nColumns"], "nColumns")
        if declared != ncol:
            raise FormatError(source, f"line {k + 1}", f"nColumns={declared} but the name row has {ncol} columns")
    rows = [i for i in range(k + 1, len(lines)) if lines[i].strip()]
    if "nRows" in keys:
        declared = parse_int(keys["nRows"], source, key_line["nRows"], "nRows")
        if declared != len(rows):
            raise FormatError(source, key_line["nRows"], f"nRows={declared} but the file holds {len(rows)} data rows")
    degrees_text = keys.get("inDegrees", "no").strip().lower()
    if degrees_text not in ("yes", "no"):
        raise FormatError(source, key_line["inDegrees"], f"inDegrees must be yes or no, found {degrees_text!r}")
    in_degrees = degrees_text == "yes"
    if rows:
        body = "\n".join(lines[i] for i in rows)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                table = np.loadtxt(io.StringIO(body), dtype=float, comments=None, ndmin=2)
            ok = table.shape == (len(rows), ncol)
        except (ValueError, TypeError, OverflowError):
            ok = False
        if not ok:
            for i in rows:
                toks = lines[i].split()
                if len(toks) != ncol:
                    raise FormatError(source, f"line {i + 1}", f"expected {ncol} values, found {len(toks)}")
                for c, t in enumerate(toks):
                    parse_float(t, source, f"line {i + 1}", f"column {columns[c]!r}", finite=False)
            raise FormatError(source, f"line {rows[0] + 1}", "cannot read the values")
        bad = ~(np.abs(table) <= MAX_ABS_VALUE)  # NaN and inf too
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise FormatError(source, f"line {rows[r] + 1}", f"column {columns[c]!r}: {float(table[r, c])!r} is not "
                                                             f"a finite number within ±{MAX_ABS_VALUE:g}")
    else:
        table = np.zeros((0, ncol))
    names = tuple(columns[1:])
    if translations is None:
        trans = np.array([is_translation_name(n) for n in names], dtype=bool)
    else:
        tset = set(translations)
        unknown = tset - set(names)
        if unknown:
            raise SpecificationError(f"translations names not in the file: {', '.join(sorted(unknown))}")
        trans = np.array([n in tset for n in names], dtype=bool)
    times = table[:, 0]
    values = table[:, 1:].copy()
    if in_degrees:
        values[:, ~trans] = np.deg2rad(values[:, ~trans])
    steps = np.diff(times)
    if steps.size and np.any(steps <= 0):
        r = int(np.argmax(steps <= 0)) + 1
        raise FormatError(source, f"line {rows[r] + 1}", "time does not increase")
    with np.errstate(over="ignore", divide="ignore"):  # a subnormal step gives inf, refused below
        rate = float(1.0 / np.median(steps)) if steps.size else math.nan
    if steps.size and not (math.isfinite(rate) and rate > 0):
        raise FormatError(source, f"line {rows[1] + 1}", "time steps too small to give a frame rate")
    meta = {"source_format": "mot", "header": keys, "header_text": free}
    try:
        return CoordinateTable(names, values, times, rate, trans, name, in_degrees, meta)
    except SpecificationError as exc:  # every check above should have caught it; name the place anyway
        raise FormatError(source, f"line {k + 1}", str(exc)) from None


def write(table: CoordinateTable, path: str | Path, **options) -> None:
    """Write ``table`` as an OpenSim motion file (atomically); see :func:`to_text`."""
    atomic_write_bytes(path, to_text(table, **options).encode("utf-8"))


def to_text(table: CoordinateTable, *, in_degrees: bool = True, precision: int = 8) -> str:
    """The ``.mot`` text: angles in degrees (``inDegrees=yes``, default) or radians."""
    values = np.array(table.values, dtype=float)
    if in_degrees:
        values[:, ~table.is_translation] = np.rad2deg(values[:, ~table.is_translation])
    F, C = values.shape
    head = [table.name or "Coordinates", "version=1", f"nRows={F}", f"nColumns={C + 1}",
            f"inDegrees={'yes' if in_degrees else 'no'}", "",
            "Units are S.I. units (second, meters, Newtons, ...)",
            f"Angles are in {'degrees' if in_degrees else 'radians'}.", "", "endheader",
            "\t".join(("time",) + table.names)]
    buf = io.StringIO()
    if F:
        p = int(precision)
        np.savetxt(buf, np.round(np.column_stack([table.times, values]), p) + 0.0, fmt=f"%.{p}f", delimiter="\t")
    return "\n".join(head) + "\n" + buf.getvalue()
