"""The outer layer of a glTF file: the GLB container (header and chunks) and the JSON text.

A ``.glb`` is a 12-byte header (magic ``glTF``, version 2, total length) followed by chunks, each an
8-byte header (length, type) and its data, 4-byte aligned: first the JSON chunk, then at most one
``BIN`` chunk; chunks of other types are skipped, as the specification asks. A ``.gltf`` is the JSON
text alone. Which of the two a file is comes from its first four bytes, not from its name.

Every problem is a :class:`~mocap.errors.FormatError` whose place is a byte offset (``byte 12``).
Numbers are parsed permissively (``NaN``, ``1e999``, integers of thousands of digits become floats)
so that the document validator can refuse them with a JSON pointer instead of the decoder failing
with no place.
"""

from __future__ import annotations

import json
import re
import struct
from typing import Any, NamedTuple

from mocap.errors import FormatError
from mocap.io.textfile import Source

__all__ = ["GLB_MAGIC", "Container", "load_json", "split"]

GLB_MAGIC = b"glTF"
_JSON = 0x4E4F534A
_BIN = 0x004E4942
_MAX_DEPTH = 64  # glTF documents nest about 6 deep; the decoder would recurse on deeper input


class Container(NamedTuple):
    """The parts of a file: the JSON document, the GLB ``BIN`` chunk (None for ``.gltf`` or none)."""

    document: dict[str, Any]
    binary: bytes | None


def split(data: bytes, source: Source) -> Container:
    """The document and binary chunk of ``data`` (a ``.glb`` or a ``.gltf``)."""
    if data[:4] != GLB_MAGIC:
        return Container(load_json(data, source, 0), None)
    if len(data) < 12:
        raise FormatError(source, "byte 0", f"a GLB file starts with a 12-byte header; the file has {len(data)} bytes")
    version, total = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise FormatError(source, "byte 4", f"GLB version {version}; only version 2 is read")
    if total != len(data):
        raise FormatError(source, "byte 8", f"the header says the file has {total} bytes; it has {len(data)}")
    json_chunk: bytes | None = None
    binary: bytes | None = None
    pos = 12
    while pos < total:
        if total - pos < 8:
            raise FormatError(source, f"byte {pos}", f"{total - pos} bytes left, too few for a chunk header")
        length, kind = struct.unpack_from("<II", data, pos)
        if length % 4:
            raise FormatError(source, f"byte {pos}", f"chunk length {length} is not a multiple of 4")
        if length > total - pos - 8:
            raise FormatError(source, f"byte {pos}", f"chunk of {length} bytes runs past the end of the file "
                                                     f"({total - pos - 8} bytes left)")
        body = data[pos + 8:pos + 8 + length]
        if json_chunk is None:
            if kind != _JSON:
                raise FormatError(source, f"byte {pos + 4}", f"the first chunk must be JSON, found type 0x{kind:08x}")
            json_chunk = body
            json_at = pos + 8
        elif kind == _JSON:
            raise FormatError(source, f"byte {pos + 4}", "a second JSON chunk")
        elif kind == _BIN:
            if binary is not None:
                raise FormatError(source, f"byte {pos + 4}", "a second BIN chunk")
            binary = body
        pos += 8 + length
    if json_chunk is None:
        raise FormatError(source, "byte 12", "the GLB file has no JSON chunk")
    # Some exporters pad the JSON chunk with NUL bytes instead of spaces.
    return Container(load_json(json_chunk.rstrip(b"\0"), source, json_at), binary)


def _number(text: str) -> int | float:
    """JSON integers, those too long for ``int()`` becoming floats (``inf``) for the validator to refuse."""
    return int(text) if len(text) <= 40 else float(text)


_SIGNIFICANT = re.compile(r'\\.|["\[\]{}]', re.DOTALL)


def _deep_at(text: str) -> int | None:
    """Character index where brackets nest deeper than :data:`_MAX_DEPTH` (outside strings), or None.

    Only quotes, brackets and escapes are visited, so a megabyte of base64 costs a few matches.
    """
    depth, in_string = 0, False
    for m in _SIGNIFICANT.finditer(text):
        ch = m.group()
        if len(ch) == 2:  # an escape: inside a string it hides a quote; outside, the decoder refuses it
            continue
        if ch == '"':
            in_string = not in_string
        elif not in_string:
            depth += 1 if ch in "[{" else -1
            if depth > _MAX_DEPTH:
                return m.start()
    return None


def load_json(data: bytes, source: Source, offset: int) -> dict[str, Any]:
    """The JSON object in ``data``, which starts at byte ``offset`` of the file."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise FormatError(source, f"byte {offset + exc.start}", "the JSON text is not UTF-8") from None

    def byte(char_index: int) -> int:
        return offset + len(text[:char_index].encode("utf-8"))

    if not text.strip():
        raise FormatError(source, f"byte {offset}", "no JSON text (an empty file or chunk)")
    deep = _deep_at(text)
    if deep is not None:
        raise FormatError(source, f"byte {byte(deep)}", f"JSON nested deeper than {_MAX_DEPTH} levels")
    try:
        doc = json.loads(text, parse_int=_number, parse_constant=float)
    except json.JSONDecodeError as exc:
        raise FormatError(source, f"byte {byte(exc.pos)}", f"not JSON: {exc.msg}") from None
    except RecursionError:  # pragma: no cover - prevented by _deep_at
        raise FormatError(source, f"byte {offset}", "JSON nested too deeply") from None
    if not isinstance(doc, dict):
        raise FormatError(source, f"byte {offset}", f"the JSON text is a {type(doc).__name__}, not an object")
    return doc
