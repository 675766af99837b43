"""Triangle meshes as numpy arrays: sphere, capsule, cylinder, box, plane, arrow, and ground-grid lines.

A :class:`Mesh` is a frozen specification (read-only arrays); the renderer uploads it once and draws it
under any number of instance transforms. Outward faces wind counter-clockwise seen from outside.

Capsules carry a per-vertex ``ends`` flag (0 for the lower hemisphere, 1 for the upper one): the shader
adds ``extend * ends`` along the local Z axis, so *one* capsule mesh draws bones of every length with
round, undistorted caps (a non-uniform scale would squash them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocap.arrays import frozen_array

__all__ = [
    "Mesh",
    "arrow",
    "box",
    "capsule",
    "cylinder",
    "grid_lines",
    "merge",
    "plane",
    "sphere",
]


def _readonly(a: np.ndarray, dtype: type, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    return frozen_array(a, dtype, shape=("N", *shape_tail), what=f"Mesh.{name}")


@dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh (compared and hashed by identity: one mesh = one GPU upload).

    Attributes
    ----------
    positions : ndarray (V, 3) float32, metres, in the mesh's own frame
    normals : ndarray (V, 3) float32, unit length
    indices : ndarray (T, 3) uint32, counter-clockwise seen from outside
    ends : ndarray (V,) float32, 0 or 1; how much of the instance's ``extend`` moves the vertex along +Z
    name : str, for statistics and error messages
    """

    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    ends: np.ndarray | None = None
    name: str = "mesh"

    def __post_init__(self) -> None:
        pos = _readonly(self.positions, np.float32, (3,), "positions")
        nrm = _readonly(self.normals, np.float32, (3,), "normals")
        idx = _readonly(self.indices, np.uint32, (3,), "indices")
        ends = np.zeros(len(pos), np.float32) if self.ends is None else np.array(self.ends, np.float32)
        if nrm.shape != pos.shape or ends.shape != (len(pos),):
            raise ValueError(f"Mesh {self.name!r}: positions {pos.shape}, normals {nrm.shape} and "
                             f"ends {ends.shape} must describe the same vertices")
        if idx.size and int(idx.max()) >= len(pos):
            raise ValueError(f"Mesh {self.name!r}: index {int(idx.max())} >= {len(pos)} vertices")
        ends.flags.writeable = False
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "normals", nrm)
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "ends", ends)

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.indices.shape[0])

    @property
    def bounding_radius(self) -> float:
        """Largest distance of a vertex from the mesh origin (``extend`` not included), metres."""
        return float(np.linalg.norm(self.positions, axis=1).max(initial=0.0))

    def transformed(self, m: np.ndarray, name: str | None = None) -> Mesh:
        """This mesh with its vertices moved by ``m (4, 4)`` (normals by its inverse transpose)."""
        m = np.asarray(m, dtype=float)
        pos = self.positions @ m[:3, :3].T + m[:3, 3]
        nrm = self.normals @ np.linalg.inv(m[:3, :3])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return Mesh(pos, nrm, self.indices, self.ends, name=name or self.name)

    def vertex_data(self) -> np.ndarray:
        """Interleaved ``(V, 7)`` float32: position, normal, end flag (the layout the renderer uploads)."""
        assert self.ends is not None  # __post_init__ fills in the zeros
        return np.hstack([self.positions, self.normals, self.ends[:, None]]).astype(np.float32)


