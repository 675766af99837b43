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
Default export is Y up, centimetres: a Z-up point (x, y, z) is written (x, z, −y). With ``A_j`` the
world rest orientation of joint ``j`` (the product of the rest rotations down to it), a BVH joint frame
is the skeleton's frame turned back by ``A_j``, so the BVH zero pose is the skeleton's rest pose:

* child OFFSET ``A_parent · offset_j``;
* rotation channels: if every rotation axis ``A_j · a`` of the joint is ±X/±Y/±Z in the output
  frame (always so for skeletons read from BVH), the DOFs are written as native channels in their
  order, negated for negative axes, so BVH → BVH round-trips exactly; otherwise ("baked") the joint's
  rotation ``E_j = A_j · R(q_j) · A_jᵀ`` is written as ``Zrotation Xrotation Yrotation`` Euler angles
  (unwrapped over frames);
* a joint with translation DOFs gets position channels holding its whole translation
  ``A_parent · (offset + Σ t·axis)`` (the REPLACE reading, which is also correct for readers that add
  the OFFSET, because the OFFSET written for such a joint is zero unless it came from a BVH file).

World joint positions are preserved for any skeleton (the built-in rigs with rest rotations and
arbitrary DOF layouts included); DOF names and limits are not (BVH cannot store them).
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

from mocap.atomic import atomic_write_bytes
from mocap.errors import FormatError, SpecificationError
from mocap.io.axes import resolve_units, resolve_up
from mocap.io.textfile import Source, decode_text, parse_float, parse_int, read_source
from mocap.motion import Motion
from mocap.rotations import AXIS_VECTORS, euler_from_matrix, matrix_from_axis_angle
from mocap.skeleton import ROTATION, TRANSLATION, Dof, Skeleton

__all__ = ["read", "parse", "write", "to_text", "ROOT_OFFSET_MODES", "BVH_CHANNELS"]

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
    guess = None
    if fixed_units is None:
        unit_name, guess = _guess_units(size)
        scale = resolve_units(unit_name)[1]
    else:
        unit_name, scale = fixed_units

    names = _joint_names(nodes, source)
    parents = np.array([n.parent for n in nodes], dtype=np.int64)
    offsets = np.zeros((len(nodes), 3))
    joint_dofs: list[tuple[Dof, ...]] = []
    replaced: dict[str, tuple[float, float, float]] = {}
    rot_cols: list[int] = []
    col = 0
    for j, n in enumerate(nodes):
        o = C @ (np.asarray(n.offset, dtype=float) * scale)
        has_position = any(_CHANNEL[c.upper()][1] == TRANSLATION for c in n.channels)
        if has_position and root_offset == "replace":
            replaced[names[j]] = tuple(float(v) for v in o)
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
        "rest_size": size,
        "frame_time": frame_time,
        "bvh_end_sites": tuple(names[j] for j, n in enumerate(nodes) if n.end_site),
        "bvh_offsets": replaced,
        "bvh_root_offset": root_offset,
    }
    return Motion(skeleton, q, rate, meta)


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
    for ln, line in enumerate(lines, 1):
        toks.extend((t, ln) for t in _TOKEN.findall(line))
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
            chans = []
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


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def write(motion: Motion, path: str | Path, **options) -> None:
    """Write ``motion`` as BVH (atomically); see :func:`to_text` for the options."""
    atomic_write_bytes(path, to_text(motion, **options).encode("utf-8"))


def _native(axis: np.ndarray, tol: float = 1e-9) -> tuple[int, float] | None:
    """``(index, sign)`` if ``axis`` is ±X, ±Y or ±Z, else None."""
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) <= tol and np.all(np.abs(np.delete(axis, k)) <= tol):
        return k, float(np.sign(axis[k]))
    return None


def _bvh_name(name: str) -> str:
    return re.sub(r"[\s{}]+", "_", name) or "joint"


