"""Resolving OpenSim 4 frame paths (``/bodyset/tibia_r``, ``tibia_r_offset``, ``..``) to a body and the
frame's fixed transform in that body (``PhysicalOffsetFrame`` chains included)."""

from __future__ import annotations

import posixpath
import xml.etree.ElementTree as ET

import numpy as np

from mocap.osim.kinematics import transform_from_xyz
from mocap.osim.xmltext import Where, child_text, floats

__all__ = ["FrameTable", "join_path"]


def join_path(owner: str, path: str) -> str:
    """The absolute component path of ``path`` written inside the component at ``owner``."""
    path = path.strip()
    full = path if path.startswith("/") else posixpath.join(owner, path)
    full = posixpath.normpath(full)
    return "/" if full in ("", ".") else full.replace("//", "/")


class FrameTable:
    """Frames by absolute path: bodies (their own frame) and offset frames (resolved on demand)."""

    def __init__(self, where: Where):
        self.where = where
        self.bodies: dict[str, str] = {}  # path -> body name
        self.offsets: dict[str, tuple[str, np.ndarray, Where]] = {}  # path -> (parent path, T, where)
        self._resolved: dict[str, tuple[str, np.ndarray]] = {}

    def add_body(self, path: str, name: str) -> None:
        self.bodies[path] = name

    def add_offset_frames(self, container: ET.Element | None, owner: str, where: Where) -> None:
        """Register the ``PhysicalOffsetFrame`` children of ``container`` (owned by ``owner``)."""
        if container is None:
            return
        for el in container:
            if el.tag != "PhysicalOffsetFrame":
                continue
            here = where.inside(el)
            path = join_path(owner, el.get("name") or "")
            parent = join_path(path, child_text(el, "socket_parent", here))
            T = transform_from_xyz(floats(el, "translation", here, 3, [0, 0, 0]),
                                   floats(el, "orientation", here, 3, [0, 0, 0]))
            self.offsets[path] = (parent, T, here)

    def resolve(self, owner: str, path: str, where: Where) -> tuple[str, np.ndarray]:
        """``(body name, body_T_frame (4, 4))`` of the frame ``path`` named inside ``owner``."""
        full = join_path(owner, path)
        if full not in self.bodies and full not in self.offsets:
            # OpenSim 4.0 files sometimes name a body by its bare name
            tail = full.rsplit("/", 1)[-1]
            matches = [p for p in (*self.bodies, *self.offsets) if p.rsplit("/", 1)[-1] == tail]
            if len(matches) != 1:
                known = ", ".join(sorted({*self.bodies, *self.offsets}))
                raise where.error(f"frame {path!r} not found (looked for {full}); frames: {known}")
            full = matches[0]
        return self._chain(full, [])

    def _chain(self, full: str, seen: list[str]) -> tuple[str, np.ndarray]:
        if full in self._resolved:
            return self._resolved[full]
        if full in self.bodies:
            result = (self.bodies[full], np.eye(4))
        else:
            parent, T, here = self.offsets[full]
            if full in seen:
                raise here.error(f"offset frames form a loop: {' -> '.join(seen + [full])}")
            body, body_T_parent = self._chain(self.resolve_path(parent, here), seen + [full])
            result = (body, body_T_parent @ T)
        self._resolved[full] = result
        return result

    def resolve_path(self, full: str, where: Where) -> str:
        if full in self.bodies or full in self.offsets:
            return full
        raise where.error(f"frame {full!r} not found")
