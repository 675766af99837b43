"""The interactive viewer: a local web server and a three.js page to scrub, compare and pose motions.

``serve(paths)`` reads motions (BVH, glTF), captures (C3D, TRC), fit reports and rigs
(:mod:`~retarget.viewer.scene`), starts a token-protected server on 127.0.0.1
(:mod:`~retarget.viewer.server`) and opens the page; dragging a joint there runs the posing IK of
:mod:`~retarget.viewer.posing` on the server. :func:`show` does the same inside Jupyter.
The CLI is :mod:`retarget.cli.view` (``retarget view``).
"""

from retarget.viewer.notebook import show, stop_all
from retarget.viewer.posing import (
    DragResult,
    JointModel,
    PoseEditor,
    movable_dofs,
    solve_drag,
)
from retarget.viewer.protocol import ProtocolError, parse_message
from retarget.viewer.scene import Actor, Scene, load_scene
from retarget.viewer.server import ViewerError, ViewerServer, find_three, serve

__all__ = [
    "Actor", "DragResult", "JointModel", "PoseEditor", "ProtocolError", "Scene", "ViewerError", "ViewerServer",
    "find_three", "load_scene", "movable_dofs", "parse_message", "serve", "show", "solve_drag", "stop_all",
]
