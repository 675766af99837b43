"""render: preview stills and videos of skeletons, markers and scene graphs (moderngl, headless EGL).

The pieces, from the bottom up:

- :mod:`render.transforms`, :mod:`render.geometry` -- 4x4 transforms and meshes as numpy arrays;
- :mod:`render.scene` -- the scene graph (matrix stack, attribute stack, cached world transforms),
  :mod:`render.table` -- the seed's non-hierarchical symbol table;
- :mod:`render.gl` -- the :class:`Renderer` (Blinn-Phong, one shadow-casting directional light,
  ground grid with axes, instancing: one draw call per mesh and material);
- :mod:`render.camera` -- pinhole cameras with OpenCV intrinsics;
- :mod:`render.views`, :mod:`render.clip` -- skeletons, markers, residuals, trails, panels, HUD;
- :mod:`render.video` -- H.264 MP4 / VP9 WebM through PyAV, checked before they appear;
  :mod:`render.stills` -- PNG, contact sheets;
- :mod:`render.examples` -- the seed's car, robot arm and skeleton (``python -m render OUT_DIR``
  writes them as videos).

``import render`` needs no OpenGL: the context is created on first render. The names below are
imported on first use (PEP 562), so that ``import render.x`` -- the video encoder process does
it -- does not pay for all of them.
"""


from __future__ import annotations

from typing import TYPE_CHECKING

from mocap.lazy_exports import lazy_getattr

if TYPE_CHECKING:
    from render.camera import Intrinsics, PinholeCamera, projection_from_intrinsics
    from render.clip import ClipRenderer, ClipSpec, Panel, render_video
    from render.colors import (
        ResidualColors,
        marker_residuals,
        marker_rms,
        residual_colors,
    )
    from render.drawlist import Batch, DrawList, LineSet
    from render.errors import EGL_PACKAGES, GLContextError, RenderError, VideoError
    from render.examples import (
        Car,
        RobotArmScene,
        SkeletonScene,
        demo_walk,
        robot_arm_pose,
    )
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
    from render.video_check import check_video
    from render.video_format import VideoFormatWarning
    from render.views import (
        MarkerStyle,
        MarkerView,
        SkeletonStyle,
        SkeletonView,
        TrailView,
    )

#: public name -> the module that defines it
_EXPORTS: dict[str, str] = {
    'Intrinsics': 'render.camera',
    'PinholeCamera': 'render.camera',
    'projection_from_intrinsics': 'render.camera',
    'ClipRenderer': 'render.clip',
    'ClipSpec': 'render.clip',
    'Panel': 'render.clip',
    'render_video': 'render.clip',
    'ResidualColors': 'render.colors',
    'marker_residuals': 'render.colors',
    'marker_rms': 'render.colors',
    'residual_colors': 'render.colors',
    'Batch': 'render.drawlist',
    'DrawList': 'render.drawlist',
    'LineSet': 'render.drawlist',
    'EGL_PACKAGES': 'render.errors',
    'GLContextError': 'render.errors',
    'RenderError': 'render.errors',
    'VideoError': 'render.errors',
    'Car': 'render.examples',
    'RobotArmScene': 'render.examples',
    'SkeletonScene': 'render.examples',
    'demo_walk': 'render.examples',
    'robot_arm_pose': 'render.examples',
    'follow_poses': 'render.follow',
    'smooth_path': 'render.follow',
    'Mesh': 'render.geometry',
    'arrow': 'render.geometry',
    'box': 'render.geometry',
    'capsule': 'render.geometry',
    'cylinder': 'render.geometry',
    'grid_lines': 'render.geometry',
    'plane': 'render.geometry',
    'sphere': 'render.geometry',
    'FrameStats': 'render.gl',
    'Renderer': 'render.gl',
    'View': 'render.gl',
    'gl_context': 'render.gl',
    'Ground': 'render.ground',
    'draw_text': 'render.hud',
    'hud_lines': 'render.hud',
    'JointTree': 'render.joint_tree',
    'local_from_world': 'render.joint_tree',
    'world_from_local': 'render.joint_tree',
    'DirectionalLight': 'render.light',
    'Material': 'render.material',
    'AttributeStack': 'render.scene',
    'Camera': 'render.scene',
    'Drawable': 'render.scene',
    'Group': 'render.scene',
    'Light': 'render.scene',
    'Lines': 'render.scene',
    'MatrixStack': 'render.scene',
    'Node': 'render.scene',
    'Transform': 'render.scene',
    'collect': 'render.scene',
    'SymbolRow': 'render.table',
    'SymbolTable': 'render.table',
    'table_drawlist': 'render.table',
    'table_to_scene': 'render.table',
    'VideoWriter': 'render.video',
    'contact_sheet': 'render.video',
    'load_png': 'render.video',
    'read_video_info': 'render.video',
    'save_png': 'render.video',
    'write_video': 'render.video',
    'check_video': 'render.video_check',
    'VideoFormatWarning': 'render.video_format',
    'MarkerStyle': 'render.views',
    'MarkerView': 'render.views',
    'SkeletonStyle': 'render.views',
    'SkeletonView': 'render.views',
    'TrailView': 'render.views',
}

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
    "VideoFormatWarning",
    # output
    "VideoWriter",
    "View",
    "arrow",
    "box",
    "capsule",
    "check_video",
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


__getattr__ = lazy_getattr('render', _EXPORTS, globals())


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
