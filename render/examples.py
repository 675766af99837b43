"""The seed's example scenes: the car (chassis + four instanced wheels), the robot arm, the skeleton.

Also :func:`demo_walk`, a small procedural walking figure with markers, used by the examples, the
tests and the benchmark when no capture is at hand.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from render.camera import Intrinsics
from render.geometry import box, cylinder
from render.joint_tree import world_from_local
from render.material import Material
from render.scene import Camera, Drawable, Group, Light, Transform
from render.transforms import (
    look_at,
    matrix_from_axis_angle,
    matrix_from_scale,
    matrix_from_translation,
)
from render.views import MarkerStyle, MarkerView, SkeletonStyle, SkeletonView

__all__ = ["Car", "DemoWalk", "RobotArmScene", "SkeletonScene", "camera_node", "demo_walk", "robot_arm_pose"]

_Y = np.array([0.0, 1.0, 0.0])


def camera_node(intrinsics: Intrinsics, eye: npt.ArrayLike, target: npt.ArrayLike, name: str = "camera") -> Camera:
    """A :class:`Camera` node at ``eye`` looking at ``target`` (world Z up)."""
    return Camera(intrinsics, local=look_at(eye, target), name=name)


class Car:
    """The seed's car: a chassis and four wheels, grouped hierarchically.

    ``root -> body (drives along +X) -> chassis, cabin, wheels -> 4 x corner -> spin -> wheel + hub``.
    The four wheels share ONE :class:`~render.geometry.Mesh`, so the renderer draws them in one call
    with four instances (likewise the hubs, and the chassis and cabin, which share a unit box).
    """

    def __init__(self, *, wheel_radius: float = 0.33, wheel_width: float = 0.22, wheelbase: float = 2.5,
                 track: float = 1.5, color: tuple[float, float, float] = (0.8, 0.12, 0.1)) -> None:
        self.wheel_radius = wheel_radius
        to_y = matrix_from_axis_angle([1.0, 0.0, 0.0], -np.pi / 2)  # cylinder axis Z -> Y
        centre = matrix_from_translation([0.0, -wheel_width / 2, 0.0])
        self.wheel_mesh = cylinder(wheel_radius, wheel_width, n_seg=28).transformed(centre @ to_y, name="wheel")
        self.hub_mesh = box((0.9 * 2 * wheel_radius, wheel_width * 1.15, 0.1)).transformed(np.eye(4), name="hub")
        self.box_mesh = box((1.0, 1.0, 1.0)).transformed(np.eye(4), name="body-box")
        paint = Material(specular=0.6, shininess=48.0)
        z = wheel_radius
        chassis = Drawable(self.box_mesh, local=matrix_from_translation([0, 0, z + 0.25]) @ matrix_from_scale(
            [wheelbase + 1.1, track, 0.45]), name="chassis")
        cabin = Drawable(self.box_mesh, local=matrix_from_translation([-0.25, 0, z + 0.72]) @ matrix_from_scale(
            [1.7, track * 0.85, 0.5]), color=(0.85, 0.85, 0.9), name="cabin")
        self.spins: list[Transform] = []
        wheels = Group(color=(0.12, 0.12, 0.12), material=Material(specular=0.1), name="wheels")
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
            spin = Transform(None, Drawable(self.wheel_mesh, name=f"wheel{i}"),
                             Drawable(self.hub_mesh, color=(0.75, 0.75, 0.78), name=f"hub{i}"),
                             name=f"spin{i}")
            corner = Transform(matrix_from_translation([sx * wheelbase / 2, sy * (track / 2 + 0.02), z]), spin,
                               name=f"corner{i}")
            wheels.add(corner)
            self.spins.append(spin)
        self.body = Transform(None, chassis, cabin, wheels, color=color, material=paint, name="body")
        self.root = Group(self.body, name="car")

    def set_time(self, t: float, *, speed: float = 2.0) -> None:
        """Drive ``speed * t`` metres along +X; the wheels roll without slipping (angle = distance / r)."""
        distance = speed * t
        self.body.local = matrix_from_translation([distance, 0.0, 0.0])
        spin = matrix_from_axis_angle(_Y, distance / self.wheel_radius)
        for s in self.spins:
            s.local = spin

    def scene(self, intrinsics: Intrinsics, *, eye: npt.ArrayLike = (4.0, -6.0, 2.5)) -> Group:
        """The car with a camera and the light, ready for :meth:`render.gl.Renderer.render`."""
        return Group(self.root, camera_node(intrinsics, eye, [0.0, 0.0, 0.5]), Light(), name="car-scene")


def robot_arm_pose(angles: np.ndarray, lengths: tuple[float, float, float] = (0.4, 0.6, 0.5),
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The seed's 3-link arm: base yaw about Z, then shoulder and elbow pitch about Y.

    ``angles (F, 3)`` radians -> ``(world_T_joint (F, 4, 4, 4), parents (4,))``: base, shoulder, elbow,
    and the tool point at the end of the last link.
    """
    a = np.atleast_2d(np.asarray(angles, dtype=float))
    f = len(a)
    z, y = np.array([0.0, 0.0, 1.0]), _Y
    local = np.empty((f, 4, 4, 4))
    local[:, 0] = matrix_from_axis_angle(z, a[:, 0])
    local[:, 1] = matrix_from_translation([0.0, 0.0, lengths[0]]) @ matrix_from_axis_angle(y, a[:, 1])
    local[:, 2] = matrix_from_translation([0.0, 0.0, lengths[1]]) @ matrix_from_axis_angle(y, a[:, 2])
    local[:, 3] = matrix_from_translation([0.0, 0.0, lengths[2]])
    parents = np.array([-1, 0, 1, 2])
    return world_from_local(local, parents), parents


