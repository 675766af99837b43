"""The WebSocket messages between the page and the server, validated.

Every message is one JSON object of at most :data:`MAX_MESSAGE_CHARS` characters with a ``type``:

========  ===========================================================================================
type      fields (all required unless marked optional)
========  ===========================================================================================
``drag``  ``actor``, ``frame``, ``joint`` ints; ``target`` 3 finite numbers (metres, world, Z up);
          ``phase`` ``"begin"``/``"move"``/``"end"``; ``pins`` list of joint ints (``begin`` only);
          ``id`` optional int echoed in the reply
``key``   ``actor``, ``frame``; ``blend`` optional int 0..10000 (frames each side, cosine falloff)
``undo``  ``actor``
``frame`` ``actor``, ``frame``: the page moved to another frame (an unkeyed pose is dropped)
``save``  ``actor``; ``format`` ``"bvh"``, ``"gltf"`` or ``"glb"``
``ping``  nothing
========  ===========================================================================================

Anything else — not text, too long, not JSON, too deeply nested, a missing or mistyped field, NaN —
raises :class:`ProtocolError`, which the server answers with ``{"type": "error", "message": ...}``
and otherwise ignores. Replies: ``pose``, ``motion``, ``saved``, ``pong``, ``error``.
"""

from __future__ import annotations

import json
import math
from typing import Any

from mocap.errors import MocapError

__all__ = ["MAX_MESSAGE_CHARS", "TYPES", "ProtocolError", "parse_message"]

#: a drag is ~200 characters; 64 KiB leaves room for long pin lists and nothing more
MAX_MESSAGE_CHARS = 65536
TYPES = ("drag", "key", "undo", "frame", "save", "ping")
PHASES = ("begin", "move", "end")
SAVE_FORMATS = ("bvh", "gltf", "glb")


class ProtocolError(MocapError):
    """A message the server cannot act on; the text says which field and why."""


def _int(msg: dict, name: str, *, lo: int = 0, hi: int = 2**31) -> int:
    v = msg.get(name)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProtocolError(f"{msg.get('type')}: {name!r} must be an integer, got {type(v).__name__}")
    if not lo <= v <= hi:
        raise ProtocolError(f"{msg.get('type')}: {name!r} must be in {lo}..{hi}, got {v}")
    return v


def _target(msg: dict) -> tuple[float, float, float]:
    v = msg.get("target")
    if not isinstance(v, list) or len(v) != 3:
        raise ProtocolError("drag: 'target' must be a list of 3 numbers (metres)")
    if any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) or abs(c) > 1e4
           for c in v):
        raise ProtocolError("drag: 'target' must hold finite numbers within 10 km")
    return float(v[0]), float(v[1]), float(v[2])


def _pins(msg: dict) -> list[int]:
    v = msg.get("pins", [])
    if not isinstance(v, list) or len(v) > 1000:
        raise ProtocolError("drag: 'pins' must be a list of joint indices")
    return [_int({"type": "drag", "pin": p}, "pin", hi=100000) for p in v]


def parse_message(data: Any) -> dict[str, Any]:
    """A validated message as a dict of typed fields (see the module docstring), or :class:`ProtocolError`."""
    if not isinstance(data, str):
        raise ProtocolError("messages must be JSON text")
    if len(data) > MAX_MESSAGE_CHARS:
        raise ProtocolError(f"message of {len(data)} characters; at most {MAX_MESSAGE_CHARS}")
    try:
        msg = json.loads(data, parse_constant=_no_constant)
    except (ValueError, RecursionError) as exc:
        raise ProtocolError(f"not JSON: {str(exc)[:200]}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("a message must be a JSON object with a 'type'")
    kind = msg.get("type")
    if kind not in TYPES:
        raise ProtocolError(f"unknown message type {str(kind)[:40]!r}; known: {', '.join(TYPES)}")
    out: dict[str, Any] = {"type": kind}
    if "id" in msg:
        out["id"] = _int(msg, "id", hi=2**53)
    if kind == "ping":
        return out
    out["actor"] = _int(msg, "actor", hi=1000)
    if kind in ("drag", "key", "frame"):
        out["frame"] = _int(msg, "frame", hi=10**8)
    if kind == "drag":
        out["joint"] = _int(msg, "joint", hi=100000)
        out["target"] = _target(msg)
        phase = msg.get("phase")
        if phase not in PHASES:
            raise ProtocolError(f"drag: 'phase' must be one of {', '.join(PHASES)}")
        out["phase"] = phase
        out["pins"] = _pins(msg)
    elif kind == "key":
        out["blend"] = _int(msg, "blend", hi=10000) if "blend" in msg else 0
    elif kind == "save":
        fmt = msg.get("format")
        if fmt not in SAVE_FORMATS:
            raise ProtocolError(f"save: 'format' must be one of {', '.join(SAVE_FORMATS)}")
        out["format"] = fmt
    return out


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")