def to_text(motion: Motion, *, units: str | float = "cm", up: str = "Y", precision: int = 6) -> str:
    """The BVH text of ``motion`` (see the module docstring for how joints are written).

    Parameters
    ----------
    units : output length unit (default centimetres) or metres per unit
    up : ``"Y"`` (default) or ``"Z"``
    precision : decimals of OFFSETs and channel values (degrees, output units)
    """
    unit_name, s = resolve_units(units)
    _, C = resolve_up(up)
    Co = C.T  # internal (Z up) -> output axes
    sk = motion.skeleton
    q = np.asarray(motion.q, dtype=float)
    F, J = q.shape[0], sk.n_joints
    meta = motion.meta or {}
    end_sites = set(meta.get("bvh_end_sites", ()))
    file_offsets = meta.get("bvh_offsets", {}) or {}

    A = np.empty((J, 3, 3))  # world rest orientation of each joint frame
    for j in range(J):
        p = sk.parents[j]
        A[j] = (A[p] if p >= 0 else np.eye(3)) @ sk.rest_rotations[j]
    children = [sk.children(j) for j in range(J)]
    used: set[str] = set()
    names = []
    for nm in sk.joint_names:
        b = _bvh_name(nm)
        while b in used:
            b += "_"
        used.add(b)
        names.append(b)

    def joint_channels(j: int) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
        """(OFFSET in output units, [(channel name, (F,) values)])."""
        p = sk.parents[j]
        Ap = A[p] if p >= 0 else np.eye(3)
        sl = sk.dof_slice(j)
        idx = list(range(sl.start, sl.stop))
        tra = [i for i in idx if not sk.dof_is_rotation[i]]
        rot = [i for i in idx if sk.dof_is_rotation[i]]
        const_out = Co @ Ap @ sk.offsets[j]
        per_dof: dict[int, tuple[str, np.ndarray]] = {}
        pos_list: list[tuple[str, np.ndarray]] = []
        rot_list: list[tuple[str, np.ndarray]] = []
        native_t = native_r = True
        if tra:
            axes = [Co @ Ap @ sk.dof_axis[i] for i in tra]
            full = np.broadcast_to(const_out, (F, 3)).copy()
            for i, a in zip(tra, axes):
                full += q[:, i, None] * a
            full /= s
            nat = [_native(a) for a in axes]
            covered = {x[0] for x in nat if x is not None}
            native_t = (all(x is not None for x in nat) and len(covered) == len(nat)
                        and all(abs(const_out[k]) <= 1e-12 for k in range(3) if k not in covered))
            if native_t:
                for i, x in zip(tra, nat):
                    per_dof[i] = ("XYZ"[x[0]] + "position", full[:, x[0]])
            else:
                pos_list = [(f"{a}position", full[:, k]) for k, a in enumerate("XYZ")]
            fo = file_offsets.get(sk.joint_names[j])
            offset = (Co @ np.asarray(fo, dtype=float) / s) if fo is not None else np.zeros(3)
        else:
            offset = const_out / s
        if rot:
            axes = [Co @ A[j] @ sk.dof_axis[i] for i in rot]
            nat = [_native(a) for a in axes]
            native_r = all(x is not None for x in nat) and len({x[0] for x in nat if x}) == len(nat)
            if native_r:
                for i, x in zip(rot, nat):
                    per_dof[i] = ("XYZ"[x[0]] + "rotation", np.rad2deg(x[1] * q[:, i]))
            else:
                M = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
                for i in rot:
                    M = M @ matrix_from_axis_angle(sk.dof_axis[i], q[:, i])
                B = Co @ A[j]
                E = B @ M @ B.T
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # scipy's gimbal-lock warning: the matrix is still exact
                    ang = euler_from_matrix("ZXY", E) if F else np.zeros((0, 3))
                ang = np.rad2deg(np.unwrap(ang, axis=0)) if F else ang
                rot_list = [("Zrotation", ang[:, 0]), ("Xrotation", ang[:, 1]), ("Yrotation", ang[:, 2])]
        if native_t and native_r:
            chans = [per_dof[i] for i in idx]
        else:
            chans = (pos_list or [per_dof[i] for i in tra]) + (rot_list or [per_dof[i] for i in rot])
        return offset, chans

    fmt = f"{{:.{int(precision)}f}}"

    def num(v: float) -> str:
        t = fmt.format(v)
        return t[1:] if t.startswith("-") and float(t) == 0.0 else t

    out: list[str] = ["HIERARCHY"]
    columns: list[np.ndarray] = []
    todo: list[tuple[int, int, bool]] = [(r, 0, False) for r in reversed(sk.roots)]
    while todo:
        j, depth, closing = todo.pop()
        ind = "\t" * depth
        if closing:
            out.append(f"{ind}}}")
            continue
        is_end = (sk.joint_names[j] in end_sites and not children[j] and not sk.joint_dofs[j]
                  and sk.parents[j] >= 0)
        offset, chans = joint_channels(j)
        if is_end:
            out.append(f"{ind}End Site")
        else:
            out.append(f"{ind}{'ROOT' if sk.parents[j] < 0 else 'JOINT'} {names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {' '.join(num(v) for v in offset)}")
        if not is_end:
            out.append(f"{ind}\tCHANNELS {len(chans)}" + "".join(f" {c}" for c, _ in chans))
            columns.extend(v for _, v in chans)
        todo.append((j, depth, True))
        todo.extend((c, depth + 1, False) for c in reversed(children[j]))
    out.append("MOTION")
    out.append(f"Frames: {F}")
    out.append(f"Frame Time: {1.0 / motion.rate:.10g}")
    values = np.stack(columns, axis=1) if columns else np.zeros((F, 0))
    values = np.round(values, int(precision)) + 0.0  # + 0.0 turns -0.0 into 0.0
    buf = io.StringIO()
    if F and values.shape[1]:
        np.savetxt(buf, values, fmt=f"%.{int(precision)}f", delimiter=" ")
    body = buf.getvalue()
    return "\n".join(out) + "\n" + body
