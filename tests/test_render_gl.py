"""Rendering with OpenGL (headless EGL): projection against OpenCV, depth test, instancing, golden image."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from render.camera import Intrinsics, PinholeCamera
from render.clip import ClipRenderer, ClipSpec, Panel
from render.errors import GLContextError, RenderError
from render.examples import Car, RobotArmScene, SkeletonScene, demo_walk, robot_arm_pose
from render.geometry import box, sphere
from render.gl import Renderer, View, gl_context
from render.light import DirectionalLight
from render.material import UNLIT
from render.scene import Drawable, Group, Light
from render.table import SymbolRow, SymbolTable, table_drawlist, table_to_scene
from render.transforms import matrix_from_translation
from render.video import load_png, save_png

pytestmark = pytest.mark.gl
DATA = Path(__file__).parent / "data"
BLACK = (0.0, 0.0, 0.0)


def unlit_sphere(centre, radius, color=(1.0, 1.0, 1.0)) -> Drawable:
    return Drawable(sphere(radius, n_lat=32, n_lon=64), material=UNLIT, color=color,
                    local=matrix_from_translation(centre))


def centroid(mask: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(mask)
    return np.array([u.mean(), v.mean()])


@pytest.fixture(scope="module")
def small_renderer(gl_ctx):
    with Renderer(320, 240, background=BLACK, ctx=gl_ctx) as r:
        yield r


@pytest.fixture
def small(gl, small_renderer):
    """A 320x240 renderer shared by the module; ``gl`` checks ctx.error around each test."""
    return small_renderer


def test_sphere_centroid_matches_cv2_project_points(gl):
    import cv2

    k = Intrinsics(640, 480, fx=820.0, fy=760.0, cx=301.3, cy=255.7)
    rvec, tvec = np.array([0.25, -0.4, 0.1]), np.array([0.2, -0.1, 3.0])
    camera = PinholeCamera.from_rvec_tvec(k, rvec, tvec)
    centre_cam = np.array([[0.15, -0.1, 2.5], [-0.6, 0.35, 3.2], [0.0, 0.0, 2.0]])  # in front of the camera
    points = centre_cam @ camera.world_T_camera[:3, :3].T + camera.world_T_camera[:3, 3]
    with Renderer(640, 480, background=BLACK, ctx=gl) as r:
        for p in points:
            image = r.image(unlit_sphere(p, 0.05), camera, ground=None, light=DirectionalLight(shadows=False))
            mask = image[..., 0] > 127
            assert mask.sum() > 200
            expect = cv2.projectPoints(p[None], rvec, tvec, k.K, None)[0].reshape(2)
            assert np.linalg.norm(centroid(mask) - expect) < 1.0, (centroid(mask), expect)
            assert np.allclose(camera.project(p), expect, atol=1e-9)
    # rvec/tvec round trip through the camera pose
    r2, t2 = camera.rvec_tvec()
    assert np.allclose(r2, rvec) and np.allclose(t2, tvec)


def test_nearer_object_hides_farther_one(small):
    camera = PinholeCamera.looking_at(Intrinsics.from_fov(320, 240), [0, -5, 1], [0, 0, 1])
    near = unlit_sphere([0, -3, 1], 0.2, (1.0, 0.0, 0.0))
    far = unlit_sphere([0, 0, 1], 0.8, (0.0, 0.0, 1.0))
    for order in ((near, far), (far, near)):  # the draw order must not matter
        scene = Group(*[Drawable(n.mesh, material=UNLIT, color=n.color, local=n.local) for n in order])
        img = small.image(scene, camera, ground=None, light=DirectionalLight(shadows=False)).astype(int)
        u, v = np.round(camera.project([0, 0, 1])).astype(int)
        assert tuple(img[v, u]) == (255, 0, 0)  # the near red sphere in front
        assert tuple(img[v, u + 40]) == (0, 0, 255)  # the far blue one around it
        assert tuple(img[5, 5]) == (0, 0, 0)


def test_car_wheels_are_one_draw_call_of_four_instances(small):
    car = Car()
    car.set_time(0.4)
    stats = small.render(car.scene(Intrinsics.from_fov(320, 240)))
    assert stats.calls_for("wheel") == [4]
    assert stats.calls_for("hub") == [4]
    assert stats.calls_for("body-box") == [2]
    # main pass: 3 car batches + axes; shadow pass: the same 4; no line sets
    assert stats.draw_calls == 4 + 4 + 2 + 1  # + the ground: two quads and the grid lines


def test_still_matches_reference_image(gl):
    """The car, a skeleton and markers with shadows on the ground grid, against tests/data."""
    ref = DATA / "render_reference.png"
    image = reference_image(gl)
    if os.environ.get("RENDER_UPDATE_REFERENCE") or not ref.exists():
        if not os.environ.get("RENDER_UPDATE_REFERENCE"):
            pytest.fail(f"{ref} is missing; run with RENDER_UPDATE_REFERENCE=1 once to create it")
        save_png(ref, image)
    expect = load_png(ref)
    assert expect.shape == image.shape
    diff = np.abs(expect.astype(int) - image.astype(int))
    assert diff.mean() < 1.0, f"mean abs difference {diff.mean():.3f} (of 255)"
    assert (diff.max(axis=2) > 40).mean() < 0.005


def reference_image(ctx) -> np.ndarray:
    car = Car()
    car.set_time(0.25)
    d = demo_walk(3, 30.0, rng=np.random.default_rng(5))
    shift = np.array([1.2, -2.0, 0.0])  # the figure stands in front of the car, to its right
    skel = SkeletonScene(matrix_from_translation(shift) @ d.world_T_joint, d.parents, d.markers + shift,
                         d.model_markers + shift)
    skel.set_frame(1)
    scene = Group(car.root, skel.root, Light(DirectionalLight(shadow_size=512)))
    camera = PinholeCamera.looking_at(Intrinsics.from_fov(320, 240), [5.5, -6.0, 2.6], [0.6, -0.6, 0.6])
    with Renderer(320, 240, ctx=ctx) as r:
        return r.image(scene, camera)


def test_symbol_table_renders_like_the_flat_scene_graph(small):
    table = SymbolTable((
        SymbolRow("cube", (1.0, 0.6, 0.5), (0.1, 0.2, 0.7), (0.5, 0.0, 0.25), (0.9, 0.2, 0.1)),
        SymbolRow("ball", (0.4, 0.4, 0.4), (0.0, 0.0, 0.0), (-0.8, 0.4, 0.4), (0.1, 0.7, 0.2)),
        SymbolRow("cube", (0.3, 0.3, 0.9), (0.0, 0.0, 0.5), (0.0, 1.0, 0.45), (0.2, 0.3, 0.9)),
    ))
    symbols = {"cube": box(), "ball": sphere()}
    camera = PinholeCamera.looking_at(Intrinsics.from_fov(320, 240), [3, -4, 2.5], [0, 0.3, 0.3])
    a = small.image(table_drawlist(table, symbols), camera)
    b = small.image(table_to_scene(table, symbols), camera)
    assert np.abs(a.astype(int) - b.astype(int)).mean() < 0.01
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50  # it did draw something


def test_shadows_darken_the_ground_under_an_object(small):
    """A floating box under a light shining straight down: the ground right below it is darker with
    shadows on than off; a ground point well away from it is not."""
    side = PinholeCamera.looking_at(Intrinsics.from_fov(320, 240), [-3.0, -3.0, 2.0], [1.2, 0, 0])
    blocker = Group(Drawable(box((0.6, 0.6, 0.2)), local=matrix_from_translation([1.2, 0, 1.0])))
    down = (0.0, 0.0, -1.0)
    lit = small.image(blocker, side, light=DirectionalLight(direction=down, shadows=False)).astype(int)
    dark = small.image(blocker, side, light=DirectionalLight(direction=down, shadow_size=256)).astype(int)
    u, v = np.round(side.project([1.2, 0.0, 0.0])).astype(int)  # the ground under the box
    assert dark[v, u].sum() < lit[v, u].sum() - 60
    u, v = np.round(side.project([-0.5, 1.0, 0.0])).astype(int)  # open ground
    assert abs(dark[v, u].sum() - lit[v, u].sum()) <= 3


def test_panels_and_clip_renderer(gl):
    d = demo_walk(20, 30.0)
    panels = [Panel("source", d.world_T_joint, d.parents, d.markers, d.model_markers, trail_joints=(8,)),
              Panel("target", d.world_T_joint, d.parents)]
    with Renderer(320, 180, ctx=gl) as r:
        clip = ClipRenderer(panels, ClipSpec(width=320, height=180, fps=15.0, clip_name="t"), rate=30.0, renderer=r)
        assert clip.n_frames == 10 and clip.source_frame(9) == 18
        image = clip.render(3)
        assert image.shape == (180, 320, 3)
        left, right = image[:, :160].astype(int), image[:, 160:].astype(int)
        assert np.abs(left - right).mean() > 1.0  # markers, trails and colours differ
        present = int(np.isfinite(d.markers[clip.source_frame(3)]).all(axis=1).sum())
        # per panel one call per mesh and material: joints, bones; measured and model markers
        assert r.stats.calls_for("sphere1") == [21, 21] and r.stats.calls_for("capsule1") == [20, 20]
        assert r.stats.calls_for("sphere0") == [present, 40]
        out = np.empty_like(image)
        assert clip.render(3, out) is out and np.array_equal(out, image)


def test_robot_arm_scene_renders(small):
    angles = np.stack([np.linspace(0, 1, 5), np.linspace(0.2, 0.8, 5), np.linspace(-0.5, -1.2, 5)], 1)
    world, parents = robot_arm_pose(angles)
    arm = RobotArmScene(world, parents)
    camera = PinholeCamera.looking_at(Intrinsics.from_fov(320, 240), [2, -2, 1.2], [0, 0, 0.6])
    for f in (0, 4):
        arm.set_frame(f)
        img = small.image(arm.root, camera, ground=None)  # on black: only the arm is drawn
        tip = np.round(camera.project(world[f, 3, :3, 3])).astype(int)
        assert img[tip[1], tip[0]].astype(int).sum() > 30  # the tool end is drawn where FK puts it
        assert img[5, 5].sum() == 0
    assert arm.view.bones.n_instances == 3 and arm.n_frames == 5


def test_msaa_smooths_edges(gl):
    camera = PinholeCamera.looking_at(Intrinsics.from_fov(160, 120), [0, -4, 1], [0, 0, 1])
    scene = unlit_sphere([0, 0, 1], 0.6)
    images = []
    for samples in (0, 4):
        with Renderer(160, 120, samples=samples, background=BLACK, ctx=gl) as r:
            images.append(r.image(scene, camera, ground=None, light=DirectionalLight(shadows=False)))
    levels = [len(np.unique(im[..., 0])) for im in images]
    assert levels[0] <= 2 < levels[1]


def test_renderer_errors(small):
    k = Intrinsics.from_fov(100, 100)
    with pytest.raises(RenderError, match="100x100 but the viewport is 320x240"):
        small.render(Group(), PinholeCamera(k))
    with pytest.raises(RenderError, match="no camera"):
        small.render(Group())
    with pytest.raises(RenderError, match="only one directional light"):
        small.render(Group(Light(), Light()), PinholeCamera(Intrinsics.from_fov(320, 240)))
    with pytest.raises(RenderError, match="C-contiguous uint8"):
        small.read(np.empty((240, 320, 3), np.float32))
    stats = small.render_views([View(Group(), PinholeCamera(Intrinsics.from_fov(160, 240)), (0, 0, 160, 240)),
                                View(Group(), PinholeCamera(Intrinsics.from_fov(160, 240)), (160, 0, 160, 240))])
    assert stats.draw_calls == 2 * (1 + 2)  # axes, ground quad, grid lines (no shadow pass: nothing to cast)


def test_missing_egl_is_a_clear_error(monkeypatch, gl):
    import moderngl

    def fail(**kw):
        raise RuntimeError("libEGL.so.1: cannot open shared object file")

    monkeypatch.setattr(moderngl, "create_standalone_context", fail)
    with pytest.raises(GLContextError, match="libegl1 libgl1-mesa-dri libegl-mesa0") as info:
        gl_context(fresh=True)
    assert "libEGL.so.1" in str(info.value)
    from mocap.errors import MocapError

    assert isinstance(info.value, MocapError)
