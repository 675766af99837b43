"""The C3D header and parameter section, parsed tolerantly: what real exporters write, not only the manual.

A C3D file is a 512-byte header block, a parameter section (groups and parameters, each record
pointing to the next) and a data section. Exporters of the last 30 years bend the layout in
recurring ways that the two widely used readers (py-c3d, ezc3d) accept; this parser accepts them
too, records a warning for each, and refuses only what cannot be read unambiguously:

- **records past the declared section size**: the section's block count (byte 3 of its first
  block) is smaller than the records it holds; the chain of records is followed up to the data
  section (or the end of the file), never into it.
- **a section that claims 0 blocks**: the same bound applies (PhaseSpace writes 0).
- **a parameter defined twice** in a group: the first definition is kept.
- **unusual dimensions**: values are kept as the flat bytes plus their dimensions; the accessors
  (:meth:`ParameterSection.ints`, :meth:`~ParameterSection.floats`, :meth:`~ParameterSection.strings`)
  read whatever shape is there (``TRIAL:ACTUAL_START_FIELD`` as ``[2]``, ``[2, 1]`` or ``[1]``).

Refused (a :class:`~mocap.errors.FormatError` naming the byte and the parameter): a record chain
that leaves the file or loops, dimensions that claim more bytes than the record holds, a processor
byte that is not Intel/DEC/MIPS.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from mocap.errors import FormatError
from mocap.io.textfile import Source

__all__ = [
    "BLOCK",
    "PROCESSORS",
    "Header",
    "Parameter",
    "ParameterSection",
    "parse_header",
    "parse_parameters",
]

BLOCK = 512
PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}


def _float32(raw: bytes, proc: int) -> np.ndarray:
    """The float32 values of ``raw`` in the processor's format (DEC F-floats converted to IEEE), as float64.

    Corrupt bytes make values float32 cannot hold (DEC) or signalling NaNs (IEEE), whose conversion
    raises numpy's "invalid value" warning: they become inf/NaN quietly here, and the checks of each
    value report them with the file and the place."""
    raw = raw[:len(raw) // 4 * 4]
    with np.errstate(invalid="ignore", over="ignore"):
        if proc == 85:
            from c3d.c3d import DEC_to_IEEE_BYTES

            return np.asarray(DEC_to_IEEE_BYTES(raw), dtype=np.float32).reshape(-1).astype(float)
        return np.frombuffer(raw, dtype=">f4" if proc == 86 else "<f4").astype(float)


@dataclass(frozen=True)
class Header:
    """The raw fields of the 512-byte header block (words numbered from 1 as in the C3D manual)."""

    parameter_block: int
    points: int
    analog_values_per_frame: int
    first_frame: int
    last_frame: int
    max_interp_gap: int
    scale: float
    data_block: int
    analog_samples_per_frame: int
    frame_rate: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def parse_header(data: bytes, proc: int) -> Header:
    """The header fields; word 4 and 5 (frames) and 9 (data block) read unsigned, as py-c3d does."""
    e = ">" if proc == 86 else "<"
    w = struct.unpack_from(e + "BBHHHHH", data, 0)
    scale = float(_float32(data[12:16], proc)[0])
    rate = float(_float32(data[20:24], proc)[0])
    (data_block, apf) = struct.unpack_from(e + "HH", data, 16)
    return Header(parameter_block=w[0], points=w[2], analog_values_per_frame=w[3], first_frame=w[4],
                  last_frame=w[5], max_interp_gap=w[6], scale=scale, data_block=data_block,
                  analog_samples_per_frame=apf, frame_rate=rate)


@dataclass(frozen=True)
class Parameter:
    """One parameter: ``bytes_per_element`` (-1 char, 1 byte, 2 int16, 4 float32), ``dims`` in file order."""

    group: str
    name: str
    bytes_per_element: int
    dims: tuple[int, ...]
    raw: bytes
    offset: int  # byte offset of the record in the file, for error messages


@dataclass(frozen=True)
class ParameterSection:
    """Groups and parameters by upper-case name, the processor, and what was repaired on the way."""

    processor: int
    parameters: dict[str, Parameter]  # "GROUP:NAME"
    groups: tuple[str, ...]
    end: int  # byte where the record chain ended
    warnings: tuple[str, ...] = field(default=())

    def get(self, key: str) -> Parameter | None:
        return self.parameters.get(key.upper())

    def _place(self, key: str) -> str:
        p = self.parameters[key.upper()]
        return f"parameter {key.upper()} (byte {p.offset})"

    def ints(self, key: str, *, unsigned: bool = False) -> np.ndarray | None:
        """Flat integer values (int8/int16; a float parameter is rounded), or None if absent or empty."""
        p = self.get(key)
        if p is None or not p.raw:
            return None
        e = ">" if self.processor == 86 else "<"
        if p.bytes_per_element == 2:
            return np.frombuffer(p.raw, dtype=e + ("u2" if unsigned else "i2")).astype(np.int64)
        if p.bytes_per_element == 1:
            return np.frombuffer(p.raw, dtype="u1" if unsigned else "i1").astype(np.int64)
        if p.bytes_per_element == 4:
            with np.errstate(all="ignore"):
                f = _float32(p.raw, self.processor)
                ok = np.isfinite(f) & (np.abs(f) < 2.0**62)
                return np.where(ok, np.rint(np.where(ok, f, 0.0)), 0).astype(np.int64)
        return None

    def floats(self, key: str) -> np.ndarray | None:
        """Flat float values (an integer parameter is converted), or None if absent or empty."""
        p = self.get(key)
        if p is None or not p.raw:
            return None
        if p.bytes_per_element == 4:
            return _float32(p.raw, self.processor)
        i = self.ints(key)
        return None if i is None else i.astype(float)

    def scalar(self, key: str, *, unsigned: bool = False) -> float | None:
        """The first value of a numeric parameter (float or int), or None."""
        p = self.get(key)
        if p is None:
            return None
        v = self.floats(key) if p.bytes_per_element == 4 else self.ints(key, unsigned=unsigned)
        return None if v is None or v.size == 0 else float(v[0])

    def strings(self, key: str) -> list[str] | None:
        """The strings of a character parameter (dimensions ``[width, count, …]``), trimmed; None if absent."""
        p = self.get(key)
        if p is None:
            return None
        if p.bytes_per_element != -1:
            raise FormatError(None, self._place(key), "expected a character array")
        dims = list(p.dims) or [len(p.raw)]
        width = dims[0]
        n = math.prod(dims[1:]) if len(dims) > 1 else 1
        out = []
        for i in range(n):
            chunk = p.raw[i * width:(i + 1) * width]
            try:
                text = chunk.decode("utf-8")
            except UnicodeDecodeError:
                text = chunk.decode("latin-1")
            out.append(text.strip().strip("\x00").strip())
        return out

    def text(self, key: str) -> str | None:
        """A character parameter as one trimmed string (the first entry of an array), or None."""
        s = self.strings(key)
        return s[0] if s else None


def section_bounds(data: bytes, source: Source) -> tuple[int, int, int, int, list[str]]:
    """(parameter block, processor, declared end, hard end, warnings) after checking the first block."""
    size = len(data)
    if size < BLOCK:
        raise FormatError(source, "header (block 1)",
                          f"the file has {size} bytes; a C3D file starts with a 512-byte header")
    if data[1] != 0x50:
        raise FormatError(source, "header (block 1), byte 2",
                          f"key byte is 0x{data[1]:02X}, not 0x50: not a C3D file")
    pblock = data[0]
    start = (pblock - 1) * BLOCK
    if pblock < 2:
        raise FormatError(source, "header (block 1), byte 1",
                          f"parameter section at block {pblock} (it follows the header: block 2 or later)")
    if start + 4 > size:
        raise FormatError(source, "header (block 1), byte 1",
                          f"parameter section at block {pblock} is outside the file ({size} bytes)")
    n_blocks, proc = data[start + 2], data[start + 3]
    if proc not in PROCESSORS:
        raise FormatError(source, f"parameter section (block {pblock}), byte 4",
                          f"processor type {proc} is not Intel (84), DEC (85) or MIPS (86)")
    (data_block,) = struct.unpack_from(">H" if proc == 86 else "<H", data, 16)
    declared_end = start + n_blocks * BLOCK
    notes: list[str] = []
    if n_blocks and declared_end > size:
        raise FormatError(source, f"parameter section (block {pblock}), byte 3",
                          f"the section claims {n_blocks} blocks (to byte {declared_end}) in a file of {size} bytes")
    if n_blocks and data_block < pblock + n_blocks:
        raise FormatError(source, "header (block 1), words 1 and 9",
                          f"the parameter section (blocks {pblock}-{pblock + n_blocks - 1}) overlaps the data, "
                          f"which starts at block {data_block}")
    # The chain of records may run past the declared size (or the size may be 0), but never into the data.
    hard_end = (data_block - 1) * BLOCK if data_block > pblock else size
    hard_end = min(hard_end, size)
    if n_blocks == 0:
        notes.append(f"parameter section (block {pblock}) claims 0 blocks; read its records up to the data "
                     f"section (block {data_block})")
        declared_end = hard_end
    return pblock, proc, declared_end, hard_end, notes


def parse_parameters(data: bytes, source: Source) -> ParameterSection:
    """Walk the record chain of the parameter section; see the module docstring for what is tolerated."""
    pblock, proc, declared_end, hard_end, notes = section_bounds(data, source)
    i16 = ">h" if proc == 86 else "<h"
    pos = (pblock - 1) * BLOCK + 4
    group_names: dict[int, str] = {}
    found: dict[tuple[int, str], tuple[int, int, tuple[int, ...], bytes]] = {}
    overrun = 0
    twice: list[str] = []
    cut_short: list[str] = []
    while pos + 2 <= hard_end:
        nchars, gid = struct.unpack_from("bb", data, pos)
        if nchars == 0 or gid == 0:
            break
        name_end = pos + 2 + abs(nchars)
        if name_end + 2 > hard_end:
            raise FormatError(source, f"parameter section, byte {pos}", "a record name runs past the section's end")
        name = data[pos + 2:name_end].decode("latin-1").strip().upper()
        # a damaged name must not put control characters (a newline) into the error's place
        shown = name.encode("unicode_escape").decode("ascii") if not name.isprintable() else name
        where = (f"parameter {group_names.get(abs(gid), f'group {abs(gid)}')}:{shown} (byte {pos})" if gid > 0
                 else f"group {shown} (byte {pos})")
        (offset,) = struct.unpack_from(i16, data, name_end)
        if 0 < offset < 2 or offset < 0:
            raise FormatError(source, where, f"offset to the next record is {offset}")
        body_end = hard_end if offset == 0 else name_end + offset
        if body_end > hard_end:
            raise FormatError(source, where, f"the record runs past the parameter section (to byte {body_end}, "
                                             f"the {'data section starts' if hard_end < len(data) else 'file ends'} "
                                             f"at {hard_end})")
        overrun = max(overrun, body_end if offset else name_end + 2)
        body = data[name_end + 2:body_end]
        if gid < 0:
            if len(body) < 1 or 1 + body[0] > len(body):
                raise FormatError(source, where, "the group description runs past the record")
            group_names[-gid] = name
        else:
            found_key = (gid, name)
            bpe, dims, raw, cut = _parameter_record(body, where, source)
            if cut and offset:
                cut_short.append(where)
            if found_key in found:
                twice.append(where)
            else:
                found[found_key] = (pos, bpe, dims, raw)
        if offset == 0:
            break
        pos = body_end
    if overrun > declared_end:
        notes.append(f"parameter records run past the declared parameter-section size (to byte {overrun}; "
                     f"the section's block count says {declared_end}); read them up to the data section")
    if twice:
        notes.append(f"{len(twice)} parameter(s) defined twice in their group (the first: {twice[0]}); "
                     "the first definitions are kept")
    if cut_short:
        notes.append(f"{len(cut_short)} parameter record(s) end before their description (the first: "
                     f"{cut_short[0]}); their values are complete and were read")
    params: dict[str, Parameter] = {}
    for (gid, name), (at, bpe, dims, raw) in found.items():
        g = group_names.get(gid, f"GROUP{gid}")
        params[f"{g}:{name}"] = Parameter(g, name, bpe, dims, raw, at)
    return ParameterSection(proc, params, tuple(group_names[k] for k in sorted(group_names)), pos, tuple(notes))


def _parameter_record(body: bytes, where: str, source: Source) -> tuple[int, tuple[int, ...], bytes, bool]:
    """(bytes per element, dimensions, value bytes) of a parameter record body, bounds checked."""
    if len(body) < 2:
        raise FormatError(source, where, "truncated parameter record")
    bpe, ndim = struct.unpack_from("bB", body, 0)
    if bpe not in (-1, 1, 2, 4):
        raise FormatError(source, where, f"{bpe} bytes per element (expected -1, 1, 2 or 4)")
    if 2 + ndim > len(body):
        raise FormatError(source, where, f"{ndim} dimensions do not fit in the record")
    dims = tuple(body[2:2 + ndim])
    total = abs(bpe) * math.prod(dims)
    if 2 + ndim + total > len(body):
        raise FormatError(source, where, f"dimensions {list(dims)} need {total} bytes; the record holds "
                                         f"{max(0, len(body) - 2 - ndim)}")
    end = 2 + ndim + total
    # the description (length byte + text) is not needed: one cut off by the next record is noted only
    cut = end >= len(body) or end + 1 + body[end] > len(body)
    return bpe, dims, bytes(body[2 + ndim:end]), cut
