"""Rendering a mocap clip: side-by-side panels, a follow camera each, a HUD; frames or an MP4.

A :class:`Panel` holds arrays only (``world_T_joint (F, J, 4, 4)`` + ``parents (J,)``, markers
``(F, M, 3)`` with NaN gaps, model markers); :class:`ClipRenderer` turns output frame ``i`` into an
``(H, W, 3) uint8`` RGB image, and :func:`render_video` streams all of them to a video file.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mocap.arrays import frozen_array
from render.camera import Intrinsics, PinholeCamera
from render.colors import SKELETON_COLORS, marker_residuals, marker_rms
from render.errors import RenderError
from render.follow import follow_poses, framing_distance, smooth_path
from render.gl import Renderer, View
from render.hud import draw_text, hud_lines
from render.light import DirectionalLight
from render.residual_strip import StripBox, draw_residual_strip, strip_chart
from render.scene import Group
from render.video import VideoWriter
from render.views import MarkerStyle, MarkerView, SkeletonStyle, SkeletonView, TrailView

__all__ = ["ClipRenderer", "ClipSpec", "Panel", "render_video"]


def _frozen(a: np.ndarray, shape_tail: tuple[int, ...], what: str) -> np.ndarray:
    """A read-only float copy of ``a``, checked to be ``(F, *shape_tail)`` (-1 = any length)."""
    return frozen_array(a, shape=("F", *("N" if t == -1 else t for t in shape_tail)), what=f"Panel.{what}")


@dataclass(frozen=True, eq=False)
class Panel:
    """What one panel shows, as arrays over frames (any may be None, not all).

    world_T_joint : (F, J, 4, 4) metres, with ``parents`` (J,) int (-1 = root, parents first)
    markers : (F, M, 3) measured markers, metres, NaN where missing
    model_markers : (F, M, 3) where the fitted model puts the same markers (residual lines, colours)
    rms : (F,) metres, a per-frame marker RMS (e.g. from a fit report) to show in the HUD and the
        residual strip instead of the one computed from the model markers; NaN where unknown
    rms_threshold : metres, drawn as a dashed line in the residual strip (the fit's threshold)
    trail_joints : joints whose paths are drawn as fading trails
    """

    title: str = ""
    world_T_joint: np.ndarray | None = None
    parents: np.ndarray | None = None
    markers: np.ndarray | None = None
    model_markers: np.ndarray | None = None
    rms: np.ndarray | None = None
    rms_threshold: float | None = None
    skeleton_style: SkeletonStyle = field(default_factory=SkeletonStyle)
    marker_style: MarkerStyle = field(default_factory=MarkerStyle)
    trail_joints: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        w = self.world_T_joint
        if w is not None:
            w = np.array(w, dtype=float, copy=True)
            if w.ndim != 4 or w.shape[2:] != (4, 4):
                raise ValueError(f"Panel.world_T_joint: expected (F, J, 4, 4), got {w.shape}")
            if self.parents is None or np.shape(self.parents) != (w.shape[1],):
                raise ValueError(f"Panel: parents must be ({w.shape[1]},) to match world_T_joint")
            w.flags.writeable = False
            parents = np.array(self.parents, dtype=int)
            parents.flags.writeable = False
            object.__setattr__(self, "world_T_joint", w)
            object.__setattr__(self, "parents", parents)
        m = self.markers
        if m is not None:
            m = _frozen(m, (-1, 3), "markers")
            object.__setattr__(self, "markers", m)
        if self.model_markers is not None:
            mm = _frozen(self.model_markers, (-1, 3), "model_markers")
            if m is None or mm.shape != m.shape:
                raise ValueError(f"Panel.model_markers must have the shape of markers {None if m is None else m.shape}")
            object.__setattr__(self, "model_markers", mm)
        if w is None and m is None:
            raise ValueError("Panel: give world_T_joint (with parents) or markers, or both")
        if self.rms is not None:
            rms = _frozen(self.rms, (), "rms")
            if len(rms) != self.n_frames:  # values of another clip would label the wrong frames
                raise ValueError(f"Panel.rms has {len(rms)} values, the panel {self.n_frames} frames")
            object.__setattr__(self, "rms", rms)
        if self.rms_threshold is not None and not (np.isfinite(self.rms_threshold) and self.rms_threshold > 0):
            raise ValueError(f"Panel.rms_threshold must be positive metres, got {self.rms_threshold}")

    @property
    def n_frames(self) -> int:
        shown = self.world_T_joint if self.world_T_joint is not None else self.markers
        assert shown is not None  # __post_init__ refuses a panel with neither
        return int(shown.shape[0])

    def points(self) -> np.ndarray:
        """Everything drawn, ``(F, N, 3)`` metres (for framing and following)."""
        parts = []
        if self.world_T_joint is not None:
            parts.append(self.world_T_joint[..., :3, 3])
        if self.markers is not None:
            parts.append(self.markers)
        f = min(p.shape[0] for p in parts)
        return np.concatenate([p[:f] for p in parts], axis=1)

    def frame_rms(self) -> np.ndarray | None:
        """Marker RMS per frame ``(F,)`` metres: ``rms`` if given, else from the model markers."""
        if self.rms is not None:
            return self.rms
        if self.model_markers is not None and self.markers is not None:  # model markers come with markers
            return marker_rms(marker_residuals(self.markers, self.model_markers))
        return None


@dataclass(frozen=True)
class ClipSpec:
    """How a clip is rendered. Sizes in pixels, angles in radians, times in seconds."""

    width: int = 1280
    height: int = 720
    fps: float = 30.0
    samples: int = 0
    light: DirectionalLight = field(default_factory=DirectionalLight)
    fov_y: float = np.radians(40.0)
    follow_time: float = 0.6
    azimuth: float = np.radians(-60.0)
    elevation: float = np.radians(12.0)
    distance: float | None = None  # None: frame the subject
    hud: bool = True
    residual_strip: bool = True  # with the HUD, when a panel has per-frame RMS values
    clip_name: str = ""
    trail_length: int = 45

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"ClipSpec: size must be positive, got {self.width}x{self.height}")
        if not self.fps > 0:
            raise ValueError(f"ClipSpec: fps must be positive, got {self.fps}")


class _PanelScene:
    def __init__(self, panel: Panel, index: int, spec: ClipSpec, intrinsics: Intrinsics, rate: float) -> None:
        self.panel = panel
        self.root = Group(name=f"panel{index}")
        self.skeleton: SkeletonView | None = None
        self.markers: MarkerView | None = None
        if panel.world_T_joint is not None and panel.parents is not None:  # parents come with poses
            style = panel.skeleton_style
            if style == SkeletonStyle():  # default style: a colour per panel
                style = SkeletonStyle(bone_color=SKELETON_COLORS[index % len(SKELETON_COLORS)])
            self.skeleton = SkeletonView(panel.parents, style, name=f"panel{index}/skeleton")
            self.root.add(self.skeleton.node)
        if panel.markers is not None:
            self.markers = MarkerView(panel.marker_style, name=f"panel{index}/markers")
            self.root.add(self.markers.node)
        self.trails = None
        if panel.trail_joints and panel.world_T_joint is not None:
            self.trails = TrailView(panel.world_T_joint[:, list(panel.trail_joints)][..., :3, 3],
                                    length=int(spec.trail_length * rate / spec.fps))
            self.root.add(self.trails.node)
        pts = panel.points()
        if panel.world_T_joint is not None:
            centre = panel.world_T_joint[:, 0, :3, 3]
        else:
            with warnings.catch_warnings():  # frames without any marker: NaN, filled by smooth_path
                warnings.simplefilter("ignore", RuntimeWarning)
                centre = np.nanmean(pts, axis=1)
        target = smooth_path(centre, rate, spec.follow_time)
        finite = pts[np.isfinite(pts).all(axis=-1)]
        height = float(np.max(finite[:, 2])) if len(finite) else 1.0
        target[:, 2] = 0.5 * max(height, 0.2)  # a steady height: no bobbing with each step
        distance = spec.distance or framing_distance(max(height, 0.5) * 1.1, spec.fov_y, fill=0.6)
        self.cameras = follow_poses(target, distance=distance, azimuth=spec.azimuth, elevation=spec.elevation)
        self.intrinsics = intrinsics

    def update(self, f: int) -> PinholeCamera:
        p = self.panel
        f = min(f, p.n_frames - 1)
        if self.skeleton is not None and p.world_T_joint is not None:
            self.skeleton.update(p.world_T_joint[f])
        if self.markers is not None and p.markers is not None:
            self.markers.update(p.markers[f], None if p.model_markers is None else p.model_markers[f])
        if self.trails is not None:
            self.trails.update(f)
        return PinholeCamera(self.intrinsics, self.cameras[min(f, len(self.cameras) - 1)])


class ClipRenderer:
    """Renders output frame ``i`` (at ``spec.fps``) of panels sampled at ``rate`` frames per second."""

    def __init__(self, panels: Sequence[Panel], spec: ClipSpec = ClipSpec(), *, rate: float,
                 renderer: Renderer | None = None) -> None:
        if not panels:
            raise ValueError("ClipRenderer: no panels")
        if not rate > 0:
            raise ValueError(f"ClipRenderer: rate must be positive, got {rate}")
        self.spec, self.rate = spec, float(rate)
        n = len(panels)
        self.panel_width = spec.width // n
        if self.panel_width < 16:
            raise RenderError(f"ClipRenderer: {n} panels do not fit in {spec.width} pixels")
        k = Intrinsics.from_fov(self.panel_width, spec.height, spec.fov_y)
        self.scenes = [_PanelScene(p, i, spec, k, self.rate) for i, p in enumerate(panels)]
        self._owns_renderer = renderer is None
        self.renderer = renderer or Renderer(spec.width, spec.height, samples=spec.samples)
        if (self.renderer.width, self.renderer.height) != (spec.width, spec.height):
            raise RenderError(f"ClipRenderer: renderer is {self.renderer.width}x{self.renderer.height}, "
                              f"the spec {spec.width}x{spec.height}")
        self.n_source_frames = max(p.n_frames for p in panels)
        self._rms = [p.frame_rms() for p in panels]
        self._strip: np.ndarray | None = None

    def close(self) -> None:
        """Release the renderer's GPU objects if this clip created it."""
        if self._owns_renderer:
            self.renderer.release()

    def __enter__(self) -> ClipRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def n_frames(self) -> int:
        """Output frames: the clip's duration at ``spec.fps`` (first and last source frames included)."""
        duration = (self.n_source_frames - 1) / self.rate
        # within a thousandth of a frame counts as there: a BVH's rate (1 / a frame time with 6
        # decimals, 30.0003 Hz for 1/30 s) would otherwise drop the last frame when fps = rate
        return int(np.floor(duration * self.spec.fps + 1e-3)) + 1

    def source_frame(self, i: int) -> int:
        return int(min(round(i / self.spec.fps * self.rate), self.n_source_frames - 1))

    def render(self, i: int, out: np.ndarray | None = None) -> np.ndarray:
        """Output frame ``i`` as ``(H, W, 3) uint8`` RGB (into ``out`` if given)."""
        if not 0 <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range 0..{self.n_frames - 1}")
        return self.render_source(self.source_frame(i), out)

    def render_source(self, f: int, out: np.ndarray | None = None) -> np.ndarray:
        """Source frame ``f`` (at ``rate``) as ``(H, W, 3) uint8`` RGB."""
        if not 0 <= f < self.n_source_frames:
            raise IndexError(f"source frame {f} out of range 0..{self.n_source_frames - 1}")
        pw, h = self.panel_width, self.spec.height
        self.renderer.render_views([View(s.root, s.update(f), (k * pw, 0, pw, h), light=self.spec.light)
                                    for k, s in enumerate(self.scenes)])
        image = self.renderer.read(out)
        self._annotate(image, f)
        return image

    def _annotate(self, image: np.ndarray, f: int) -> None:
        pw, h = self.panel_width, self.spec.height
        for k, scene in enumerate(self.scenes):
            if k:
                image[:, k * pw - 1:k * pw + 1] = 60  # a divider between panels
            if scene.panel.title:
                draw_text(image[:, k * pw:(k + 1) * pw], [scene.panel.title], origin=(12, 8),
                          scale=max(0.45, h / 1000.0))
        if not self.spec.hud:
            return
        first = next((i for i, r in enumerate(self._rms) if r is not None), None)
        rms = None if first is None else self._rms[first]
        lines = hud_lines(clip=self.spec.clip_name or "clip", frame=f, n_frames=self.n_source_frames,
                          time=f / self.rate, rms=None if rms is None else rms[min(f, len(rms) - 1)])
        scale = max(0.4, h / 1300.0)
        draw_text(image, lines, origin=(12, h - int(len(lines) * 34 * scale) - 14), scale=scale)
        if k is not None and rms is not None and self.spec.residual_strip and len(rms) > 1:
            sw, sh = int(0.42 * pw), max(24, int(0.12 * h))
            box = StripBox(k * pw + pw - sw - 12, h - sh - 12, sw, sh)
            thr = self.scenes[k].panel.rms_threshold
            if self._strip is None:  # the card and curve, drawn once (values in mm, as shown)
                self._strip = strip_chart(rms * 1000.0, (sw, sh), threshold=None if thr is None else thr * 1000.0)
            draw_residual_strip(image, rms, f, box, threshold=thr, chart=self._strip)

    def output_frames(self, first: int = 0, last: int | None = None) -> range:
        """The output frames (for :func:`render_video`) showing source frames ``first..last`` (inclusive,
        at ``rate``; ``last`` None = the end): a short preview of a long clip, with the HUD still
        numbering frames and times from the start of the clip."""
        n = self.n_source_frames
        last = n - 1 if last is None else last
        if not 0 <= first <= last < n:
            raise RenderError(f"frame range {first}..{last}: the clip has source frames 0..{n - 1}")
        # the output frames whose shown source frame (source_frame: nearest in time) is in the range;
        # not first/rate*fps rounded: a BVH's rate (1 / a frame time of 6 decimals) is off by 1e-5
        shown = np.minimum(np.round(np.arange(self.n_frames) / self.spec.fps * self.rate), n - 1)
        start, stop = int(np.searchsorted(shown, first, "left")), int(np.searchsorted(shown, last, "right"))
        if stop <= start:
            raise RenderError(f"frame range {first}..{last} lasts less than one video frame at {self.spec.fps:g} fps")
        return range(start, stop)


def render_video(clip: ClipRenderer, path: str | Path, *, frames: Sequence[int] | None = None,
                 codec: str | None = None, progress: Callable[[int], None] | None = None) -> int:
    """Render ``frames`` (default all; :meth:`ClipRenderer.output_frames` for a range) of ``clip`` into
    a video at ``clip.spec.fps``; returns the count. The format follows the extension (``.mp4`` H.264,
    ``.webm`` VP9) or ``codec`` (:func:`render.video_format.video_format`).

    Rendering, read-back and HUD go into the writer's own buffers (no copies) while the previous
    frame encodes in the writer's encoder process. ``progress(n)`` is called after each frame.
    """
    spec = clip.spec
    indices = range(clip.n_frames) if frames is None else frames
    with VideoWriter(path, spec.fps, (spec.width, spec.height), codec=codec) as writer:
        for i in indices:
            buf = writer.buffer()
            clip.render(i, out=buf)
            writer.submit(buf)
            if progress is not None:
                progress(1)
    return writer.n_frames
