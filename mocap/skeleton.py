"""The skeleton hierarchy: a tree of joints with local rest transforms and degrees of freedom.

This is the seed's hierarchical model. Each joint stores the transform of its frame in its parent's
frame (a rest offset and a rest rotation) plus an ordered list of degrees of freedom (rotations about
axes, like BVH channels, and translations). A pose is the vector ``q`` of all DOF values, joint by joint
in topological order, and within a joint in channel order.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from mocap.arrays import frozen_array
from mocap.errors import SpecificationError
from mocap.rotations import nearest_rotations

__all__ = ["ROTATION", "TRANSLATION", "Dof", "Skeleton"]

ROTATION = "rotation"
TRANSLATION = "translation"

#: Rest rotations further than this from orthonormal (max |RᵀR − I|; a rig file's 9 decimals leave ~1e-9)
#: are stored as the nearest rotations: the analytic angle extraction of the transfer is then exact,
#: instead of refining every frame of every joint below them by Gauss–Newton to remove 1e-9 rad.
_ORTHONORMAL = 1e-14


@dataclass(frozen=True)
class Dof:
    """One degree of freedom of a joint.

    Attributes
    ----------
    name : str
        Unique over the skeleton (``"knee_l_flex"``, ``"Hips_Xposition"``).
    kind : str
        ``"rotation"`` (radians, about ``axis`` in the joint frame after the rest rotation and the
        joint's earlier DOFs) or ``"translation"`` (metres, along ``axis`` in the parent frame).
    axis : tuple of 3 floats
        Unit vector.
    lower, upper : float
        Limits (radians or metres); ``-inf``/``inf`` where unbounded.
    """

    name: str
    kind: str
    axis: tuple[float, float, float]
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in (ROTATION, TRANSLATION):
            raise SpecificationError(
                f"DOF {self.name!r}: kind must be 'rotation' or 'translation', got {self.kind!r}"
            )
        axis = np.asarray(self.axis, dtype=float)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)):
            raise SpecificationError(f"DOF {self.name!r}: axis must be 3 finite numbers, got {self.axis!r}")
        norm = float(np.linalg.norm(axis))
        if abs(norm - 1.0) > 1e-6:
            if norm < 1e-9:
                raise SpecificationError(f"DOF {self.name!r}: axis is zero")
            axis = axis / norm
        object.__setattr__(self, "axis", tuple(float(a) for a in axis))
        lo, hi = float(self.lower), float(self.upper)
        if math.isnan(lo) or math.isnan(hi):
            raise SpecificationError(f"DOF {self.name!r}: limits must not be NaN")
        if lo > hi:
            raise SpecificationError(f"DOF {self.name!r}: lower limit {lo} > upper limit {hi}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)


@dataclass(frozen=True, eq=False)
class Skeleton:
    """An immutable joint hierarchy, validated on construction.

    Parameters
    ----------
    joint_names : sequence of str, length J, unique
    parents : sequence of int, length J
        Index of each joint's parent, ``-1`` for the root(s). Joints are in topological order:
        ``parents[j] < j``. Use :meth:`from_parent_names` to build from an unordered list.
    offsets : array (J, 3), metres
        Origin of each joint in its parent's frame (for a root: in the world).
    rest_rotations : array (J, 3, 3) or None
        Orientation of each joint's frame in its parent's frame at rest (identity if None; the
        attribute is always the array). Proper rotations within 1e-6; rounded ones (a file's
        decimals) are stored as the nearest exact rotations.
    joint_dofs : sequence (length J) of sequences of :class:`Dof`
        Each joint's degrees of freedom in the order they are applied.
    name : str
        A label (``"human"``, a file name).
    """

    joint_names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    rest_rotations: np.ndarray
    joint_dofs: tuple[tuple[Dof, ...], ...]
    name: str = "skeleton"
    # derived, filled in __post_init__
    dofs: tuple[Dof, ...] = field(init=False, repr=False)
    dof_joint: np.ndarray = field(init=False, repr=False)
    dof_axis: np.ndarray = field(init=False, repr=False)
    dof_is_rotation: np.ndarray = field(init=False, repr=False)
    lower: np.ndarray = field(init=False, repr=False)
    upper: np.ndarray = field(init=False, repr=False)
    ancestors: np.ndarray = field(init=False, repr=False)

    # Written out (the dataclass keeps it) because the constructor takes ``rest_rotations=None`` for
    # identities, while the attribute is always an array: the generated one would type both alike.
    def __init__(self, joint_names: Sequence[str], parents: npt.ArrayLike, offsets: npt.ArrayLike,
                 rest_rotations: npt.ArrayLike | None, joint_dofs: Sequence[Sequence[Dof]],
                 name: str = "skeleton") -> None:
        set_ = object.__setattr__
        set_(self, "joint_names", joint_names)
        set_(self, "parents", parents)
        set_(self, "offsets", offsets)
        set_(self, "rest_rotations", rest_rotations)
        set_(self, "joint_dofs", joint_dofs)
        set_(self, "name", name)
        self.__post_init__()

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.joint_names)
        n = len(names)
        if n == 0:
            raise SpecificationError("a skeleton needs at least one joint")
        seen: set[str] = set()
        for nm in names:
            if not nm:
                raise SpecificationError("joint names must not be empty")
            if nm in seen:
                raise SpecificationError(f"duplicate joint name {nm!r}")
            seen.add(nm)
        parents = np.array(self.parents, dtype=np.int64).reshape(-1)
        if parents.shape != (n,):
            raise SpecificationError(f"parents has {parents.size} entries for {n} joints")
        for j, p in enumerate(parents):
            if p < -1 or p >= n:
                raise SpecificationError(f"joint {names[j]!r}: unknown parent index {p}")
            if p >= j:
                raise SpecificationError(
                    f"joint {names[j]!r}: parent {names[p]!r} comes after it "
                    "(joints must be in topological order; a cycle cannot be ordered)"
                )
        offsets = np.asarray(self.offsets, dtype=float)
        if offsets.shape != (n, 3):
            raise SpecificationError(f"offsets must have shape ({n}, 3), got {offsets.shape}")
        if not np.all(np.isfinite(offsets)):
            raise SpecificationError("offsets must be finite")
        if self.rest_rotations is None:
            rest = np.broadcast_to(np.eye(3), (n, 3, 3))
        else:
            rest = np.asarray(self.rest_rotations, dtype=float)
            if rest.shape != (n, 3, 3):
                raise SpecificationError(f"rest_rotations must have shape ({n}, 3, 3), got {rest.shape}")
            err = np.abs(np.einsum("jab,jac->jbc", rest, rest) - np.eye(3)).max(initial=0.0)
            if err > 1e-6 or np.any(np.linalg.det(rest) < 0):
                raise SpecificationError("rest_rotations must be proper rotation matrices")
            if err > _ORTHONORMAL:
                rest = nearest_rotations(rest)
        joint_dofs = tuple(tuple(d) for d in self.joint_dofs)
        if len(joint_dofs) != n:
            raise SpecificationError(f"joint_dofs has {len(joint_dofs)} entries for {n} joints")
        dofs: list[Dof] = []
        dof_joint: list[int] = []
        dof_names: set[str] = set()
        for j, jd in enumerate(joint_dofs):
            for d in jd:
                if not isinstance(d, Dof):
                    raise SpecificationError(f"joint {names[j]!r}: DOFs must be Dof instances")
                if d.name in dof_names:
                    raise SpecificationError(f"duplicate DOF name {d.name!r}")
                dof_names.add(d.name)
                dofs.append(d)
                dof_joint.append(j)
        anc = np.zeros((n, n), dtype=bool)
        for j in range(n):
            anc[j, j] = True
            if parents[j] >= 0:
                anc[j] |= anc[parents[j]]
        anc.flags.writeable = False
        set_ = object.__setattr__
        set_(self, "joint_names", names)
        parents.flags.writeable = False
        set_(self, "parents", parents)
        set_(self, "offsets", frozen_array(offsets))
        set_(self, "rest_rotations", frozen_array(rest))
        set_(self, "joint_dofs", joint_dofs)
        set_(self, "dofs", tuple(dofs))
        dj = np.array(dof_joint, dtype=np.int64)
        dj.flags.writeable = False
        set_(self, "dof_joint", dj)
        set_(self, "dof_axis", frozen_array(np.array([d.axis for d in dofs], dtype=float).reshape(-1, 3)))
        rot = np.array([d.kind == ROTATION for d in dofs], dtype=bool)
        rot.flags.writeable = False
        set_(self, "dof_is_rotation", rot)
        set_(self, "lower", frozen_array(np.array([d.lower for d in dofs], dtype=float)))
        set_(self, "upper", frozen_array(np.array([d.upper for d in dofs], dtype=float)))
        set_(self, "ancestors", anc)

    # --- construction -------------------------------------------------------------------------
    @classmethod
    def from_parent_names(
        cls,
        joints: Iterable[tuple[str, str | None, npt.ArrayLike, npt.ArrayLike | None, Sequence[Dof]]],
        *,
        name: str = "skeleton",
    ) -> Skeleton:
        """Build from ``(name, parent_name or None, offset, rest_rotation or None, dofs)`` in any order.

        Sorts the joints topologically; raises :class:`SpecificationError` on unknown parents and cycles.
        """
        rows = list(joints)
        by_name: dict[str, tuple] = {}
        for row in rows:
            if row[0] in by_name:
                raise SpecificationError(f"duplicate joint name {row[0]!r}")
            by_name[row[0]] = row
        for row in rows:
            if row[1] is not None and row[1] not in by_name:
                raise SpecificationError(f"joint {row[0]!r}: unknown parent {row[1]!r}")
        order: list[str] = []
        state: dict[str, int] = {}  # 1 visiting, 2 done

        def visit(nm: str, path: list[str]) -> None:
            if state.get(nm) == 2:
                return
            if state.get(nm) == 1:
                cycle = " -> ".join(path[path.index(nm):] + [nm])
                raise SpecificationError(f"cycle in the joint hierarchy: {cycle}")
            state[nm] = 1
            parent = by_name[nm][1]
            if parent is not None:
                visit(parent, path + [nm])
            state[nm] = 2
            order.append(nm)

        for row in rows:
            visit(row[0], [])
        index = {nm: i for i, nm in enumerate(order)}
        parents = [(-1 if by_name[nm][1] is None else index[by_name[nm][1]]) for nm in order]
        offsets = [by_name[nm][2] for nm in order]
        rest = [np.eye(3) if by_name[nm][3] is None else np.asarray(by_name[nm][3]) for nm in order]
        dofs = [tuple(by_name[nm][4]) for nm in order]
        return cls(tuple(order), np.array(parents), np.array(offsets, dtype=float).reshape(-1, 3),
                   np.array(rest), tuple(dofs), name=name)

    # --- sizes and look-ups ------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)

    @property
    def dof_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dofs)

    def joint_index(self, name: str) -> int:
        """Index of joint ``name``; the error lists the valid names."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise SpecificationError(
                f"skeleton {self.name!r} has no joint {name!r}; joints: {', '.join(self.joint_names)}"
            ) from None

    def dof_index(self, name: str) -> int:
        names = self.dof_names
        if name not in names:
            raise SpecificationError(f"skeleton {self.name!r} has no DOF {name!r}")
        return names.index(name)

    def dof_slice(self, joint: int | str) -> slice:
        """The columns of ``q`` that belong to ``joint``."""
        j = self.joint_index(joint) if isinstance(joint, str) else int(joint)
        idx = np.flatnonzero(self.dof_joint == j)
        if idx.size == 0:
            return slice(0, 0)
        return slice(int(idx[0]), int(idx[-1]) + 1)

    def children(self, joint: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == joint)]

    @property
    def roots(self) -> list[int]:
        return [int(r) for r in np.flatnonzero(self.parents < 0)]

    @property
    def end_effectors(self) -> list[int]:
        """Joints without children (leaves)."""
        has_child = np.zeros(self.n_joints, dtype=bool)
        has_child[self.parents[self.parents >= 0]] = True
        return [int(j) for j in np.flatnonzero(~has_child)]

    def chain(self, joint: int | str, *, start: int | str | None = None) -> list[int]:
        """Joint indices from ``start`` (default: the root) down to ``joint``, both included."""
        j = self.joint_index(joint) if isinstance(joint, str) else int(joint)
        s = None if start is None else (self.joint_index(start) if isinstance(start, str) else int(start))
        path = []
        while j >= 0:
            path.append(j)
            if j == s:
                break
            j = int(self.parents[j])
        if s is not None and path[-1] != s:
            raise SpecificationError(f"{self.joint_names[s]!r} is not an ancestor of the joint")
        return path[::-1]

    def subtree(self, joint: int | str) -> list[int]:
        """``joint`` and all its descendants, in topological order."""
        j = self.joint_index(joint) if isinstance(joint, str) else int(joint)
        return [int(k) for k in np.flatnonzero(self.ancestors[:, j])]

    def bone_lengths(self) -> np.ndarray:
        """Length of each joint's offset from its parent, ``(J,)`` metres (0 for roots)."""
        lengths = np.linalg.norm(self.offsets, axis=1)
        lengths[self.parents < 0] = 0.0
        return lengths

    # --- derived skeletons ---------------------------------------------------------------------
    def with_offsets(self, offsets: np.ndarray, *, name: str | None = None) -> Skeleton:
        return Skeleton(self.joint_names, self.parents, offsets, self.rest_rotations, self.joint_dofs,
                        name=self.name if name is None else name)

    def scaled(self, factors: float | np.ndarray) -> Skeleton:
        """Scale each joint's offset from its parent by ``factors`` (scalar or ``(J,)``).

        A factor scales the segment that *ends* at that joint (the offset of the joint in its
        parent's frame). Root offsets are scaled too, so a uniform factor scales the whole figure.
        Translation limits are scaled with a uniform factor only.
        """
        f = np.broadcast_to(np.asarray(factors, dtype=float), (self.n_joints,))
        if np.any(f <= 0):
            raise SpecificationError("scale factors must be positive")
        sk = self.with_offsets(self.offsets * f[:, None])
        if np.ptp(f) == 0 and f[0] != 1.0:
            jd = tuple(
                tuple(replace(d, lower=d.lower * f[0], upper=d.upper * f[0]) if d.kind == TRANSLATION else d
                      for d in dofs)
                for dofs in self.joint_dofs
            )
            sk = Skeleton(self.joint_names, self.parents, sk.offsets, self.rest_rotations, jd, name=self.name)
        return sk

    def zero_pose(self, frames: int = 1) -> np.ndarray:
        """``q (frames, D)`` of zeros, clipped into the limits (a DOF whose range excludes 0 sits at its bound)."""
        return np.broadcast_to(np.clip(0.0, self.lower, self.upper), (frames, self.n_dofs)).copy()

    def clip_to_limits(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def limit_violations(self, q: np.ndarray, *, tol: float = 1e-9) -> int:
        """Number of ``q`` entries outside ``[lower - tol, upper + tol]``."""
        q = np.asarray(q, dtype=float)
        return int(np.count_nonzero((q < self.lower - tol) | (q > self.upper + tol)))