class SkeletonScene:
    """The seed's skeleton example, fed by arrays: ``world_T_joint (F, J, 4, 4)`` (or one frame
    ``(J, 4, 4)``) with ``parents (J,)``, optional markers ``(F, M, 3)`` and model markers.

    :attr:`root` holds one instanced joints drawable, one bones drawable and the marker view;
    :meth:`set_frame` feeds them frame ``f`` (no node per joint is placed by hand).
    """

    def __init__(self, world_T_joint: np.ndarray, parents: np.ndarray, markers: np.ndarray | None = None,
                 model_markers: np.ndarray | None = None, *, style: SkeletonStyle | None = None,
                 name: str = "skeleton-scene") -> None:
        w = np.asarray(world_T_joint, dtype=float)
        self.world_T_joint = w[None] if w.ndim == 3 else w
        self.markers = None if markers is None else np.asarray(markers, dtype=float).reshape(
            len(self.world_T_joint), -1, 3)
        self.model_markers = None if model_markers is None else np.asarray(model_markers, dtype=float).reshape(
            len(self.world_T_joint), -1, 3)
        self.view = SkeletonView(parents, style or SkeletonStyle(), name=f"{name}/skeleton")
        self.marker_view = MarkerView(MarkerStyle(), name=f"{name}/markers")
        self.root = Group(self.view.node, self.marker_view.node, name=name)
        self.set_frame(0)

    @property
    def n_frames(self) -> int:
        return len(self.world_T_joint)

    def set_frame(self, f: int) -> None:
        self.view.update(self.world_T_joint[f])
        if self.markers is not None:
            self.marker_view.update(self.markers[f], None if self.model_markers is None else self.model_markers[f])


class RobotArmScene(SkeletonScene):
    """The seed's robot arm from arrays: a base plate, thick orange links and dark joints."""

    STYLE = SkeletonStyle(joint_radius=0.07, bone_radius=0.05, joint_color=(0.25, 0.25, 0.28),
                          bone_color=(0.95, 0.55, 0.1), material=Material(specular=0.5, shininess=40.0))

    def __init__(self, world_T_joint: np.ndarray, parents: np.ndarray) -> None:
        super().__init__(world_T_joint, parents, style=self.STYLE, name="robot-arm")
        self.root.add(Drawable(cylinder(0.18, 0.05), color=(0.35, 0.35, 0.38), name="base"))


class DemoWalk(NamedTuple):
    """A synthetic capture: ``world_T_joint (F, J, 4, 4)``, ``parents (J,)``, joint names, measured
    markers ``(F, M, 3)`` (noisy, with NaN gaps), model markers ``(F, M, 3)``, rate in Hz."""

    world_T_joint: np.ndarray
    parents: np.ndarray
    names: tuple[str, ...]
    markers: np.ndarray
    model_markers: np.ndarray
    rate: float


