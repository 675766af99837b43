"""BVH (Biovision Hierarchy) motion files: read into a :class:`~mocap.motion.Motion`, write one back.

Representation
--------------
A BVH file becomes a :class:`~mocap.skeleton.Skeleton` whose DOFs are the file's channels in file
order, named ``<joint>_<channel>`` (``Hips_Xposition``, ``Spine_Zrotation``), so ``Motion.q`` has the
same columns as the MOTION section. Rotation channels turn about X/Y/Z of the joint frame, position
channels translate along X/Y/Z of the parent frame (the convention of ``docs/CONVENTIONS.md``, which is
BVH's own: ``parent_T_joint = Translate(t) · R(c₁) · R(c₂) · R(c₃)`` with the rotation channels in file
order, whatever order each joint uses). Degrees become radians, file units become metres, and the
whole skeleton is conjugated from the file's up axis to Z up with ``C = mocap.units.ZUP_FROM_YUP``:
offsets ``C·o·s``, DOF axes ``C·a``, rest rotations identity. FK of the result is ``C`` times FK of the
file, in metres. Limits are ±inf (BVH has none).

``End Site`` blocks become joints without DOFs named ``<parent>_End`` (``_End2`` … if taken); their
names are listed in ``Motion.meta["bvh_end_sites"]`` so :func:`write` writes them back as End Sites.

Root offset: REPLACE by default
-------------------------------
BVH never said whether a joint's position channels are *added to* its OFFSET or *replace* it, and
readers disagree: Blender and bvhio replace, three.js adds. The two agree whenever such an OFFSET is
zero, which is the common case. They differ on files like ``animdrawings_rokoko_jesse_dance.bvh``,
whose root OFFSET is (0, 94, 0) cm while its Yposition channel already holds the hip height (≈ 88 cm):
adding lifts the dancer 94 cm off the floor, replacing puts the feet on it. So the default is
``root_offset="replace"``: a joint with position channels gets kinematic offset 0 and the channels
alone place it; the file's OFFSET is kept in ``Motion.meta["bvh_offsets"]`` (metres, Z up) so that
writing reproduces the file. ``root_offset="add"`` gives the other reading.

Units
-----
BVH has no units. ``units="auto"`` (default) looks at the size of the rest skeleton drawn from the
OFFSETs (the largest extent of its bounding box): 0.3–3 → m, 30–300 → cm, more → mm; between the bands
the nearer one (in log scale) wins and ``meta["units_guess"]`` says the guess was outside the bands.
The CMU conversions (unit ``0.0254/0.45`` m, a figure ≈ 25 units tall) need ``units=0.05644``.
Give ``units=`` (a name or metres per unit) and ``up=`` (``"Y"``, the BVH default, or ``"Z"``) to skip
the guess. What was used is in ``meta["source_units"]``, ``meta["source_up"]``.

Writing
-------
:mod:`mocap.io.bvh_write` (:func:`write`, :func:`to_text`, re-exported here).
"""

from __future__ import annotations

import io
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.errors import FormatError, FrameWarning, SpecificationError
from mocap.frame_guess import guess_skeleton_frame
from mocap.io.axes import frame_notes, resolve_units, resolve_up
from mocap.io.bvh_write import LEAF_LAYOUTS, ROTATION_LAYOUTS, to_text, write
from mocap.io.textfile import Source, decode_text, parse_float, parse_int, read_source
from mocap.motion import Motion
from mocap.rotations import AXIS_VECTORS
from mocap.skeleton import ROTATION, TRANSLATION, Dof, Skeleton

__all__ = [
    "BVH_CHANNELS",
    "LEAF_LAYOUTS",
    "ROOT_OFFSET_MODES",
    "ROTATION_LAYOUTS",
    "parse",
    "read",
    "to_text",
    "write",
]

ROOT_OFFSET_MODES = ("replace", "add")

#: The six channel names, as files spell them.
BVH_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL = {c.upper(): (c, TRANSLATION if c.endswith("position") else ROTATION, c[0]) for c in BVH_CHANNELS}

