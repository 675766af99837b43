"""BVH written from a :class:`~mocap.motion.Motion` (:func:`write`, :func:`to_text`); reading is
:mod:`mocap.io.bvh`.

Writing
-------
Default export is Y up, centimetres: a Z-up point (x, y, z) is written (x, z, −y). With ``A_j`` the
world rest orientation of joint ``j`` (the product of the rest rotations down to it), a BVH joint frame
is the skeleton's frame turned back by ``A_j``, so the BVH zero pose is the skeleton's rest pose:

* child OFFSET ``A_parent · offset_j``;
* rotation channels: if every rotation axis ``A_j · a`` of the joint is ±X/±Y/±Z in the output
  frame (always so for skeletons read from BVH), the DOFs are written as native channels in their
  order, negated for negative axes, so BVH → BVH round-trips exactly; a joint with one or two such
  DOFs (a knee, a wrist) gets the missing axes after its own as channels that hold zeros, because
  Blender's importer (and others) take only 0 or 3 rotation channels (``rotations="native"`` writes
  the DOFs alone); :func:`mocap.reparametrize.q_for_skeleton` maps the file back exactly. Otherwise ("baked") the joint's
  rotation ``E_j = A_j · R(q_j) · A_jᵀ`` is written as ``Zrotation Xrotation Yrotation`` Euler angles
  (unwrapped over frames);
* a joint with translation DOFs gets position channels holding its whole translation
  ``A_parent · (offset + Σ t·axis)`` (the REPLACE reading, which is also correct for readers that add
  the OFFSET, because the OFFSET written for such a joint is zero unless it came from a BVH file).

Leaves: a joint without DOFs or children is an ``End Site`` (its name becomes ``<parent>_End`` on
reading: End Sites have no names in BVH), and a rotating leaf (a hand, a toe) gets an ``End Site`` tip
that continues its bone for half the bone's length, so that importers which draw bones from joint to
child (Blender) give it a length; ``leaves="joint"`` writes DOF-less leaves as ``JOINT … CHANNELS 0``.

World joint positions are preserved for any skeleton (the built-in rigs with rest rotations and
arbitrary DOF layouts included); DOF names and limits are not (BVH cannot store them).
"""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import numpy as np

from mocap.atomic import atomic_write_bytes
from mocap.errors import SpecificationError
from mocap.io.axes import resolve_units, resolve_up
from mocap.motion import Motion
from mocap.rotations import euler_from_matrix, matrix_from_axis_angle
from mocap.skeleton import Skeleton

__all__ = ["LEAF_LAYOUTS", "ROTATION_LAYOUTS", "to_text", "write"]

#: ``to_text(rotations=…)``: three channels on every rotating joint, or the skeleton's own DOFs.
ROTATION_LAYOUTS = ("three", "native")
#: ``to_text(leaves=…)``: DOF-less leaves as ``End Site`` (and tips on rotating leaves), or as joints.
LEAF_LAYOUTS = ("end_site", "joint")


def write(motion: Motion, path: str | Path, **options) -> None:
    """Write ``motion`` as BVH (atomically); see :func:`to_text` for the options."""
    atomic_write_bytes(path, to_text(motion, **options).encode("utf-8"))


def _native(axis: np.ndarray, tol: float = 1e-9) -> tuple[int, float] | None:
    """``(index, sign)`` if ``axis`` is ±X, ±Y or ±Z, else None."""
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) <= tol and np.all(np.abs(np.delete(axis, k)) <= tol):
        return k, float(np.sign(axis[k]))
    return None


def _leaf_tip(sk: Skeleton, A: np.ndarray, j: int) -> np.ndarray:
    """Tip of rotating leaf ``j`` from its origin, world rest axes, metres ``(3,)``.

    It continues the bone that ends at the joint for half its length (at least 2 cm): a length for
    the importers that draw a bone from each joint to its child, which would otherwise make a stub.
    """
    k = j
    while k >= 0:
        p = sk.parents[k]
        bone = (A[p] if p >= 0 else np.eye(3)) @ sk.offsets[k]
        if np.linalg.norm(bone) > 1e-6:
            length = max(0.5 * float(np.linalg.norm(bone)), 0.02)
            return bone / np.linalg.norm(bone) * length
        k = p
    return np.array([0.0, 0.0, 0.1])


