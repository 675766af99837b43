"""The bytes behind a glTF document: its buffers and the arrays its accessors describe.

A buffer comes from one of three places, and nowhere else:

* the GLB ``BIN`` chunk (buffer 0 of a ``.glb`` with no ``uri``), at least ``byteLength`` bytes;
* a ``data:`` URI with base64 content;
* a file beside the glTF: a *relative* URI (percent-decoding applied) with no ``..`` segment, no
  scheme, no backslash, naming a regular file inside the glTF's folder once symbolic links are
  resolved, of at least ``byteLength`` and at most :data:`~mocap.io.gltf_validate.MAX_BUFFER_BYTES`
  bytes, opened without following a final link and without blocking (a FIFO cannot hang the reader);
  only ``byteLength`` bytes are read. Bytes given in memory (:func:`mocap.io.parse_bytes`) have no
  folder, so they may only use the first two.

Absolute paths, ``file:``/``http:`` URIs and devices (``/dev/zero``) are refused: a glTF comes from
anywhere, and the reader must not read or leak what its author points it at.
"""

from __future__ import annotations

import base64
import binascii
import os
import re
import stat
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from mocap.errors import FormatError
from mocap.io.gltf_validate import (
    COMPONENT_BYTES,
    MAX_BUFFER_BYTES,
    TYPE_WIDTH,
    Document,
)
from mocap.io.textfile import Source

__all__ = ["Buffers"]

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}


class Buffers:
    """Lazy access to the buffers of a checked document; each buffer is read once, when first needed.

    Parameters
    ----------
    doc : Document, checked by :func:`~mocap.io.gltf_validate.validate`
    binary : bytes or None, the GLB ``BIN`` chunk
    folder : Path or None, the folder of the glTF file (None: bytes in memory, no external files)
    source : the file, for error messages
    """

    def __init__(self, doc: Document, binary: bytes | None, folder: Path | None, source: Source):
        self.doc = doc
        self.binary = binary
        self.folder = folder
        self.source = source
        self._data: dict[int, bytes] = {}
        self._arrays: dict[int, np.ndarray] = {}

    def buffer(self, index: int) -> bytes:
        """The first ``byteLength`` bytes of buffer ``index``."""
        if index not in self._data:
            self._data[index] = self._load(index)
        return self._data[index]

    def _load(self, index: int) -> bytes:
        buf = self.doc.buffers[index]
        ptr = f"/buffers/{index}"
        if buf.uri is None:
            if index != 0 or self.binary is None:
                raise FormatError(self.source, f"{ptr}/uri", "missing: only buffer 0 of a .glb may use the BIN chunk")
            data = self.binary
            where = "the BIN chunk"
        elif buf.uri.startswith("data:"):
            data = _data_uri(buf.uri, self.source, f"{ptr}/uri")
            where = "the data URI"
        else:
            data = self._file(buf.uri, buf.byte_length, f"{ptr}/uri")
            where = f"file {buf.uri[:60]!r}"
        if len(data) < buf.byte_length:
            raise FormatError(self.source, f"{ptr}/byteLength", f"{buf.byte_length} bytes declared; {where} holds "
                                                                f"{len(data)}")
        return data[:buf.byte_length]

    def _file(self, uri: str, length: int, ptr: str) -> bytes:
        """``length`` bytes of the file ``uri`` names beside the glTF, if it may be read at all."""
        if self.folder is None:
            raise FormatError(self.source, ptr, f"external buffer {uri[:60]!r} given with bytes in memory "
                                                "(read the file instead, so its folder is known)")
        name = unquote(uri)
        refuse = None
        if _SCHEME.match(name):
            refuse = "only data: URIs and relative file names are read"
        elif not name or "\0" in name or "\\" in name:
            refuse = "not a usable file name"
        elif name.startswith("/") or "~" == name[:1]:
            refuse = "absolute paths are not read; a buffer file must lie beside the glTF"
        elif ".." in name.split("/"):
            refuse = "'..' is not allowed; a buffer file must lie beside the glTF"
        if refuse:
            raise FormatError(self.source, ptr, f"{uri[:60]!r}: {refuse}")
        folder = self.folder.resolve()
        target = (folder / name).resolve()
        if not target.is_relative_to(folder):
            raise FormatError(self.source, ptr, f"{uri[:60]!r} leads out of the glTF's folder (a symbolic link)")
        try:
            fd = os.open(target, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError as exc:
            raise FormatError(self.source, ptr, f"cannot open buffer file {uri[:60]!r}: {exc.strerror}") from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise FormatError(self.source, ptr, f"{uri[:60]!r} is not a regular file")
            if info.st_size > MAX_BUFFER_BYTES:
                raise FormatError(self.source, ptr, f"{uri[:60]!r} has {info.st_size} bytes; at most "
                                                    f"{MAX_BUFFER_BYTES} are read")
            with os.fdopen(fd, "rb", closefd=False) as f:
                return f.read(length)
        except OSError as exc:
            raise FormatError(self.source, ptr, f"cannot read buffer file {uri[:60]!r}: {exc.strerror}") from None
        finally:
            os.close(fd)

    def accessor(self, index: int) -> np.ndarray:
        """Accessor ``index``: its numbers as float64 ``(count, width)``, normalised integers decoded (cached, read-only)."""
        if index in self._arrays:
            return self._arrays[index]
        acc = self.doc.accessors[index]
        ptr = f"/accessors/{index}"
        if acc.sparse:
            raise FormatError(self.source, f"{ptr}/sparse", "sparse accessors are not supported")
        if acc.buffer_view is None:
            raise FormatError(self.source, f"{ptr}/bufferView", "an accessor without a buffer view holds no data")
        view = self.doc.views[acc.buffer_view]
        data = self.buffer(view.buffer)
        size = COMPONENT_BYTES[acc.component_type]
        width = TYPE_WIDTH[acc.type]
        stride = view.byte_stride or size * width
        start = view.byte_offset + acc.byte_offset
        # validate() put count × stride inside the view and the view inside the buffer: no read past the end.
        n_items = (stride * (acc.elements - 1) + size * width) // size
        raw = np.frombuffer(data, dtype=_DTYPES[acc.component_type], count=n_items, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, (acc.elements, width), (stride, size), writeable=False)
        out = np.array(rows, dtype=float)
        if acc.normalized:  # the specification's decoding: c / max for unsigned, max(c / max, -1) for signed
            info = np.iinfo(_DTYPES[acc.component_type])
            out = np.maximum(out / info.max, -1.0)
        out.flags.writeable = False
        self._arrays[index] = out
        return out


def _data_uri(uri: str, source: Source, ptr: str) -> bytes:
    head, comma, payload = uri.partition(",")
    if not comma or not head.endswith(";base64"):
        raise FormatError(source, ptr, "only base64 data URIs are read ('data:...;base64,...')")
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise FormatError(source, ptr, f"the base64 data is damaged ({exc})") from None
