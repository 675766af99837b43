"""OpenGL rendering with moderngl on a headless EGL context (Mesa llvmpipe works; no GPU needed).

:class:`Renderer` draws a scene graph (or a :class:`~render.drawlist.DrawList`) into an offscreen
framebuffer. Per view: a depth-only shadow-map pass from the one directional light, fitted around what
is drawn; then every (mesh, material) batch as ONE instanced draw call (Blinn-Phong, shadowed), the
line sets in one more, and last the ground (:mod:`render.ground_pass`), so the depth test skips the
ground hidden behind the figures. :meth:`Renderer.read` copies the pixels into a preallocated
``(H, W, 3) uint8`` RGB array, top row first.

Written for Mesa's llvmpipe (CPU rasteriser): few draw calls, instance buffers reused between frames,
shadow-map taps compiled out where not needed (llvmpipe runs both sides of a branch), and the first
draw that samples the shadow map issued while the frame holds nothing else (it waits for the shadow
pass, and llvmpipe flushes whatever the frame holds at that moment).

The context is created lazily on first use (:mod:`render.context`), so ``import render`` works on
machines without EGL.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from render.camera import PinholeCamera
from render.context import (
    gl_context,
    mat4_bytes,
    parking_framebuffer,
    set_uniforms,
    shader_source,
)
from render.drawlist import Batch, DrawList
from render.errors import RenderError
from render.geometry import Mesh
from render.ground import DEFAULT_GROUND, Ground, axis_triad
from render.ground_pass import GroundPass
from render.light import DEFAULT_LIGHT, DirectionalLight
from render.material import Color, as_color
from render.scene import Node, collect
from render.shadow import light_clip_T_world

if TYPE_CHECKING:  # the module imports without moderngl; the context is made at first use
    import moderngl

__all__ = ["BACKGROUND", "FrameStats", "Renderer", "View", "gl_context"]

BACKGROUND: Color = (0.93, 0.94, 0.96)
_INSTANCE_FLOATS = 20  # mat4 (16, column-major) + rgb (3) + extend (1)
_COLOR_COMPONENTS = 3  # RGB8 colour buffer: read back as (H, W, 3) without a conversion
@dataclass
class FrameStats:
    """What the last :meth:`Renderer.render` call drew: draw calls and instances per mesh name."""

    draw_calls: int = 0
    instances: int = 0
    batches: list[tuple[str, int]] = field(default_factory=list)  # (mesh name, instances), one per call

    def calls_for(self, mesh_name: str) -> list[int]:
        """Instance counts of the draw calls that drew meshes called ``mesh_name``."""
        return [k for name, k in self.batches if name == mesh_name]


@dataclass(frozen=True)
class View:
    """One view of a frame: a scene, its camera, where in the image, its ground and light."""

    scene: Node | DrawList
    camera: PinholeCamera | None = None
    viewport: tuple[int, int, int, int] | None = None
    ground: Ground | None = DEFAULT_GROUND
    light: DirectionalLight | None = None


@dataclass
class _Prepared:
    index: int
    draw: DrawList
    camera: PinholeCamera
    viewport: tuple[int, int, int, int]
    ground: Ground | None
    light: DirectionalLight
    batches: list[Batch]
    slots: list[_InstanceSlot]
    shadows: bool
    light_T_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    shadow_tex: moderngl.Texture | None = None  # set by _prepare


class _InstanceSlot:
    """A growable instance buffer and its two vertex arrays (main and shadow) for one batch key."""

    def __init__(self) -> None:
        self.capacity = 0
        # made on the first growth in Renderer._slot, released and remade on each later one
        self.buffer: moderngl.Buffer | None = None
        self.vao: moderngl.VertexArray | None = None
        self.shadow_vao: moderngl.VertexArray | None = None
        self.staging = np.zeros((0, _INSTANCE_FLOATS), np.float32)


class Renderer:
    """Offscreen renderer of ``width x height`` pixels; reuse one for every frame of a video.

    samples : MSAA samples (0 = off; 4 gives smooth edges at about 2.5 times the CPU time on llvmpipe)
    background : RGB clear colour (also the ground's fog colour)
    """

    def __init__(self, width: int, height: int, *, samples: int = 0, background: Color = BACKGROUND,
                 ctx=None) -> None:
        if width <= 0 or height <= 0:
            raise RenderError(f"Renderer: size must be positive, got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.samples = int(samples)
        self.background = as_color(background)
        self._ctx = ctx
        self._ready = False
        self.stats = FrameStats()
        self._pass = 0

    # -- setup -------------------------------------------------------------------------------------
    @property
    def ctx(self):
        """The moderngl context (created, with this renderer's programs and buffers, on first use)."""
        self._ensure_ready()
        return self._ctx

    def _ensure_ready(self) -> None:
        if self._ctx is None:
            self._ctx = gl_context()
        if not self._ready:
            self._setup()

    def _setup(self) -> None:
        ctx = self._ctx
        self._ready = True
        # variants of the lit programs: with shadow-map taps compiled in (index 1) and without;
        # the ground's for the plane (constant colour) and for its lines (a colour per vertex)
        self._mesh_progs, self._ground_progs = [], []
        for shadows in (0, 1):
            header = f"#version 330 core\n#define SHADOWS {shadows}\n" + shader_source("lighting.glsl")
            self._mesh_progs.append(ctx.program(vertex_shader=shader_source("mesh.vert"),
                                                fragment_shader=header + shader_source("mesh.frag")))
        for vertex_color in (0, 1):
            for shadows in (0, 1):
                header = (f"#version 330 core\n#define SHADOWS {shadows}\n#define VERTEX_COLOR {vertex_color}\n"
                          + shader_source("lighting.glsl"))
                self._ground_progs.append(ctx.program(vertex_shader=shader_source("ground.vert"),
                                                      fragment_shader=header + shader_source("ground.frag")))
        self._shadow_prog = ctx.program(vertex_shader=shader_source("shadow.vert"),
                                        fragment_shader=shader_source("shadow.frag"))
        self._line_prog = ctx.program(vertex_shader=shader_source("lines.vert"),
                                      fragment_shader=shader_source("lines.frag"))
        self._ground_pass = GroundPass(ctx, self._ground_progs)
        samples = min(self.samples, ctx.max_samples) if self.samples > 0 else 0
        size = (self.width, self.height)
        self._fbo = ctx.framebuffer(ctx.renderbuffer(size, _COLOR_COMPONENTS, samples=samples),
                                    ctx.depth_renderbuffer(size, samples=samples))
        self._resolve = (ctx.framebuffer(ctx.renderbuffer(size, _COLOR_COMPONENTS)) if samples else self._fbo)
        self._meshes: dict[int, tuple[Mesh, object, object]] = {}
        self._slots: dict[tuple, _InstanceSlot] = {}
        self._shadow_maps: dict[tuple[int, int], tuple[object, object]] = {}
        self._line_buffers: dict[int, list] = {}
        self._dummy_shadow = ctx.depth_texture((1, 1))
        self._dummy_shadow.compare_func = "<="

    def release(self) -> None:
        """Free the GPU objects (the shared context stays)."""
        if not self._ready:
            return
        # moderngl re-binds the last used framebuffer after creating one: never leave a deleted one
        # bound, or the next Renderer's setup raises GL_INVALID_OPERATION
        parking_framebuffer(self._ctx).use()
        for obj in self._all_gl_objects():
            obj.release()
        self._ready = False

    def _all_gl_objects(self) -> list:
        objs = [*self._mesh_progs, *self._ground_progs, self._shadow_prog, self._line_prog, self._dummy_shadow]
        objs += self._ground_pass.gl_objects()
        for fbo in {id(self._fbo): self._fbo, id(self._resolve): self._resolve}.values():
            objs += list(fbo.color_attachments) + ([fbo.depth_attachment] if fbo.depth_attachment else []) + [fbo]
        for _, vbo, ibo in self._meshes.values():
            objs += [vbo, ibo]
        for s in self._slots.values():
            objs += [s.vao, s.shadow_vao, s.buffer]
        for tex, fbo in self._shadow_maps.values():
            objs += [fbo, tex]
        for buf in self._line_buffers.values():
            objs += [o for o in buf[1:] if o is not None]
        return [o for o in objs if o is not None]

    def _mesh_buffers(self, mesh: Mesh) -> tuple:
        entry = self._meshes.get(id(mesh))
        if entry is None:
            ctx = self._ctx
            entry = (mesh, ctx.buffer(mesh.vertex_data().tobytes()), ctx.buffer(mesh.indices.tobytes()))
            self._meshes[id(mesh)] = entry  # holding ``mesh`` keeps its id unique
        return entry

    def _slot(self, batch: Batch, shadows: bool) -> _InstanceSlot:
        key = (id(batch.mesh), batch.material, self._pass, shadows)
        slot = self._slots.setdefault(key, _InstanceSlot())
        k = batch.n_instances
        if k > slot.capacity:
            ctx = self._ctx
            for obj in (slot.vao, slot.shadow_vao, slot.buffer):
                if obj is not None:
                    obj.release()
            slot.capacity = max(k, 2 * slot.capacity, 8)
            slot.staging = np.zeros((slot.capacity, _INSTANCE_FLOATS), np.float32)
            slot.buffer = ctx.buffer(reserve=slot.staging.nbytes, dynamic=True)
            _, vbo, ibo = self._mesh_buffers(batch.mesh)
            slot.vao = ctx.vertex_array(self._mesh_progs[int(shadows)], [
                (vbo, "3f 3f 1f", "in_position", "in_normal", "in_end"),
                (slot.buffer, "16f 3f 1f/i", "i_model", "i_color", "i_extend"),
            ], index_buffer=ibo, index_element_size=4)
            slot.shadow_vao = ctx.vertex_array(self._shadow_prog, [
                (vbo, "3f 12x 1f", "in_position", "in_end"),
                (slot.buffer, "16f 12x 1f/i", "i_model", "i_extend"),
            ], index_buffer=ibo, index_element_size=4)
        st = slot.staging[:k]
        st[:, :16] = batch.transforms.transpose(0, 2, 1).reshape(k, 16)
        st[:, 16:19] = batch.colors
        st[:, 19] = batch.extends
        assert slot.buffer is not None  # grown above: a batch drawn has instances
        slot.buffer.write(st)
        return slot

    def _shadow_map(self, size: int) -> tuple:
        key = (size, self._pass)
        if key not in self._shadow_maps:
            tex = self._ctx.depth_texture((size, size))
            tex.compare_func = "<="  # sampler2DShadow: compare, and filter the 2x2 results bilinearly
            tex.filter = (self._ctx.LINEAR, self._ctx.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            self._shadow_maps[key] = (tex, self._ctx.framebuffer(depth_attachment=tex))
        return self._shadow_maps[key]

    # -- drawing -----------------------------------------------------------------------------------
    def render(self, scene: Node | DrawList, camera: PinholeCamera | None = None, *,
               viewport: tuple[int, int, int, int] | None = None, clear: bool = True,
               ground: Ground | None = DEFAULT_GROUND, light: DirectionalLight | None = None) -> FrameStats:
        """Draw ``scene`` seen by ``camera`` (default: the scene's first Camera node).

        viewport : ``(x, y, w, h)`` pixels from the image's top-left corner (panels); the camera's
            intrinsics must be ``w x h``. ``clear=False`` keeps what earlier calls drew elsewhere.
        ground : :class:`~render.ground.Ground`, or None for none.
        light : overrides the scene's Light node (default light if the scene has none).
        """
        return self.render_views([View(scene, camera, viewport, ground, light)], clear=clear)

    def render_views(self, views: Sequence[View], *, clear: bool = True) -> FrameStats:
        """Draw several views (side-by-side panels) into one frame: every shadow pass first, then the
        main passes, so llvmpipe waits for the shadow maps once instead of once per panel."""
        self._ensure_ready()
        first = 0 if clear else self._pass + 1
        stats = FrameStats()
        prepared = [self._prepare(v, first + i, stats) for i, v in enumerate(views)]
        self._pass = first + len(views) - 1
        self._fbo.use()
        if clear:
            self._fbo.clear(*self.background, 1.0)
        for p in prepared:
            if not clear:
                self._fbo.clear(*self.background, 1.0, viewport=p.viewport)
            self._draw_view(p, stats)
        self.stats = stats
        return stats

    def _prepare(self, view: View, index: int, stats: FrameStats) -> _Prepared:
        """Collect the scene, check the camera, upload the instances, render the shadow map."""
        draw = collect(view.scene) if isinstance(view.scene, Node) else view.scene
        camera = view.camera or (draw.cameras[0] if draw.cameras else None)
        if camera is None:
            raise RenderError("Renderer.render: no camera given and the scene has no Camera node")
        x0, y0, w, h = (int(v) for v in (view.viewport or (0, 0, self.width, self.height)))
        vp = (x0, y0, w, h)
        k = camera.intrinsics
        if (k.width, k.height) != (vp[2], vp[3]):
            raise RenderError(f"Renderer.render: camera intrinsics are {k.width}x{k.height} but the viewport "
                              f"is {vp[2]}x{vp[3]}")
        light = view.light
        if light is None:
            if len(draw.lights) > 1:
                raise RenderError(f"only one directional light is supported; the scene has {len(draw.lights)}")
            light = draw.lights[0] if draw.lights else DEFAULT_LIGHT
        self._pass = index
        batches = [b for b in draw.batches if b.n_instances > 0]
        if view.ground is not None and view.ground.axes:
            batches.append(axis_triad(view.ground.axis_length))
        bounds = draw.bounds() if light.shadows else None
        shadows = bounds is not None
        slots = [self._slot(b, shadows) for b in batches]  # upload every instance array once
        p = _Prepared(index, draw, camera, vp, view.ground, light, batches, slots, shadows)
        if bounds is not None:
            centre, radius = bounds
            p.light_T_world = light_clip_T_world(light.direction, centre, max(radius, 0.25) * 1.05)
            p.shadow_tex = self._shadow_pass(batches, slots, light, p.light_T_world, stats)
        else:
            p.shadow_tex = self._dummy_shadow
        return p

    def _draw_view(self, p: _Prepared, stats: FrameStats) -> None:
        ctx = self._ctx
        self._pass = p.index
        ctx.viewport = p.viewport
        ctx.enable(ctx.DEPTH_TEST)
        light, camera = p.light, p.camera
        clip_T_world = camera.clip_T_world()
        assert p.shadow_tex is not None  # _prepare sets it
        p.shadow_tex.use(location=0)
        common = {
            "u_light_dir": tuple(light.direction),
            "u_light_color": tuple(np.multiply(light.color, light.intensity)),
            "u_sky": light.sky,
            "u_ground_ambient": light.ground,
            "u_eye": tuple(camera.position),
            "u_shadow_map": 0,
            "u_shadow_bias": 0.002,
        }
        view_bytes, light_bytes = mat4_bytes(clip_T_world), mat4_bytes(p.light_T_world)
        for prog in (*self._mesh_progs, *self._ground_progs):
            prog["u_clip_T_world"].write(view_bytes)
            light_uniform = prog.get("u_light_T_world", None)  # compiled out without shadows
            if light_uniform is not None:
                light_uniform.write(light_bytes)
            set_uniforms(prog, common)
        # meshes first: the first draw that samples the shadow map waits for the shadow pass (llvmpipe
        # flushes the scene being built at that moment, so it should hold no big ground yet), and
        # front-to-back order lets the depth test skip the ground pixels hidden behind figures
        ctx.enable(ctx.CULL_FACE)
        ctx.front_face = "cw"  # the projection mirrors y (see render.camera.projection_from_intrinsics)
        prog = self._mesh_progs[int(p.shadows)]
        for batch, slot in zip(p.batches, p.slots, strict=True):
            m = batch.material
            prog["u_material"].value = (m.ambient, m.diffuse, m.specular, m.shininess)
            prog["u_unlit"].value = bool(m.unlit)
            assert slot.vao is not None  # _prepare grew every slot
            slot.vao.render(instances=batch.n_instances)
            stats.draw_calls += 1
            stats.instances += batch.n_instances
            stats.batches.append((batch.mesh.name, batch.n_instances))
        ctx.disable(ctx.CULL_FACE)
        ctx.front_face = "ccw"
        self._draw_lines(p.draw, clip_T_world, stats)
        if p.ground is not None:
            stats.draw_calls += self._ground_pass.draw(p.index, p.ground, camera, light,
                                                       p.light_T_world if p.shadows else None, self.background)

    def _shadow_pass(self, batches: list[Batch], slots: list[_InstanceSlot], light: DirectionalLight,
                     light_T_world: np.ndarray, stats: FrameStats) -> moderngl.Texture:
        tex, fbo = self._shadow_map(light.shadow_size)
        ctx = self._ctx
        fbo.use()
        ctx.viewport = (0, 0, light.shadow_size, light.shadow_size)
        fbo.clear(depth=1.0)
        ctx.enable(ctx.DEPTH_TEST | ctx.CULL_FACE)  # closed meshes: back faces never set the depth
        ctx.front_face = "ccw"
        ctx.polygon_offset = (1.5, 2.0)
        self._shadow_prog["u_light_T_world"].write(mat4_bytes(light_T_world))
        for batch, slot in zip(batches, slots, strict=True):
            if batch.material.unlit or not batch.material.casts_shadow:
                continue
            assert slot.shadow_vao is not None  # _prepare grew every slot
            slot.shadow_vao.render(instances=batch.n_instances)
            stats.draw_calls += 1
        ctx.polygon_offset = (0.0, 0.0)
        ctx.disable(ctx.CULL_FACE)
        return tex

    def _draw_lines(self, draw: DrawList, clip_T_world: np.ndarray, stats: FrameStats) -> None:
        if not draw.lines:
            return
        seg = np.concatenate([ls.segments for ls in draw.lines])
        col = np.concatenate([ls.colors for ls in draw.lines])
        ok = np.isfinite(seg).all(axis=(1, 2))
        n = int(ok.sum())
        if n == 0:
            return
        entry = self._line_buffers.setdefault(self._pass, [0, None, None])
        if 2 * n > entry[0]:
            for obj in entry[1:]:
                if obj is not None:
                    obj.release()
            entry[0] = max(2 * n, 2 * entry[0], 64)
            entry[1] = self._ctx.buffer(reserve=entry[0] * 24, dynamic=True)
            entry[2] = self._ctx.vertex_array(self._line_prog, [(entry[1], "3f 3f", "in_position", "in_color")])
        data = np.empty((n, 2, 6), np.float32)
        data[:, :, :3] = seg[ok]
        data[:, :, 3:] = col[ok][:, None, :]
        entry[1].write(data)
        self._line_prog["u_clip_T_world"].write(mat4_bytes(clip_T_world))
        entry[2].render(self._ctx.LINES, vertices=2 * n)
        stats.draw_calls += 1

    # -- reading back ------------------------------------------------------------------------------
    def read(self, out: np.ndarray | None = None) -> np.ndarray:
        """The framebuffer as ``(H, W, 3) uint8`` RGB, top row first, written into ``out`` if given."""
        ctx = self.ctx
        if out is None:
            out = np.empty((self.height, self.width, 3), np.uint8)
        elif out.shape != (self.height, self.width, 3) or out.dtype != np.uint8 or not out.flags.c_contiguous:
            raise RenderError(f"Renderer.read: out must be a C-contiguous uint8 array of shape "
                              f"{(self.height, self.width, 3)}, got {out.dtype} {out.shape}")
        if self._resolve is not self._fbo:
            ctx.copy_framebuffer(self._resolve, self._fbo)
        self._resolve.read_into(out, components=3, alignment=1)
        return out

    def image(self, scene: Node | DrawList, camera: PinholeCamera | None = None, **kw) -> np.ndarray:
        """Render and read back in one call: a new ``(H, W, 3) uint8`` RGB image."""
        self.render(scene, camera, **kw)
        return self.read()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

