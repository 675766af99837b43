"""render: preview stills and videos of skeletons, markers and scene graphs (moderngl, headless EGL).

The pieces, from the bottom up:

- :mod:`render.transforms`, :mod:`render.geometry` -- 4x4 transforms and meshes as numpy arrays;
- :mod:`render.scene` -- the scene graph (matrix stack, attribute stack, cached world transforms),
  :mod:`render.table` -- the seed's non-hierarchical symbol table;
- :mod:`render.gl` -- the :class:`Renderer` (Blinn-Phong, one shadow-casting directional light,
  ground grid with axes, instancing: one draw call per mesh and material);
- :mod:`render.camera` -- pinhole cameras with OpenCV intrinsics;
- :mod:`render.views`, :mod:`render.clip` -- skeletons, markers, residuals, trails, panels, HUD;
- :mod:`render.video` -- MP4 (OpenCV ``mp4v``), PNG, contact sheets;
- :mod:`render.examples` -- the seed's car, robot arm and skeleton (``python -m render OUT_DIR``
  writes them as videos).

``import render`` needs no OpenGL: the context is created on first render.
"""

from render.camera import Intrinsics, PinholeCamera, projection_from_intrinsics
from render.clip import ClipRenderer, ClipSpec, Panel, render_video
from render.colors import ResidualColors, marker_residuals, marker_rms, residual_colors
from render.drawlist import Batch, DrawList, LineSet
from render.errors import EGL_PACKAGES, GLContextError, RenderError, VideoError
from render.examples import Car, RobotArmScene, SkeletonScene, demo_walk, robot_arm_pose
from render.follow import follow_poses, smooth_path
from render.geometry import (
    Mesh,
    arrow,
    box,
    capsule,
    cylinder,
    grid_lines,
    plane,
    sphere,
)
from render.gl import FrameStats, Renderer, View, gl_context
from render.ground import Ground
from render.hud import draw_text, hud_lines
from render.joint_tree import JointTree, local_from_world, world_from_local
from render.light import DirectionalLight
from render.material import Material
from render.scene import (
    AttributeStack,
    Camera,
    Drawable,
    Group,
    Light,
    Lines,
    MatrixStack,
    Node,
    Transform,
    collect,
)
from render.table import SymbolRow, SymbolTable, table_drawlist, table_to_scene
from render.video import (
    VideoWriter,
    contact_sheet,
    load_png,
    read_video_info,
    save_png,
    write_video,
)
from render.views import MarkerStyle, MarkerView, SkeletonStyle, SkeletonView, TrailView

__all__ = [
    "EGL_PACKAGES",
    "AttributeStack",
    "Batch",
    "Camera",
    # examples
    "Car",
    "ClipRenderer",
    "ClipSpec",
    "DirectionalLight",
    "DrawList",
    "Drawable",
    "FrameStats",
    "GLContextError",
    "Ground",
    "Group",
    # cameras
    "Intrinsics",
    "JointTree",
    "Light",
    "LineSet",
    "Lines",
    "MarkerStyle",
    "MarkerView",
    "Material",
    "MatrixStack",
    # geometry, materials, drawing
    "Mesh",
    # scene graph and symbol table
    "Node",
    "Panel",
    "PinholeCamera",
    # errors
    "RenderError",
    "Renderer",
    "ResidualColors",
    "RobotArmScene",
    "SkeletonScene",
    # mocap views and clips
    "SkeletonStyle",
    "SkeletonView",
    "SymbolRow",
    "SymbolTable",
    "TrailView",
    "Transform",
    "VideoError",
    # output
    "VideoWriter",
    "View",
    "arrow",
    "box",
    "capsule",
    "collect",
    "contact_sheet",
    "cylinder",
    "demo_walk",
    "draw_text",
    "follow_poses",
    "gl_context",
    "grid_lines",
    "hud_lines",
    "load_png",
    "local_from_world",
    "marker_residuals",
    "marker_rms",
    "plane",
    "projection_from_intrinsics",
    "read_video_info",
    "render_video",
    "residual_colors",
    "robot_arm_pose",
    "save_png",
    "smooth_path",
    "sphere",
    "table_drawlist",
    "table_to_scene",
    "world_from_local",
    "write_video",
]