_TOKEN = re.compile(r"[{}]|[^\s{}]+")
_FRAMES = re.compile(r"frames\s*:?\s*(\S+)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s*time\s*:?\s*(\S+)", re.IGNORECASE)
_MAX_NAME_TOKENS = 8
_MAX_CHANNELS = 64


@dataclass
class _Node:
    name: str
    parent: int
    line: int
    end_site: bool = False
    offset: tuple[float, float, float] | None = None
    channels: list[str] = field(default_factory=list)
    has_channels: bool = False


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
def read(path: str | Path, **options) -> Motion:
    """Read a BVH file; see :func:`parse` for the options."""
    return parse(read_source(path), source=path, **options)


def parse(data: bytes, *, source: Source = None, units: str | float = "auto", up: str = "Y",
          root_offset: str = "replace") -> Motion:
    """Parse BVH bytes into a :class:`Motion` in the internal frame (metres, Z up, radians).

    Parameters
    ----------
    data : bytes
        The file's content (LF or CRLF, UTF-8 or Latin-1).
    source : path or str, optional
        Named in error messages and used for the skeleton's name.
    units : ``"auto"``, a unit name or metres per file unit
    up : ``"Y"`` (default) or ``"Z"``, the file's up axis
    root_offset : ``"replace"`` (default) or ``"add"``; see the module docstring

    Raises
    ------
    FormatError
        Naming the file and the line, for anything the file gets wrong.
    """
    if root_offset not in ROOT_OFFSET_MODES:
        raise SpecificationError(f"root_offset must be one of {', '.join(ROOT_OFFSET_MODES)}, got {root_offset!r}")
    up_letter, C = resolve_up(up)
    fixed_units = None if (isinstance(units, str) and units.strip().lower() == "auto") else resolve_units(units)

    text = decode_text(data, source)
    lines = text.splitlines()
    motion_line = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion_line is None:
        if not text.strip():
            raise FormatError(source, "line 1", "empty file")
        raise FormatError(source, f"line {len(lines)}", "no MOTION section (the file ends in the HIERARCHY)")
    nodes = _parse_hierarchy(lines[:motion_line], source)
    n_channels = sum(len(n.channels) for n in nodes)
    if n_channels == 0:
        raise FormatError(source, f"line {nodes[0].line}", "the hierarchy declares no channels")
    frame_time, values = _parse_motion(lines, motion_line, n_channels, source)

    # units, from the rest skeleton drawn by the OFFSETs
    rest = np.zeros((len(nodes), 3))
    for j, n in enumerate(nodes):
        rest[j] = (rest[n.parent] if n.parent >= 0 else 0.0) + np.asarray(n.offset)
    size = float(np.max(np.ptp(rest, axis=0)))
    names = _joint_names(nodes, source)
    parents = np.array([n.parent for n in nodes], dtype=np.int64)
    frame = guess_skeleton_frame(rest, names, parents,
                                 declared_metres_per_unit=None if fixed_units is None else fixed_units[1])
    guess = None
    if fixed_units is None:
        if frame.units_confidence >= 0.5 and frame.units is not None:
            s_m = frame.metres_per_unit
            unit_name = frame.units if frame.units != "cmu" else f"{s_m:.12g}"
            scale = s_m
            guess = {"rest_size": size, "units": unit_name, "in_band": True, "evidence": list(frame.evidence)}
        else:
            unit_name, guess = _guess_units(size)
            scale = resolve_units(unit_name)[1]
    else:
        unit_name, scale = fixed_units

    offsets = np.zeros((len(nodes), 3))
    joint_dofs: list[tuple[Dof, ...]] = []
    replaced: dict[str, tuple[float, float, float]] = {}
    rot_cols: list[int] = []
    col = 0
    for j, n in enumerate(nodes):
        o = C @ (np.asarray(n.offset, dtype=float) * scale)
        has_position = any(_CHANNEL[c.upper()][1] == TRANSLATION for c in n.channels)
        if has_position and root_offset == "replace":
            replaced[names[j]] = (float(o[0]), float(o[1]), float(o[2]))
        else:
            offsets[j] = o
        dofs = []
        for c in n.channels:
            canon, kind, letter = _CHANNEL[c.upper()]
            dofs.append(Dof(f"{names[j]}_{canon}", kind, tuple(C @ AXIS_VECTORS[letter])))
            if kind == ROTATION:
                rot_cols.append(col)
            col += 1
        joint_dofs.append(tuple(dofs))
    try:
        skeleton = Skeleton(tuple(names), parents, offsets, None, tuple(joint_dofs),
                            name=Path(str(source)).stem if source is not None else "bvh")
    except SpecificationError as exc:
        raise FormatError(source, f"line {nodes[0].line}", f"the HIERARCHY: {exc}") from None

    q = values * scale
    rc = np.array(rot_cols, dtype=np.int64)
    q[:, rc] = np.deg2rad(values[:, rc])
    rate = 1.0 / frame_time  # finite: _parse_motion refused tiny frame times
    meta = {
        "source_format": "bvh",
        "source_units": unit_name,
        "source_up": up_letter,
        "units_guess": guess,
        "frame_guess": frame.to_dict(),
        "rest_size": size,
        "frame_time": frame_time,
        "bvh_end_sites": tuple(names[j] for j, n in enumerate(nodes) if n.end_site),
        "bvh_offsets": replaced,
        "bvh_root_offset": root_offset,
    }
    motion = Motion(skeleton, q, rate, meta)
    if frame.low_confidence or frame.up != up_letter:
        # a rest pose need not stand (some exporters lie it along an axis): ask the motion's middle frame
        mid = motion.frames(slice(motion.n_frames // 2, motion.n_frames // 2 + 1)).joint_positions()[0]
        posed = guess_skeleton_frame(mid @ C / scale, names, parents, declared_metres_per_unit=scale)
        if not posed.low_confidence and (posed.up == up_letter or frame.low_confidence):
            frame = posed
            meta["frame_guess"] = dict(frame.to_dict(), pose="middle frame")
    where = Path(str(source)).name if source is not None else "<data>"
    for note in frame_notes(frame, up=up_letter, metres_per_unit=scale, guessed=fixed_units is None):
        warnings.warn(FrameWarning(f"{where}: {note}"), stacklevel=2)
    return motion


def _guess_units(size: float) -> tuple[str, dict]:
    """Units from the rest skeleton's size: 0.3–3 → m, 30–300 → cm, larger → mm (see module doc)."""
    if size <= 0 or not math.isfinite(size):
        return "cm", {"rest_size": size, "units": "cm", "in_band": False,
                      "note": "the rest skeleton has no extent; assumed cm"}
    bands = (("m", 0.3, 3.0), ("cm", 30.0, 300.0), ("mm", 300.0, math.inf))
    for name, lo, hi in bands:
        if lo <= size <= hi:
            return name, {"rest_size": size, "units": name, "in_band": True}
    # outside the bands: the nearest band edge in log scale
    if size < 0.3:
        name = "m"
    else:  # 3 < size < 30
        name = "m" if math.log(size / 3.0) < math.log(30.0 / size) else "cm"
    return name, {"rest_size": size, "units": name, "in_band": False,
                  "note": f"rest skeleton size {size:.4g} is outside 0.3-3 (m) and 30-300 (cm); "
                          f"guessed {name}, pass units= to override"}


def _parse_hierarchy(lines: Sequence[str], source: Source) -> list[_Node]:
    """Parse the HIERARCHY lines (iteratively: a mutated file cannot exhaust the stack)."""
    toks: list[tuple[str, int]] = []
    for ln, text in enumerate(lines, 1):
        toks.extend((t, ln) for t in _TOKEN.findall(text))
    if not toks or toks[0][0].upper() != "HIERARCHY":
        where = toks[0][1] if toks else 1
        found = repr(toks[0][0][:30]) if toks else "nothing"
        raise FormatError(source, f"line {where}", f"expected HIERARCHY, found {found}")
    nodes: list[_Node] = []
    stack: list[int] = []
    i, n = 1, len(toks)

    def err(k: int, problem: str) -> FormatError:
        line = toks[min(k, n - 1)][1] if n else 1
        return FormatError(source, f"line {line}", problem)

    def current(k: int, keyword: str) -> _Node:
        if not stack:
            raise err(k, f"{keyword} outside a joint")
        return nodes[stack[-1]]

    while i < n:
        tok, line = toks[i]
        key = tok.upper()
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and stack:
                raise err(i, f"ROOT inside joint {nodes[stack[-1]].name!r}")
            if key == "JOINT" and not stack:
                raise err(i, "JOINT outside a ROOT")
            if stack and nodes[stack[-1]].end_site:
                raise err(i, "JOINT inside an End Site")
            j = i + 1  # the name is the rest of the keyword's line (it may hold spaces or a keyword)
            while j < n and toks[j][1] == line and toks[j][0] not in "{}" and j - i <= _MAX_NAME_TOKENS:
                j += 1
            name = " ".join(t for t, _ in toks[i + 1:j])
            if not name:
                raise err(i, f"{key} without a name")
            if j >= n or toks[j][0] != "{":
                raise err(min(j, n - 1), f"{key} {name[:40]!r}: expected '{{'")
            nodes.append(_Node(name, stack[-1] if stack else -1, line))
            stack.append(len(nodes) - 1)
            i = j + 1
        elif key == "END":
            if not stack:
                raise err(i, "End Site outside a joint")
            if nodes[stack[-1]].end_site:
                raise err(i, "End Site inside an End Site")
            if i + 2 >= n or toks[i + 1][0].upper() != "SITE" or toks[i + 2][0] != "{":
                raise err(i + 1, "expected 'End Site {'")
            parent = stack[-1]
            nodes.append(_Node("", parent, line, end_site=True))
            stack.append(len(nodes) - 1)
            i += 3
        elif key == "OFFSET":
            node = current(i, "OFFSET")
            if node.offset is not None:
                raise err(i, f"second OFFSET in joint {node.name or 'End Site'!r}")
            vals = []
            for k in range(1, 4):
                if i + k >= n:
                    raise err(i, "OFFSET needs 3 numbers")
                vals.append(parse_float(toks[i + k][0], source, f"line {toks[i + k][1]}", "OFFSET"))
            node.offset = (vals[0], vals[1], vals[2])
            i += 4
        elif key == "CHANNELS":
            node = current(i, "CHANNELS")
            if node.end_site:
                raise err(i, "CHANNELS in an End Site")
            if node.has_channels:
                raise err(i, f"second CHANNELS in joint {node.name!r}")
            if i + 1 >= n:
                raise err(i, "CHANNELS needs a count")
            count = parse_int(toks[i + 1][0], source, f"line {toks[i + 1][1]}", "CHANNELS count")
            if count > _MAX_CHANNELS:
                raise err(i + 1, f"CHANNELS count {count} is more than {_MAX_CHANNELS}")
            chans: list[str] = []
            for k in range(count):
                if i + 2 + k >= n:
                    raise err(n - 1, f"CHANNELS declares {count} channels, found {k}")
                c = toks[i + 2 + k][0]
                if c.upper() not in _CHANNEL:
                    raise err(i + 2 + k, f"CHANNELS declares {count} channels; {c[:30]!r} is not one of "
                                         f"{', '.join(BVH_CHANNELS)}")
                if c.upper() in (x.upper() for x in chans):
                    raise err(i + 2 + k, f"channel {c!r} twice in joint {node.name!r}")
                chans.append(c)
            node.channels = chans
            node.has_channels = True
            i += 2 + count
        elif tok == "}":
            if not stack:
                raise err(i, "'}' without a matching '{'")
            node = nodes[stack.pop()]
            if node.offset is None:
                raise err(i, f"joint {node.name or 'End Site'!r} has no OFFSET")
            i += 1
        else:
            raise err(i, f"unexpected {tok[:40]!r} in the HIERARCHY")
    if stack:
        node = nodes[stack[-1]]
        raise FormatError(source, f"line {len(lines)}",
                          f"joint {node.name or 'End Site'!r} (line {node.line}) is not closed before MOTION")
    if not nodes:
        raise FormatError(source, "line 1", "no ROOT in the HIERARCHY")
    return nodes


def _joint_names(nodes: list[_Node], source: Source) -> list[str]:
    names: list[str] = []
    seen: dict[str, int] = {}
    for n in nodes:
        if not n.end_site:
            if n.name in seen:
                raise FormatError(source, f"line {n.line}",
                                  f"joint name {n.name!r} used twice (first at line {seen[n.name]})")
            seen[n.name] = n.line
    for n in nodes:
        if n.end_site:
            base = f"{names[n.parent]}_End"
            name, k = base, 1
            while name in seen:
                k += 1
                name = f"{base}{k}"
            seen[name] = n.line
            names.append(name)
        else:
            names.append(n.name)
    return names


def _parse_motion(lines: list[str], motion_line: int, n_channels: int, source: Source) -> tuple[float, np.ndarray]:
    k = motion_line + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    m = _FRAMES.fullmatch(lines[k].strip()) if k < len(lines) else None
    if m is None:
        raise FormatError(source, f"line {k + 1}", "expected 'Frames: N' after MOTION")
    frames = parse_int(m.group(1), source, f"line {k + 1}", "Frames")
    frames_line = k + 1
    k += 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    m = _FRAME_TIME.fullmatch(lines[k].strip()) if k < len(lines) else None
    if m is None:
        raise FormatError(source, f"line {k + 1}", "expected 'Frame Time: seconds' after Frames")
    frame_time = parse_float(m.group(1), source, f"line {k + 1}", "Frame Time")
    if frame_time <= 0:
        raise FormatError(source, f"line {k + 1}", f"Frame Time must be positive, found {m.group(1)!r}")
    if not math.isfinite(1.0 / frame_time):
        raise FormatError(source, f"line {k + 1}", f"frame time {frame_time!r} is too small")
    first = k + 1
    rows = [i for i in range(first, len(lines)) if lines[i].strip()]
    if len(rows) != frames:
        raise FormatError(source, f"line {frames_line}",
                          f"'Frames: {frames}' but the MOTION section holds {len(rows)} lines of values")
    if frames == 0:
        return frame_time, np.zeros((0, n_channels))
    body = "\n".join(lines[i] for i in rows)
    hint = ""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            values = np.loadtxt(io.StringIO(body), dtype=float, comments=None, ndmin=2)
        ok = values.shape == (frames, n_channels)
    except (ValueError, TypeError, OverflowError) as exc:
        ok, hint = False, str(exc)
    if not ok:
        # numpy names the row (0- or 1-based depending on the error): check there first
        near = [k + d for k in map(int, re.findall(r"at row (\d+)", hint)) for d in (-1, 0, 1)]
        _locate_bad_row(lines, [rows[k] for k in near if 0 <= k < len(rows)], n_channels, source)
        _locate_bad_row(lines, rows, n_channels, source)
        raise FormatError(source, f"line {rows[0] + 1}", "cannot read the MOTION values")
    bad = ~np.isfinite(values)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise FormatError(source, f"line {rows[r] + 1}", f"value {c + 1} is not a finite number")
    return frame_time, values


def _locate_bad_row(lines: list[str], rows: list[int], n_channels: int, source: Source) -> None:
    """Raise the :class:`FormatError` for the first malformed motion line (the slow path)."""
    split = [lines[i].split() for i in rows]
    for i, toks in zip(rows, split):
        if len(toks) != n_channels:
            raise FormatError(source, f"line {i + 1}",
                              f"expected {n_channels} values (the hierarchy's channels), found {len(toks)}")
    for i, toks in zip(rows, split):
        try:
            np.array(toks, dtype=float)
        except (ValueError, OverflowError):
            for c, t in enumerate(toks):
                parse_float(t, source, f"line {i + 1}", f"value {c + 1}", finite=False)
