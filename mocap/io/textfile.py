"""Reading a file's bytes, decoding text and parsing numbers, each failure a :class:`FormatError`.

Shared by the readers so that every one of them names the file and the place the same way
(``walk.trc, line 7: ...``) and none lets an ``OSError``, ``UnicodeDecodeError`` or ``ValueError``
escape.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from mocap.errors import FormatError

__all__ = ["Source", "decode_text", "parse_float", "parse_int", "read_source"]

_INT = re.compile(r"[+-]?[0-9]+")

#: What the readers accept as "the file": a path, or a display name when parsing bytes in memory.
Source = str | Path | None


def read_source(path: str | Path) -> bytes:
    """The bytes of ``path``; a missing or unreadable file is a :class:`FormatError` (place ``file``)."""
    p = Path(path)
    try:
        return p.read_bytes()
    except IsADirectoryError:
        raise FormatError(p, "file", "is a directory, not a file") from None
    except FileNotFoundError:
        raise FormatError(p, "file", "no such file") from None
    except OSError as exc:
        raise FormatError(p, "file", f"cannot read: {exc.strerror or exc}") from None


def decode_text(data: bytes, source: Source) -> str:
    """Decode UTF-8 (with or without BOM), falling back to Latin-1 (which accepts any byte).

    Text formats from old Windows tools are often Latin-1; a NUL byte is never valid text.
    """
    if b"\x00" in data:
        line = data[: data.index(b"\x00")].count(b"\n") + 1
        raise FormatError(source, f"line {line}", "binary data (a NUL byte) in a text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def parse_float(token: str, source: Source, place: str, what: str, *, finite: bool = True) -> float:
    """``float(token)`` or a :class:`FormatError` naming ``what`` was expected at ``place``."""
    try:
        value = float(token)
    except (ValueError, OverflowError):
        raise FormatError(source, place, f"{what}: expected a number, found {token[:40]!r}") from None
    if finite and not math.isfinite(value):
        raise FormatError(source, place, f"{what}: expected a finite number, found {token[:40]!r}")
    return value


def parse_int(token: str, source: Source, place: str, what: str, *, minimum: int = 0) -> int:
    """``int(token)`` (``"151"``, ``"  151"``) at least ``minimum``, or a :class:`FormatError`."""
    text = token.strip()
    if len(text) > 18 or not _INT.fullmatch(text):
        raise FormatError(source, place, f"{what}: expected a whole number, found {token[:40]!r}")
    value = int(text)
    if value < minimum:
        raise FormatError(source, place, f"{what}: must be at least {minimum}, found {value}")
    return value