_JOINTS = (  # name, parent, offset from the parent (metres, Z up, +X forward, +Y left)
    ("pelvis", -1, (0.0, 0.0, 0.95)), ("spine", 0, (0.0, 0.0, 0.12)), ("chest", 1, (0.0, 0.0, 0.22)),
    ("neck", 2, (0.0, 0.0, 0.22)), ("head", 3, (0.0, 0.0, 0.14)),
    ("l_hip", 0, (0.0, 0.1, -0.06)), ("l_knee", 5, (0.0, 0.0, -0.42)), ("l_ankle", 6, (0.0, 0.0, -0.4)),
    ("l_toe", 7, (0.14, 0.0, -0.06)),
    ("r_hip", 0, (0.0, -0.1, -0.06)), ("r_knee", 9, (0.0, 0.0, -0.42)), ("r_ankle", 10, (0.0, 0.0, -0.4)),
    ("r_toe", 11, (0.14, 0.0, -0.06)),
    ("l_clavicle", 2, (0.0, 0.05, 0.18)), ("l_shoulder", 13, (0.0, 0.14, 0.0)), ("l_elbow", 14, (0.0, 0.0, -0.28)),
    ("l_wrist", 15, (0.0, 0.0, -0.25)),
    ("r_clavicle", 2, (0.0, -0.05, 0.18)), ("r_shoulder", 17, (0.0, -0.14, 0.0)), ("r_elbow", 18, (0.0, 0.0, -0.28)),
    ("r_wrist", 19, (0.0, 0.0, -0.25)),
)


def demo_walk(n_frames: int = 120, rate: float = 60.0, *, n_markers: int = 40, speed: float = 1.2,
              noise: float = 0.01, gap_fraction: float = 0.03, rng: np.random.Generator | None = None) -> DemoWalk:
    """A figure walking along +X at ``speed`` m/s: 21 joints, 20 bones, ``n_markers`` markers.

    Markers ride on the joints at fixed offsets (the model markers); the measured ones add Gaussian
    ``noise`` (metres, per axis) and lose ``gap_fraction`` of their samples (NaN).
    """
    rng = rng or np.random.default_rng(0)
    names = tuple(j[0] for j in _JOINTS)
    parents = np.array([j[1] for j in _JOINTS])
    t = np.arange(n_frames) / rate
    phase = 2 * np.pi * 0.9 * t  # steps per second
    # rotation about Y per joint (radians): negative swings a hanging limb forward (-Z towards +X)
    rot_y = {
        "l_hip": -0.45 * np.sin(phase), "r_hip": 0.45 * np.sin(phase),
        "l_knee": 0.7 * np.clip(np.sin(phase - 1.2), 0, None), "r_knee": 0.7 * np.clip(-np.sin(phase - 1.2), 0, None),
        "l_shoulder": 0.35 * np.sin(phase), "r_shoulder": -0.35 * np.sin(phase),
        "l_elbow": -0.3 - 0.15 * np.sin(phase), "r_elbow": -0.3 + 0.15 * np.sin(phase),
    }
    local = np.tile(np.eye(4), (n_frames, len(names), 1, 1))
    for j, (name, _, off) in enumerate(_JOINTS):
        rot = matrix_from_axis_angle(_Y, rot_y[name]) if name in rot_y else np.eye(4)
        local[:, j] = matrix_from_translation(off) @ rot
    bob = 0.02 * np.cos(2 * phase)
    local[:, 0] = matrix_from_translation(np.stack([speed * t, 0 * t, 0.95 + bob], 1)) @ matrix_from_axis_angle(
        [0.0, 0.0, 1.0], 0.08 * np.sin(phase))
    world = world_from_local(local, parents)
    attach = np.arange(n_markers) % len(names)
    marker_offsets = rng.normal(0.0, 0.05, (n_markers, 3))
    on = world[:, attach]  # (F, M, 4, 4)
    model = (on[..., :3, :3] @ marker_offsets[None, :, :, None])[..., 0] + on[..., :3, 3]
    measured = model + rng.normal(0.0, noise, model.shape)
    measured[rng.random(measured.shape[:2]) < gap_fraction] = np.nan
    return DemoWalk(world, parents, names, measured, model, float(rate))