def _grid_indices(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Two triangles per cell of a ``rows x cols`` vertex grid (row-major), counter-clockwise."""
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (r * cols + c).ravel() + offset
    b, d = a + 1, a + cols
    e = d + 1
    return np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, e], 1)])


def _drop_degenerate(pos: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Triangles of ``idx`` with non-zero area (UV spheres have zero-area ones at the poles)."""
    a, b, c = pos[idx[:, 0]], pos[idx[:, 1]], pos[idx[:, 2]]
    return idx[np.linalg.norm(np.cross(b - a, c - a), axis=1) > 1e-12]


def _lat_long(n_lat: int, n_lon: int, lats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit-sphere points on rings at polar angles ``lats`` (0 = +Z), ``n_lon + 1`` per ring (seam)."""
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon + 1)
    th, ph = np.meshgrid(lats, lon, indexing="ij")
    p = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1).reshape(-1, 3)
    return p, p.copy()


def sphere(radius: float = 1.0, *, n_lat: int = 12, n_lon: int = 24) -> Mesh:
    """UV sphere of ``radius`` metres centred at the origin; ``(n_lat + 1) * (n_lon + 1)`` vertices."""
    if radius <= 0 or n_lat < 2 or n_lon < 3:
        raise ValueError(f"sphere: need radius > 0, n_lat >= 2, n_lon >= 3; got {radius}, {n_lat}, {n_lon}")
    p, n = _lat_long(n_lat, n_lon, np.linspace(0.0, np.pi, n_lat + 1))
    return Mesh(p * radius, n, _drop_degenerate(p, _grid_indices(n_lat + 1, n_lon + 1)), name="sphere")


def capsule(radius: float = 1.0, length: float = 0.0, *, n_lat: int = 8, n_lon: int = 16) -> Mesh:
    """Capsule along +Z from the origin: hemispheres of ``radius`` centred at z=0 and z=``length``.

    The upper hemisphere's vertices have ``ends == 1``; an instance ``extend`` e lengthens the capsule
    to ``length + e`` (in the instance's scaled units). ``n_lat`` rings per hemisphere.
    """
    if radius <= 0 or length < 0 or n_lat < 1 or n_lon < 3:
        raise ValueError(f"capsule: need radius > 0, length >= 0; got {radius}, {length}")
    upper = np.linspace(0.0, np.pi / 2, n_lat + 1)
    lower = np.linspace(np.pi / 2, np.pi, n_lat + 1)
    pu, nu = _lat_long(n_lat, n_lon, upper)
    pl, nl = _lat_long(n_lat, n_lon, lower)
    ring = n_lon + 1
    pos = np.vstack([pu * radius + [0.0, 0.0, length], pl * radius])
    ends = np.concatenate([np.ones(len(pu)), np.zeros(len(pl))])
    cap = _grid_indices(n_lat + 1, ring)
    # the side joins the upper part's last ring (its rim) to the lower part's first ring
    top = n_lat * ring + np.arange(ring - 1)
    bot = len(pu) + np.arange(ring - 1)
    side = np.concatenate([np.stack([top, bot, top + 1], 1), np.stack([top + 1, bot, bot + 1], 1)])
    idx = _drop_degenerate(np.vstack([pu + [0.0, 0.0, 1.0], pl]), np.vstack([cap, side, cap + len(pu)]))
    return Mesh(pos, np.vstack([nu, nl]), idx, ends, name="capsule")


def cylinder(radius: float = 1.0, height: float = 1.0, *, n_seg: int = 24, capped: bool = True) -> Mesh:
    """Cylinder along +Z from z=0 to z=``height``, ``radius`` metres; flat caps unless ``capped=False``."""
    if radius <= 0 or height <= 0 or n_seg < 3:
        raise ValueError(f"cylinder: need radius > 0, height > 0, n_seg >= 3; got {radius}, {height}, {n_seg}")
    a = np.linspace(0.0, 2.0 * np.pi, n_seg + 1)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    pos = [ring * radius, ring * radius + [0, 0, height]]
    nrm = [ring, ring]
    k = n_seg + 1
    i = np.arange(n_seg)
    tris = [np.stack([i, i + 1, k + i], 1), np.stack([i + 1, k + i + 1, k + i], 1)]
    if capped:
        for z, sign in ((0.0, -1.0), (height, 1.0)):
            base = sum(len(p) for p in pos)
            pos.append(np.vstack([[0.0, 0.0, z], ring[:-1] * radius + [0, 0, z]]))
            nrm.append(np.tile([0.0, 0.0, sign], (n_seg + 1, 1)))
            j = np.arange(n_seg)
            fan = np.stack([np.zeros(n_seg, int), 1 + j, 1 + (j + 1) % n_seg], 1) + base
            tris.append(fan if sign > 0 else fan[:, [0, 2, 1]])
    return Mesh(np.vstack(pos), np.vstack(nrm), np.vstack(tris), name="cylinder")


def box(size: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Mesh:
    """Axis-aligned box centred at the origin with edge lengths ``size`` metres; 24 vertices (flat faces)."""
    half = np.asarray(size, dtype=float) / 2.0
    if half.shape != (3,) or np.any(half <= 0):
        raise ValueError(f"box: size must be three positive lengths, got {size}")
    pos: list[np.ndarray] = []
    nrm: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v = np.cross(n, u)
            corners = np.array([n - u - v, n + u - v, n + u + v, n - u + v]) * half
            base = len(pos) * 4
            pos.append(corners)
            nrm.append(np.tile(n, (4, 1)))
            tris.append(np.array([[0, 1, 2], [0, 2, 3]]) + base)
    return Mesh(np.vstack(pos), np.vstack(nrm), np.vstack(tris), name="box")


def plane(size: float = 1.0) -> Mesh:
    """Square of side ``size`` metres in the z=0 plane, centred at the origin, facing +Z."""
    h = size / 2.0
    pos = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], float)
    return Mesh(pos, np.tile([0.0, 0.0, 1.0], (4, 1)), np.array([[0, 1, 2], [0, 2, 3]]), name="plane")


def merge(meshes: list[Mesh], name: str = "merged") -> Mesh:
    """One mesh holding all triangles of ``meshes`` (same frame)."""
    offsets = np.cumsum([0] + [m.n_vertices for m in meshes[:-1]])
    return Mesh(
        np.vstack([m.positions for m in meshes]),
        np.vstack([m.normals for m in meshes]),
        np.vstack([m.indices.astype(np.int64) + o for m, o in zip(meshes, offsets, strict=True)]),
        np.concatenate([m.ends for m in meshes]),
        name=name,
    )


def arrow(length: float = 1.0, radius: float = 0.02, *, head: float = 0.2, n_seg: int = 16) -> Mesh:
    """Arrow along +Z from the origin, ``length`` metres overall; the head is ``head`` of the length."""
    shaft = cylinder(radius, length * (1.0 - head), n_seg=n_seg)
    a = np.linspace(0.0, 2.0 * np.pi, n_seg + 1)[:-1]
    r, h0, h1 = 2.5 * radius, length * (1.0 - head), length
    rim = np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, h0)], 1)
    slope = r / (h1 - h0)
    side_n = np.stack([np.cos(a), np.sin(a), np.full_like(a, slope)], 1)
    side_n /= np.linalg.norm(side_n, axis=1, keepdims=True)
    j = np.arange(n_seg)
    tip = np.tile([0.0, 0.0, h1], (n_seg, 1))
    pos = np.vstack([rim, tip, rim, [[0.0, 0.0, h0]]])
    nrm = np.vstack([side_n, side_n, np.tile([0.0, 0.0, -1.0], (n_seg + 1, 1))])
    tris = np.vstack([
        np.stack([j, (j + 1) % n_seg, n_seg + j], 1),
        np.stack([np.full(n_seg, 3 * n_seg), 2 * n_seg + (j + 1) % n_seg, 2 * n_seg + j], 1),
    ])
    head_mesh = Mesh(pos, nrm, tris, name="arrow-head")
    return merge([shaft, head_mesh], name="arrow")


def grid_lines(half_extent: float = 5.0, spacing: float = 1.0) -> np.ndarray:
    """Line segments of a square grid in the z=0 plane: ``(S, 2, 3)`` metres, from -half to +half.

    The renderer draws its ground grid procedurally (in the shader, any extent, anti-aliased); these
    segments are for drawing the same grid as explicit :class:`~render.scene.Lines`.
    """
    if spacing <= 0 or half_extent <= 0:
        raise ValueError(f"grid_lines: need positive half_extent and spacing, got {half_extent}, {spacing}")
    n = int(np.floor(half_extent / spacing + 1e-9))
    ticks = np.arange(-n, n + 1) * spacing
    along_x = np.stack([np.stack([np.full_like(ticks, -half_extent), ticks, 0 * ticks], 1),
                        np.stack([np.full_like(ticks, half_extent), ticks, 0 * ticks], 1)], 1)
    along_y = along_x[:, :, [1, 0, 2]]
    return np.concatenate([along_x, along_y])
