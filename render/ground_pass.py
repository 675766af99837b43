"""Drawing the ground with OpenGL: the plane (shadowed only where shadows can fall) and its grid lines."""

from __future__ import annotations

import numpy as np

from render.camera import PinholeCamera
from render.context import set_uniforms
from render.ground import Ground, ground_centre, ground_lines, ground_quad
from render.light import DirectionalLight
from render.material import Color
from render.shadow import shadow_footprint

__all__ = ["GroundPass"]

_CORNERS = np.array([[-1.0, -1.0], [1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])


class GroundPass:
    """Buffers and draw calls of the ground, one set per view (panel) of a frame.

    ``programs`` are the ground programs: plane without and with shadow-map taps, then lines
    without and with them.
    """

    def __init__(self, ctx, programs: list) -> None:
        self._ctx, self._progs = ctx, programs
        self._plane, self._lines = programs[:2], programs[2:]
        self._views: dict[int, dict] = {}

    def draw(self, view: int, ground: Ground, camera: PinholeCamera, light: DirectionalLight,
             light_T_world: np.ndarray | None, background: Color) -> int:
        """Draw the plane, then its grid lines over it; returns the number of draw calls.

        With shadows, the plane is drawn in two parts: with shadow-map taps only where shadows can
        fall (the footprint), then the whole square without them, pushed back by a polygon offset so
        that it loses wherever the footprint was drawn. The grid lines lie on top (no offset)."""
        ctx = self._ctx
        centre = ground_centre(camera.world_T_camera, ground)
        square = centre + ground.extent * _CORNERS
        quads = [(0, square)]
        if light_T_world is not None:
            footprint = shadow_footprint(light_T_world)
            quads = [(1, square)] if footprint is None else [(1, footprint), (0, square)]
        m = ground.material
        # the plane's normal is +Z: its Blinn-Phong terms are the same everywhere (no specular)
        ambient = m.ambient * np.asarray(light.sky)
        direct = m.diffuse * max(-light.direction[2], 0.0) * light.intensity * np.asarray(light.color)
        base = np.asarray(ground.base)
        start, end = ground.fog_range
        fog_z = camera.camera_T_world[2].copy()  # camera depth of a world point, as a linear form
        fog_z[3] -= start
        fog_z /= max(end - start, 1e-6)
        for p in self._progs:
            set_uniforms(p, {"u_fog": background, "u_fog_z": tuple(fog_z),
                             "u_ambient_light": tuple(ambient), "u_direct_light": tuple(direct),
                             "u_lit": tuple(base * (ambient + direct)), "u_lit_ambient": tuple(base * ambient)})
        g = self._buffers(view)
        ctx.disable(ctx.CULL_FACE)
        for k, (variant, corners) in enumerate(quads):
            g["quad"][variant].write(ground_quad(corners, ground.base))
            ctx.polygon_offset = (1.0 + k, 4.0 * (1 + k))  # the plane below its lines; footprint first
            g["quad_vao"][variant].render(ctx.TRIANGLE_STRIP, vertices=4)
        ctx.polygon_offset = (0.0, 0.0)
        key = (tuple(centre), ground.extent, ground.line_extent, ground.spacing, ground.line)
        if g["lines_key"] != key:  # the grid only changes when its snapped centre moves
            lines = ground_lines(centre, ground)
            if lines.nbytes > g["lines"].size:
                g["lines"].orphan(lines.nbytes)
            g["lines"].write(lines)
            g["lines_key"], g["n_lines"] = key, len(lines)
        g["lines_vao"][int(light_T_world is not None)].render(ctx.LINES, vertices=g["n_lines"])
        return len(quads) + 1

    def _buffers(self, view: int) -> dict:
        if view not in self._views:
            ctx = self._ctx
            quads = [ctx.buffer(reserve=4 * 5 * 4, dynamic=True) for _ in range(2)]
            lines = ctx.buffer(reserve=4096 * 20, dynamic=True)
            plane_fmt = ("2f 12x", "in_position")  # the plane's colour is a uniform
            line_fmt = ("2f 3f", "in_position", "in_color")
            self._views[view] = {
                "quad": quads,
                "quad_vao": [ctx.vertex_array(p, [(q, *plane_fmt)]) for p, q in zip(self._plane, quads, strict=True)],
                "lines": lines,
                "lines_vao": [ctx.vertex_array(p, [(lines, *line_fmt)]) for p in self._lines],
                "lines_key": None, "n_lines": 0,
            }
        return self._views[view]

    def gl_objects(self) -> list:
        """Everything to release (vertex arrays before their buffers)."""
        objs = []
        for g in self._views.values():
            objs += [*g["quad_vao"], *g["lines_vao"], *g["quad"], g["lines"]]
        return objs
