"""A CasADi marker model parameterised by segment scales and marker offsets, and its joint solver.

The model of one frame is the project's joint transform (``docs/CONVENTIONS.md``) with two kinds of
extra unknowns::

    parent_T_joint = Translate(scale[g(j)] · offset₀[j] + Σ translation DOFs) · R_rest · R(axis₁, q₁) · …
    marker_world[m] = world_T_joint[joint[m]] @ offset[m]

``scale (S,)`` holds one factor per *length parameter*: every non-root joint whose template offset is
not zero has one (the segment that ends at that joint — :meth:`mocap.Skeleton.scaled`'s convention);
the offset keeps its direction. ``offset (3, M)`` are the markers' positions in their joint frames.
The forward kinematics is :func:`retarget.ik.symbolic.marker_positions_sx` (the IK's graph, which takes the
offsets as symbols); this module only makes the joint offsets a function of the scales.

Named CasADi functions (input and output names equal the Python names)::

    markers(q, scale, offset) -> (positions)                       positions (3, M) metres
    frame_jacobian(q, scale, offset) -> (positions, jacobian)      jacobian (3M, D + S + 3M)
    joints(q, scale) -> (origins)                                  origins (3, J) metres

The joint problem over ``K`` frames (see :mod:`retarget.calibration` for the objective) has an arrow-shaped
Hessian: every frame's pose couples only to the shared shape parameters ``θ = (scale, offset)``.
:func:`solve_joint` is a bounded Levenberg–Marquardt (Gauss–Newton) solver that eliminates the poses by
a Schur complement each iteration, as bundle adjustment does; :func:`solve_joint_ipopt` hands the same
objective to IPOPT through ``casadi.nlpsol`` (exact Hessian; a reference for small ``K`` — building the
SX Hessian takes ~20 s at ``K = 30`` on two cores, where the Schur solver is done in a few seconds).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from threadpoolctl import threadpool_limits

from mocap.kinematics import rest_transforms
from mocap.markers import MarkerSet
from mocap.skeleton import Skeleton
from retarget.ik.symbolic import forward_kinematics_sx, marker_positions_sx

__all__ = ["CalibrationModel", "mirror_joint_name", "parameter_sd", "shape_information", "single_threaded_blas"]

_EPS_LEN = 1e-6  # offsets shorter than this (m) are not segments


def mirror_joint_name(name: str) -> str | None:
    """The left/right counterpart of a joint name (``knee_l`` ↔ ``knee_r``, ``LeftArm`` ↔ ``RightArm``)."""
    for a, b in (("_l", "_r"), ("_L", "_R"), (".L", ".R"), (".l", ".r")):
        if name.endswith(a):
            return name[: -len(a)] + b
        if name.endswith(b):
            return name[: -len(b)] + a
    for a, b in (("Left", "Right"), ("left", "right"), ("l_", "r_"), ("L_", "R_")):
        if name.startswith(a):
            return b + name[len(a):]
        if name.startswith(b):
            return a + name[len(b):]
    return None


@dataclass(frozen=True, eq=False)
class CalibrationModel:
    """Marker positions of one frame as a function of the pose, the length scales and the marker offsets.

    Parameters
    ----------
    skeleton : Skeleton
        The template (nominal) skeleton; scales multiply its offsets.
    marker_set : MarkerSet
        Which joint each marker rides on (its offsets are the nominal placements, not used here).

    Attributes
    ----------
    length_joints : ndarray (S,) int
        The joint whose offset each scale factor multiplies.
    markers, frame_jacobian, joints : casadi.Function
        See the module docstring.
    """

    skeleton: Skeleton
    marker_set: MarkerSet
    length_joints: np.ndarray = field(init=False)
    markers: ca.Function = field(init=False, repr=False)
    frame_jacobian: ca.Function = field(init=False, repr=False)
    joints: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        sk = self.skeleton
        if self.marker_set.skeleton is not sk:
            object.__setattr__(self, "marker_set", self.marker_set.on_skeleton(sk))
        lengths = np.linalg.norm(sk.offsets, axis=1)
        lj = np.array([j for j in range(sk.n_joints) if sk.parents[j] >= 0 and lengths[j] > _EPS_LEN],
                      dtype=np.int64)
        lj.flags.writeable = False
        object.__setattr__(self, "length_joints", lj)
        q = ca.SX.sym("q", sk.n_dofs)
        scale = ca.SX.sym("scale", len(lj))
        offset = ca.SX.sym("offset", 3, self.marker_set.n_markers)
        joint_offsets = self.joint_offsets_sx(scale)
        positions = marker_positions_sx(self.marker_set, q, joint_offsets, offset)
        z = ca.vertcat(q, scale, ca.vec(offset))
        jacobian = ca.jacobian(ca.vec(positions), z)  # rows marker-major: 3m + c
        origins = forward_kinematics_sx(sk, q, joint_offsets)[1]  # (rotations, origins, …)
        set_ = object.__setattr__
        set_(self, "markers", ca.Function("markers", [q, scale, offset], [positions],
                                          ["q", "scale", "offset"], ["positions"]))
        set_(self, "frame_jacobian", ca.Function("frame_jacobian", [q, scale, offset], [positions, jacobian],
                                                 ["q", "scale", "offset"], ["positions", "jacobian"]))
        set_(self, "joints", ca.Function("joints", [q, scale], [ca.horzcat(*origins)], ["q", "scale"],
                                         ["origins"]))

    def joint_offsets_sx(self, scale: ca.SX) -> ca.SX:
        """``(3, J)`` joint offsets as SX: template offsets, the scaled ones times their factor."""
        sk = self.skeleton
        index = {int(j): k for k, j in enumerate(self.length_joints)}
        cols = []
        for j in range(sk.n_joints):
            off = ca.SX(ca.DM(sk.offsets[j]))
            cols.append(scale[index[j]] * off if j in index else off)
        return ca.horzcat(*cols)

    # --- sizes and linear maps ---------------------------------------------------------------------
    @property
    def n_scales(self) -> int:
        return int(self.length_joints.size)

    @property
    def n_shape(self) -> int:
        """Number of shape parameters ``P = S + 3M``."""
        return self.n_scales + 3 * self.marker_set.n_markers

    @property
    def length_names(self) -> tuple[str, ...]:
        """Name of each length parameter: the joint at the distal end of the segment."""
        return tuple(self.skeleton.joint_names[j] for j in self.length_joints)

    def nominal_lengths(self) -> np.ndarray:
        """``(S,)`` metres: the template's segment lengths."""
        return np.linalg.norm(self.skeleton.offsets[self.length_joints], axis=1)

    def joint_scales(self, scale: np.ndarray) -> np.ndarray:
        """Per-joint offset factors ``(J,)`` from the scale vector ``(S,)`` (1 for roots and fixed joints)."""
        f = np.ones(self.skeleton.n_joints)
        f[self.length_joints] = np.asarray(scale, dtype=float)
        return f

    def scaled_skeleton(self, scale: np.ndarray, *, name: str | None = None) -> Skeleton:
        """The template with each length parameter applied (directions kept)."""
        sk = self.skeleton
        return sk.with_offsets(sk.offsets * self.joint_scales(scale)[:, None], name=name)

    def body_scale_matrix(self) -> np.ndarray:
        """``B (J, S)``: body scale of joint frame j = ``B[j] @ scale``.

        A body's scale is the mean scale of the segments that leave it (its children's offsets); a body
        without scaled children (a hand, a head, a toe) takes the scale of the segment that reaches it,
        and failing that of its nearest scaled ancestor. Every row sums to 1.
        """
        sk = self.skeleton
        index = {int(j): k for k, j in enumerate(self.length_joints)}
        B = np.zeros((sk.n_joints, self.n_scales))
        for j in range(sk.n_joints):
            kids = [c for c in sk.children(j) if c in index]
            if kids:
                for c in kids:
                    B[j, index[c]] += 1.0 / len(kids)
                continue
            a = j
            while a >= 0 and a not in index:
                a = int(sk.parents[a])
            if a >= 0:
                B[j, index[a]] = 1.0
        if self.n_scales:
            empty = B.sum(axis=1) == 0
            B[empty] = 1.0 / self.n_scales  # a root without scaled children: the mean scale
        return B

    def symmetric_pairs(self) -> list[tuple[int, int]]:
        """Pairs of scale indices ``(left, right)`` of mirrored segments (by joint name)."""
        names = self.length_names
        out = []
        for i, nm in enumerate(names):
            other = mirror_joint_name(nm)
            if other is not None and other in names:
                k = names.index(other)
                if i < k:
                    out.append((i, k))
        return out

    def chain_pairs(self, *, min_cos: float = 0.95) -> list[tuple[int, int]]:
        """Pairs of scale indices ``(segment, next segment)`` that continue each other in a chain.

        Segment ``j`` (the offset of joint ``j``) and the segment of its parent ``p`` form a pair when
        both are scaled and their template offsets point the same way (cosine above ``min_cos`` after
        expressing ``j``'s offset in ``p``'s parent frame at rest): a spine of several pieces, an upper arm
        after a clavicle, a forearm split at a pronation joint. Where the markers do not tell such
        pieces apart (a joint that slides along its own axis, a segment without markers), a prior tying
        their scales picks proportional scaling.
        """
        sk = self.skeleton
        index = {int(j): k for k, j in enumerate(self.length_joints)}
        out = []
        for j, k in index.items():
            p = int(sk.parents[j])
            if p not in index:
                continue
            a = sk.rest_rotations[p] @ sk.offsets[j]  # child offset in p's parent frame (rest pose)
            b = sk.offsets[p]
            c = float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
            if c > min_cos:
                out.append((k, index[p]))
        return out

    def coupled_dofs(self, *, min_cos: float = 0.975) -> list[tuple[int, int, float]]:
        """DOF pairs ``(i, k, sign)`` of consecutive, nearly redundant ball joints (a multi-piece spine).

        Joint ``j`` and its parent ``p`` qualify when both have at least two rotation DOFs, ``p`` is not
        a root, and ``j``'s offset continues ``p``'s (cosine above ``min_cos``); their DOFs whose world
        axes at rest are parallel (``sign`` +1) or antiparallel (−1) are paired. A prior on
        ``q_i − sign·q_k`` lets a chain such as spine_lower/mid/upper, neck, head bend as a whole while
        refusing zig-zags that the few markers on it cannot rule out.
        """
        sk = self.skeleton
        T = rest_transforms(sk)
        out = []
        for j in range(sk.n_joints):
            p = int(sk.parents[j])
            if p < 0 or sk.parents[p] < 0:
                continue
            rj = [i for i in range(*sk.dof_slice(j).indices(sk.n_dofs)) if sk.dof_is_rotation[i]]
            rp = [i for i in range(*sk.dof_slice(p).indices(sk.n_dofs)) if sk.dof_is_rotation[i]]
            if len(rj) < 2 or len(rp) < 2:
                continue
            a = sk.rest_rotations[p] @ sk.offsets[j]
            b = sk.offsets[p]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            if na < 1e-9 or nb < 1e-9 or float(a @ b) / (na * nb) < min_cos:
                continue
            for i in rj:
                wi = T[j, :3, :3] @ sk.dof_axis[i]
                for k in rp:
                    c = float(wi @ (T[p, :3, :3] @ sk.dof_axis[k]))
                    if abs(c) > min_cos:
                        out.append((i, k, 1.0 if c > 0 else -1.0))
        return out

    def marker_positions(self, q: np.ndarray, scale: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Numeric evaluation: ``q (F, D)``, ``scale (S,)``, ``offsets (M, 3)`` -> ``(F, M, 3)`` metres."""
        q = np.atleast_2d(np.asarray(q, float))
        F = q.shape[0]
        out = self.markers.map(F)(q.T, np.repeat(np.asarray(scale, float)[:, None], F, 1),
                                  np.tile(np.asarray(offsets, float).T, (1, F)))
        return np.asarray(out).reshape(3, F, -1).transpose(1, 2, 0)

    def jacobians(self, q: np.ndarray, scale: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``positions (F, M, 3)`` and ``jacobian (F, 3M, D + S + 3M)`` (rows marker-major)."""
        x, nonzeros, rows, cols = self._evaluate_jacobian(q, scale, offsets)
        F = x.shape[0]
        # Scatter the nonzeros through the fixed sparsity: a dense DM -> numpy copy is ~8x slower.
        n = self.skeleton.n_dofs + self.n_shape
        dense = np.zeros((3 * self.marker_set.n_markers, F * n))
        dense[rows, cols] = nonzeros
        return x, np.ascontiguousarray(dense.reshape(-1, F, n).transpose(1, 0, 2))

    def jacobian_blocks(self, q: np.ndarray, scale: np.ndarray,
                        offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``positions (F, M, 3)`` and the nonzero blocks of :meth:`jacobians`: ``J_q (F, 3M, D)``,
        ``J_scale (F, 3M, S)`` and ``J_offset (F, M, 3, 3)`` (marker m's rows by its own offset: a
        marker moves with no other marker's offset). Scattered straight from the nonzeros, without
        the dense ``(F, 3M, D + S + 3M)`` array, two thirds of which are those zeros."""
        x, nonzeros, rows, cols = self._evaluate_jacobian(q, scale, offsets)
        F = x.shape[0]
        D, S, M = self.skeleton.n_dofs, self.n_scales, self.marker_set.n_markers
        targets = self._block_targets(F, rows, cols)
        Jq, Js, Jo = np.zeros((F, 3 * M, D)), np.zeros((F, 3 * M, S)), np.zeros((F, M, 3, 3))
        for out, (where, flat) in zip((Jq, Js, Jo), targets):
            out.reshape(-1)[flat] = nonzeros[where]
        return x, Jq, Js, Jo

    def _evaluate_jacobian(self, q: np.ndarray, scale: np.ndarray,
                           offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``positions (F, M, 3)`` (a copy), the Jacobian's nonzeros (the bound array: read it before the
        next call) and their rows and columns in the mapped ``(3M, F·n)`` Jacobian."""
        q = np.atleast_2d(np.asarray(q, float))
        ev, arrays, rows, cols = self._mapped_jacobian(q.shape[0])
        q_in, scale_in, offset_in, x, nonzeros = arrays
        # CasADi reads and writes these arrays in place (column-major (D, F) is row-major (F, D)):
        # no DM conversions, which took a third of the time of a call
        q_in[:] = q
        scale_in[:] = np.asarray(scale, float)[None]
        offset_in[:] = np.asarray(offsets, float)[None]
        ev()
        return x.copy(), nonzeros, rows, cols

    def _block_targets(self, frames: int, rows: np.ndarray, cols: np.ndarray):
        """For each block of :meth:`jacobian_blocks`, (which nonzeros, their flat index in it); cached."""
        cache = self.__dict__.setdefault("_block_target_cache", {})
        if frames not in cache:
            D, S, M = self.skeleton.n_dofs, self.n_scales, self.marker_set.n_markers
            n = D + S + 3 * M
            f, c = cols // n, cols % n
            in_q, in_s = c < D, (c >= D) & (c < D + S)
            in_o = c >= D + S
            o = c - D - S
            if np.any(in_o & (o // 3 != rows // 3)):
                raise AssertionError("a marker's position depends on another marker's offset")
            cache[frames] = (
                (np.flatnonzero(in_q), ((f * 3 * M + rows) * D + c)[in_q]),
                (np.flatnonzero(in_s), ((f * 3 * M + rows) * S + (c - D))[in_s]),
                (np.flatnonzero(in_o), (((f * M + rows // 3) * 3 + rows % 3) * 3 + o % 3)[in_o]),
            )
        return cache[frames]

    def _mapped_jacobian(self, frames: int):
        """The Jacobian mapped over ``frames``, bound to arrays it evaluates in place (cached per count)."""
        cache = self.__dict__.setdefault("_jacobian_cache", {})
        if frames not in cache:
            f = self.frame_jacobian.map(frames)
            rows, cols = f.sparsity_out(1).get_triplet()
            D, S, M = self.skeleton.n_dofs, self.n_scales, self.marker_set.n_markers
            arrays = (np.zeros((frames, D)), np.zeros((frames, S)), np.zeros((frames, M, 3)),
                      np.zeros((frames, M, 3)), np.zeros(f.sparsity_out(1).nnz()))
            buf, ev = f.buffer()
            for i, arr in enumerate(arrays[:3]):
                buf.set_arg(i, memoryview(arr))  # type: ignore[arg-type, call-arg]  # the memoryview typemap gives the size
            for i, arr in enumerate(arrays[3:]):
                buf.set_res(i, memoryview(arr))  # type: ignore[arg-type, call-arg]  # (as in retarget.ik.lm_kernel)
            # the buffer holds raw pointers into the arrays: both are kept together
            cache[frames] = (ev, arrays, np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64), buf)
        return cache[frames][:4]


# --- what the data determine ---------------------------------------------------------------------
def shape_information(model: CalibrationModel, y: np.ndarray, w: np.ndarray, q: np.ndarray,
                      theta: np.ndarray, *, eps: float = 1e-9, posture: np.ndarray | None = None) -> np.ndarray:
    """Gauss–Newton information ``(P, P)`` of the *data* term about θ, the poses profiled out.

    ``y (K, M, 3)``, ``w (K, M)`` as in :class:`JointProblem`; residuals in metres (no σ), so
    ``σ² · inv(information)`` is the covariance of θ for marker noise σ. ``eps`` regularises DOFs no
    marker sees (they do not couple to θ). ``posture (K, D, D)``, the posture prior's Hessian in the
    same units (times σ²), adds what a stated reference posture tells about the poses (it pins the
    poses' gauge freedoms, and with them the offsets that only those freedoms left open).
    """
    S, M = model.n_scales, model.marker_set.n_markers
    D = model.skeleton.n_dofs
    _, J = model.jacobians(q, theta[:S], theta[S:].reshape(M, 3))
    J *= np.sqrt(np.repeat(w, 3, axis=1))[..., None]
    with single_threaded_blas():
        return _schur_information(J, D, eps, posture)


def _schur_information(J: np.ndarray, D: int, eps: float, posture: np.ndarray | None = None) -> np.ndarray:
    Jq, Jt = np.ascontiguousarray(J[..., :D]), np.ascontiguousarray(J[..., D:])
    JqT = Jq.transpose(0, 2, 1)
    H_qq = JqT @ Jq + eps * np.eye(D)
    if posture is not None:
        H_qq += posture
    H_qt = JqT @ Jt
    P = Jt.shape[-1]
    Jt2 = Jt.reshape(-1, P)
    info = Jt2.T @ Jt2 - H_qt.reshape(-1, P).T @ np.linalg.solve(H_qq, H_qt).reshape(-1, P)
    return 0.5 * (info + info.T)


def parameter_sd(information: np.ndarray, sigma: float) -> np.ndarray:
    """Marginal standard deviations ``(P,)`` from an information matrix (``inf`` along null directions)."""
    lam, V = np.linalg.eigh(information)
    top = float(lam.max(initial=0.0))
    floor = max(top, 1e-300) * 1e-12
    inv_lam = np.where(lam > floor, 1.0 / np.maximum(lam, floor), 1.0 / floor)
    var = (V ** 2) @ inv_lam
    sd = sigma * np.sqrt(np.clip(var, 0.0, None))
    # a direction the data do not see at all (eigenvalue under the floor) makes its parameters undetermined
    null = (V[:, lam <= floor] ** 2).sum(axis=1) > 1e-3
    sd[null] = np.inf
    return sd


# --- the joint problem ---------------------------------------------------------------------------


def single_threaded_blas() -> threadpool_limits:
    """A context in which numpy's BLAS runs on one thread (``threadpoolctl``, which knows every BLAS
    build numpy and scipy ship; the limit holds for the whole process while the block runs).

    The normal equations are many small products (51 × 123 by 123 × 146 per frame); OpenBLAS threads
    them, and on a loaded two-core machine that made an iteration 4–8× slower (measured 0.29 s vs
    0.066 s for one frame batch at K = 60).
    """
    return threadpool_limits(limits=1, user_api="blas")