def _bvh_name(name: str) -> str:
    return re.sub(r"[\s{}]+", "_", name) or "joint"


def _joint_channels(sk: Skeleton, q: np.ndarray, A: np.ndarray, Co: np.ndarray, s: float, j: int,
                    file_offsets: dict, rotations: str) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """Joint ``j``'s OFFSET in output units and its channels ``[(name, (F,) values)]``.

    ``q (F, D)`` the motion, ``A (J, 3, 3)`` the joints' world rest orientations, ``Co`` internal →
    output axes, ``s`` metres per output unit, ``file_offsets`` the OFFSETs a BVH read kept.
    """
    F = q.shape[0]
    p = sk.parents[j]
    Ap = A[p] if p >= 0 else np.eye(3)
    sl = sk.dof_slice(j)
    idx = list(range(sl.start, sl.stop))
    tra = [i for i in idx if not sk.dof_is_rotation[i]]
    rot = [i for i in idx if sk.dof_is_rotation[i]]
    const_out = Co @ Ap @ sk.offsets[j]
    per_dof: dict[int, tuple[str, np.ndarray]] = {}
    pads: list[tuple[str, np.ndarray]] = []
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
                assert x is not None  # native_t: every axis is ±X/±Y/±Z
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
                assert x is not None  # native_r: every axis is ±X/±Y/±Z
                per_dof[i] = ("XYZ"[x[0]] + "rotation", np.rad2deg(x[1] * q[:, i]))
            if rotations == "three":
                # zeros on the axes the joint does not turn about, after its own channels:
                # R(a1, q1)·R(a2, q2)·R(a3, 0) is the joint's rotation exactly
                taken = {x[0] for x in nat if x is not None}
                pads = [("XYZ"[k] + "rotation", np.zeros(F)) for k in range(3) if k not in taken]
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
    return offset, chans + pads


def to_text(motion: Motion, *, units: str | float = "cm", up: str = "Y", precision: int = 6,
            rotations: str = "three", leaves: str = "end_site") -> str:
    """The BVH text of ``motion`` (see the module docstring for how joints are written).

    Parameters
    ----------
    units : output length unit (default centimetres) or metres per unit
    up : ``"Y"`` (default) or ``"Z"``
    precision : decimals of OFFSETs and channel values (degrees, output units)
    rotations : ``"three"`` (default): three rotation channels on every rotating joint, zeros on
        the axes the skeleton does not turn about (what Blender and most importers require);
        ``"native"``: exactly the skeleton's rotation DOFs (1 or 2 channels on hinges), for readers
        that take any channel list (this project's)
    leaves : ``"end_site"`` (default): joints without DOFs or children are written as ``End Site``
        (their names are not kept: BVH End Sites have none) and rotating leaves get an ``End Site``
        tip so that bone-based importers give them a length; ``"joint"``: such leaves stay
        ``JOINT name … CHANNELS 0`` (names kept; Blender makes zero-length stub bones of them)
    """
    if rotations not in ROTATION_LAYOUTS:
        raise SpecificationError(f"rotations must be one of {', '.join(ROTATION_LAYOUTS)}, got {rotations!r}")
    if leaves not in LEAF_LAYOUTS:
        raise SpecificationError(f"leaves must be one of {', '.join(LEAF_LAYOUTS)}, got {leaves!r}")
    _unit_name, s = resolve_units(units)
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
        is_end = (not children[j] and not sk.joint_dofs[j] and sk.parents[j] >= 0
                  and (leaves == "end_site" or sk.joint_names[j] in end_sites))
        offset, chans = _joint_channels(sk, q, A, Co, s, j, file_offsets, rotations)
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
        if leaves == "end_site" and not children[j] and any(d.kind == "rotation" for d in sk.joint_dofs[j]):
            tip = _leaf_tip(sk, A, j) @ Co.T / s
            out.extend([f"{ind}\tEnd Site", f"{ind}\t{{", f"{ind}\t\tOFFSET {' '.join(num(v) for v in tip)}",
                        f"{ind}\t}}"])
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
