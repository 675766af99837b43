"""Virtual motion-capture cameras: OpenCV pinhole model with lens distortion, placed on a ring.

The camera frame is OpenCV's (x right, y down, z forward); ``x_cam = R @ x_world + t`` with
``R = Rodrigues(rvec)``. Projection is :func:`cv2.projectPoints`; a point is in view when it is in
front of the camera, inside the field of view before distortion (so the distortion polynomial cannot
fold far-off points back into the image) and inside the image after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mocap.arrays import frozen_array
from mocap.errors import SpecificationError
from mocap.synth.spec import OpticalSpec

__all__ = ["UNDISTORT_CRITERIA", "Camera", "ring_of_cameras"]

#: ``cv2.undistortPoints`` runs only 5 iterations by default (µm errors at 5 m); iterate to convergence.
UNDISTORT_CRITERIA = (3, 50, 1e-12)  # cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS


@dataclass(frozen=True, eq=False)
class Camera:
    """One camera: intrinsics ``K (3, 3)``, OpenCV ``distortion (5,)``, extrinsics ``rvec, tvec (3,)``, image size."""

    name: str
    K: np.ndarray
    distortion: np.ndarray
    rvec: np.ndarray
    tvec: np.ndarray
    width: int
    height: int
    # normalized-coordinate half-width of the field of view (from the image corners, 5 % margin)
    _bound: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for field_name, shape in (("K", (3, 3)), ("distortion", (5,)), ("rvec", (3,)), ("tvec", (3,))):
            a = np.asarray(getattr(self, field_name), dtype=float)
            if a.shape != shape:
                raise SpecificationError(f"camera {self.name!r}: {field_name} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, field_name, frozen_array(a))
        import cv2

        corners = np.array([[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1],
                            [(self.width - 1) / 2, 0], [0, (self.height - 1) / 2]], dtype=float)
        und = cv2.undistortPoints(corners.reshape(-1, 1, 2), self.K, self.distortion,
                                  criteria=UNDISTORT_CRITERIA).reshape(-1, 2)
        object.__setattr__(self, "_bound", float(np.abs(und).max()) * 1.05)

    @property
    def R(self) -> np.ndarray:
        """``camera_R_world (3, 3)``."""
        import cv2

        return cv2.Rodrigues(self.rvec)[0]

    @property
    def centre(self) -> np.ndarray:
        """Optical centre in the world (metres)."""
        return -self.R.T @ self.tvec

    @property
    def focal(self) -> float:
        return float(0.5 * (self.K[0, 0] + self.K[1, 1]))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """``(P, 3)`` world → camera frame."""
        return np.asarray(points, dtype=float) @ self.R.T + self.tvec

    def project(self, points: np.ndarray) -> np.ndarray:
        """``(P, 3)`` world points → ``(P, 2)`` distorted pixel coordinates (``cv2.projectPoints``)."""
        import cv2

        pts = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 1, 3))
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        px, _ = cv2.projectPoints(pts, self.rvec, self.tvec, self.K, self.distortion)
        return px.reshape(-1, 2)

    def in_view(self, points: np.ndarray, pixels: np.ndarray | None = None) -> np.ndarray:
        """``(P,)`` bool: in front (> 0.2 m), inside the undistorted field of view and inside the image."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        front = z > 0.2
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = np.where(front[:, None], pc[:, :2] / np.where(front, z, 1.0)[:, None], np.inf)
        ok = front & (np.abs(xn) <= self._bound).all(axis=1)
        px = self.project(points) if pixels is None else pixels
        ok &= (px[:, 0] >= 0) & (px[:, 0] <= self.width - 1) & (px[:, 1] >= 0) & (px[:, 1] <= self.height - 1)
        return ok

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """``(P, 2)`` pixels → ``(P, 2)`` normalized image coordinates.

        By ``cv2.undistortPoints``, iterated to convergence.
        """
        import cv2

        px = np.ascontiguousarray(np.asarray(pixels, dtype=float).reshape(-1, 1, 2))
        if px.shape[0] == 0:
            return np.zeros((0, 2))
        return cv2.undistortPoints(px, self.K, self.distortion, criteria=UNDISTORT_CRITERIA).reshape(-1, 2)


def _look_at(centre: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """``camera_R_world`` of an OpenCV camera at ``centre`` looking at ``target`` with Z up, rolled by ``roll``."""
    z = target - centre
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world coordinates
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


def ring_of_cameras(spec: OpticalSpec, rng: np.random.Generator, *, centre: np.ndarray,
                    half_extent: np.ndarray) -> tuple[Camera, ...]:
    """``spec.cameras`` cameras on an ellipse around a capture volume, as in a studio.

    The ellipse is ``spec.ring_margin_m`` beyond the volume's ``half_extent (2,)`` (metres) around its
    ``centre (2,)``; cameras are evenly spaced (azimuth jitter ±8°), alternate between the two mount
    heights (±0.15 m), look at a point near the middle of the volume 0.9 m up, and are rolled ±2°.
    Intrinsics come from the horizontal field of view (principal point ±10 px, fy/fx ±0.2 %), and the
    distortion coefficients are jittered ±20 % per camera.
    """
    import cv2

    n = spec.cameras
    w, h = spec.image_size
    f = 0.5 * w / np.tan(np.radians(spec.fov_deg) / 2.0)
    ax, ay = np.asarray(half_extent, dtype=float) + spec.ring_margin_m
    cams = []
    for i in range(n):
        az = 2.0 * np.pi * i / n + rng.uniform(-8, 8) * np.pi / 180.0
        pos = np.array([centre[0] + ax * np.cos(az), centre[1] + ay * np.sin(az),
                        spec.mount_heights_m[i % 2] + rng.uniform(-0.15, 0.15)])
        target = np.array([centre[0] + rng.uniform(-0.3, 0.3) * ax / 2.0,
                           centre[1] + rng.uniform(-0.3, 0.3) * ay / 2.0, 0.9])
        R = _look_at(pos, target, rng.uniform(-2, 2) * np.pi / 180.0)
        K = np.array([[f, 0.0, (w - 1) / 2.0 + rng.uniform(-10, 10)],
                      [0.0, f * (1.0 + rng.uniform(-0.002, 0.002)), (h - 1) / 2.0 + rng.uniform(-10, 10)],
                      [0.0, 0.0, 1.0]])
        dist = np.asarray(spec.distortion) * (1.0 + rng.uniform(-0.2, 0.2, 5))
        rvec = cv2.Rodrigues(R)[0].ravel()
        cams.append(Camera(f"cam{i + 1:02d}", K, dist, rvec, -R @ pos, w, h))
    return tuple(cams)
