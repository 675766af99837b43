"""Pinhole cameras with OpenCV-compatible intrinsics, and the OpenGL projection that matches them.

The camera frame is OpenCV's: x right, y down, z forward. A world point ``X`` projects to pixel
``(u, v) = (fx * x / z + cx, fy * y / z + cy)`` with ``(x, y, z) = camera_T_world @ X``, exactly as
``cv2.projectPoints`` without distortion; pixel ``(0, 0)`` is the *centre* of the top-left pixel.
Rendered images are returned top row first, so row ``v`` and column ``u`` index the same pixel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mocap.arrays import frozen_array
from render.transforms import (
    invert_rigid,
    look_at,
    matrix_from_rotation_vector,
    rotation_vector_from_matrix,
)

__all__ = ["Intrinsics", "PinholeCamera", "projection_from_intrinsics"]


@dataclass(frozen=True)
class Intrinsics:
    """Image size in pixels and the pinhole matrix ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Intrinsics: image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"Intrinsics: focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y: float = np.radians(45.0)) -> Intrinsics:
        """Square pixels, principal point at the image centre, vertical field of view ``fov_y`` radians."""
        f = 0.5 * height / np.tan(0.5 * fov_y)
        return cls(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @classmethod
    def from_matrix(cls, K: np.ndarray, width: int, height: int) -> Intrinsics:
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3):
            raise ValueError(f"Intrinsics.from_matrix: K must be (3, 3), got {K.shape}")
        return cls(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` camera matrix for ``cv2.projectPoints``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> Intrinsics:
        """The same camera at ``factor`` times the resolution (pixel centres kept consistent)."""
        w, h = max(1, round(self.width * factor)), max(1, round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return Intrinsics(w, h, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)


def projection_from_intrinsics(k: Intrinsics, near: float, far: float) -> np.ndarray:
    """``clip_T_camera (4, 4)``: OpenCV camera frame -> OpenGL clip space, matching ``K`` to the pixel.

    Window x = u + 0.5 and window y = v + 0.5 (GL pixel centres are at half-integers), so reading the
    framebuffer bottom-up gives the image top row first. Depth maps ``z = near`` to -1 and ``far`` to 1.
    This mirrors the image vertically with respect to GL's usual convention, so front faces that wind
    counter-clockwise in the world wind clockwise on screen (the renderer sets ``front_face='cw'``).
    """
    if not (0 < near < far):
        raise ValueError(f"projection: need 0 < near < far, got near={near}, far={far}")
    w, h = k.width, k.height
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * k.fx / w
    p[0, 2] = (2.0 * k.cx + 1.0) / w - 1.0
    p[1, 1] = 2.0 * k.fy / h
    p[1, 2] = (2.0 * k.cy + 1.0) / h - 1.0
    p[2, 2] = (far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = 1.0
    return p


def _frozen4(a: np.ndarray) -> np.ndarray:
    return frozen_array(a, shape=(4, 4), what="world_T_camera")


@dataclass(frozen=True)
class PinholeCamera:
    """A posed pinhole camera.

    Attributes
    ----------
    intrinsics : Intrinsics
    world_T_camera : ndarray (4, 4), rigid, metres; camera frame x right, y down, z forward
    near, far : float, metres, the depth range drawn
    """

    intrinsics: Intrinsics
    world_T_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    near: float = 0.05
    far: float = 200.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "world_T_camera", _frozen4(self.world_T_camera))
        if not (0 < self.near < self.far):
            raise ValueError(f"PinholeCamera: need 0 < near < far, got {self.near}, {self.far}")

    @classmethod
    def from_rvec_tvec(cls, intrinsics: Intrinsics, rvec: np.ndarray, tvec: np.ndarray, **kw: float) -> PinholeCamera:
        """From OpenCV extrinsics: ``x_camera = R(rvec) @ x_world + tvec`` (``camera_T_world``)."""
        camera_T_world = np.eye(4)
        camera_T_world[:3, :3] = matrix_from_rotation_vector(np.asarray(rvec, float).reshape(3))
        camera_T_world[:3, 3] = np.asarray(tvec, float).reshape(3)
        return cls(intrinsics, invert_rigid(camera_T_world), **kw)

    @classmethod
    def looking_at(cls, intrinsics: Intrinsics, eye: npt.ArrayLike, target: npt.ArrayLike,
                   up: npt.ArrayLike = (0.0, 0.0, 1.0), **kw: float) -> PinholeCamera:
        """A camera at ``eye`` looking at ``target`` with world ``up`` up in the image (Z by default)."""
        return cls(intrinsics, look_at(eye, target, up), **kw)

    @property
    def camera_T_world(self) -> np.ndarray:
        return invert_rigid(self.world_T_camera)

    @property
    def position(self) -> np.ndarray:
        return self.world_T_camera[:3, 3].copy()

    def rvec_tvec(self) -> tuple[np.ndarray, np.ndarray]:
        """OpenCV extrinsics ``(rvec (3,), tvec (3,))`` for ``cv2.projectPoints``."""
        c = self.camera_T_world
        return rotation_vector_from_matrix(c[:3, :3]), c[:3, 3].copy()

    def projection(self) -> np.ndarray:
        """``clip_T_camera (4, 4)``; see :func:`projection_from_intrinsics`."""
        return projection_from_intrinsics(self.intrinsics, self.near, self.far)

    def clip_T_world(self) -> np.ndarray:
        """``(4, 4)`` view-projection matrix the shaders use."""
        return self.projection() @ self.camera_T_world

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (NaN behind the camera); = ``cv2.projectPoints``."""
        points = np.asarray(points, dtype=float)
        c = self.camera_T_world
        x = points @ c[:3, :3].T + c[:3, 3]
        z = np.where(x[..., 2] > 0, x[..., 2], np.nan)
        k = self.intrinsics
        return np.stack([k.fx * x[..., 0] / z + k.cx, k.fy * x[..., 1] / z + k.cy], -1)

    def with_pose(self, world_T_camera: np.ndarray) -> PinholeCamera:
        return PinholeCamera(self.intrinsics, world_T_camera, self.near, self.far)
