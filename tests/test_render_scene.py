"""Scene graph, symbol table, geometry, transforms, views: everything in render that needs no OpenGL."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import render
from render.colors import ResidualColors, marker_residuals, marker_rms, residual_colors
from render.drawlist import DrawList
from render.examples import Car, demo_walk, robot_arm_pose
from render.follow import fill_gaps, follow_poses, smooth_path
from render.geometry import Mesh, arrow, box, capsule, cylinder, grid_lines, plane, sphere
from render.joint_tree import JointTree, local_from_world, world_from_local
from render.material import Material
from render.scene import AttributeStack, Drawable, Group, Lines, MatrixStack, Transform, collect
from render.table import SymbolRow, SymbolTable, table_drawlist, table_to_scene
from render.transforms import (
    invert_rigid,
    look_at,
    matrix_from_axis_angle,
    matrix_from_euler_xyz,
    matrix_from_rotation_vector,
    matrix_from_scale,
    matrix_from_translation,
    rotation_vector_from_matrix,
    rotations_aligning_z,
)
from render.views import MarkerView, SkeletonView, bone_instances, point_instances, trail_segments


def random_rigid(rng: np.random.Generator, n: int) -> np.ndarray:
    return matrix_from_translation(rng.normal(0, 0.3, (n, 3))) @ matrix_from_axis_angle(
        rng.normal(size=(n, 3)), rng.uniform(-np.pi, np.pi, n))


def random_parents(rng: np.random.Generator, j: int) -> np.ndarray:
    return np.array([-1] + [int(rng.integers(0, i)) for i in range(1, j)])


# -- package ---------------------------------------------------------------------------------------
def test_all_names_exist():
    missing = [n for n in render.__all__ if not hasattr(render, n)]
    assert not missing
    assert len(set(render.__all__)) == len(render.__all__)


def test_import_render_needs_no_opengl():
    code = "import sys, render; sys.exit(1 if 'moderngl' in sys.modules or 'cv2' in sys.modules else 0)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# -- transforms ------------------------------------------------------------------------------------
def test_transform_properties():
    rng = np.random.default_rng(1)
    m = random_rigid(rng, 20)
    assert np.allclose(invert_rigid(m) @ m, np.eye(4), atol=1e-12)
    r = m[:, :3, :3]
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(matrix_from_axis_angle([0, 0, 1], 0.0), np.eye(4))
    # a quarter turn about Z takes +X to +Y (right-handed, column vectors)
    assert np.allclose(matrix_from_axis_angle([0, 0, 2.0], np.pi / 2)[:3, :3] @ [1, 0, 0], [0, 1, 0])
    rvec = np.array([0.3, -0.5, 1.1])
    assert np.allclose(rotation_vector_from_matrix(matrix_from_rotation_vector(rvec)), rvec)
    import cv2

    assert np.allclose(cv2.Rodrigues(rvec)[0], matrix_from_rotation_vector(rvec))
    e = np.array([0.2, -0.4, 0.9])
    expect = (matrix_from_axis_angle([1, 0, 0], e[0]) @ matrix_from_axis_angle([0, 1, 0], e[1])
              @ matrix_from_axis_angle([0, 0, 1], e[2]))
    assert np.allclose(matrix_from_euler_xyz(e), expect)
    assert np.allclose(matrix_from_scale([1, 2, 3]) @ [1, 1, 1, 1], [1, 2, 3, 1])


def test_rotations_aligning_z_and_look_at():
    d = np.array([[0, 0, 1.0], [1, 2, 3], [0, 0, -2], [0, 0, 0]])
    r = rotations_aligning_z(d)
    assert np.allclose(r[:3, :, 2], d[:3] / np.linalg.norm(d[:3], axis=1, keepdims=True))
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(r[3][:, 2], [0, 0, 1])
    w = look_at([0, -5, 1], [0, 0, 1])
    assert np.allclose(w[:3, 2], [0, 1, 0])  # forward
    assert np.allclose(w[:3, 1], [0, 0, -1])  # image down = world down
    assert np.allclose(w[:3, 0], [1, 0, 0])  # image right = +X


# -- geometry --------------------------------------------------------------------------------------
@pytest.mark.parametrize("mesh", [sphere(0.5), capsule(0.2, 0.5), cylinder(0.3, 1.0), box((1, 2, 3)), plane(2.0),
                                  arrow()], ids=lambda m: m.name)
def test_meshes_wind_outwards(mesh: Mesh):
    p = mesh.positions.astype(float)
    a, b, c = (p[mesh.indices[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    assert np.all(np.linalg.norm(face, axis=1) > 0), "degenerate triangles"
    assert np.all(np.einsum("ij,ij->i", face, mesh.normals[mesh.indices].sum(1)) > 0)
    assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    assert not mesh.positions.flags.writeable


def test_geometry_sizes_and_capsule_ends():
    s = sphere(0.5)
    assert np.allclose(np.linalg.norm(s.positions, axis=1), 0.5, atol=1e-6)
    c = capsule(0.1, 0.4)
    top = c.ends == 1
    assert c.positions[top, 2].min() >= 0.4 - 1e-6 and c.positions[~top, 2].max() <= 1e-6
    assert np.isclose(c.positions[:, 2].max(), 0.5) and np.isclose(c.positions[:, 2].min(), -0.1)
    assert np.allclose(np.abs(box((1, 2, 3)).positions).max(0), [0.5, 1, 1.5])
    g = grid_lines(2.0, 1.0)
    assert g.shape == (10, 2, 3) and np.all(g[..., 2] == 0)
    with pytest.raises(ValueError, match="index"):
        Mesh(np.zeros((3, 3)), np.ones((3, 3)), [[0, 1, 3]])
    with pytest.raises(ValueError, match="radius > 0"):
        sphere(-1.0)


# -- scene graph -----------------------------------------------------------------------------------
def test_matrix_and_attribute_stacks():
    st = MatrixStack()
    t = matrix_from_translation([1, 2, 3])
    st.push()
    st.multiply(t)
    assert np.allclose(st.top, t)
    st.pop()
    assert np.allclose(st.top, np.eye(4))
    with pytest.raises(IndexError):
        st.pop()
    at = AttributeStack()
    at.push(color=(1, 0, 0))
    at.push(material=Material(specular=0.0))
    assert at.color == (1, 0, 0) and at.material.specular == 0.0
    at.pop()
    at.pop()
    with pytest.raises(IndexError):
        at.pop()


def test_scene_graph_world_equals_forward_kinematics():
    """A random joint tree: the scene graph's composed world transforms equal the product of the
    local transforms along each root-to-joint path, to 1e-9, for every joint."""
    rng = np.random.default_rng(7)
    j = 30
    parents = random_parents(rng, j)
    local = random_rigid(rng, j)
    tree = JointTree(parents, local)
    collect(tree.root)
    for i in range(j):
        path = []
        k = i
        while k >= 0:
            path.append(local[k])
            k = parents[k]
        expect = np.linalg.multi_dot(path[::-1]) if len(path) > 1 else path[0]
        assert np.max(np.abs(tree.nodes[i].world - expect)) < 1e-9
    # and back: a tree built from the world transforms reproduces them
    world = world_from_local(local, parents)
    assert np.max(np.abs(JointTree.from_world(parents, world).world() - world)) < 1e-9
    assert np.max(np.abs(local_from_world(world, parents) - local)) < 1e-9


def test_scene_graph_matches_mocap_kinematics():
    import mocap.kinematics as kin
    import mocap.rigs as rigs
    from render.adapters import joint_tree

    rng = np.random.default_rng(3)
    for name in ("human", "robot_arm"):
        sk = rigs.load_rig(name).skeleton
        q = rng.uniform(-0.5, 0.5, (4, sk.n_dofs))
        fk = kin.forward_kinematics(sk, q)  # (F, J, 4, 4)
        for f in range(len(q)):
            tree = joint_tree(sk, q[f])
            assert np.max(np.abs(tree.world() - fk[f])) < 1e-9, name
            from_world = JointTree.from_world(sk.parents, fk[f])
            assert np.max(np.abs(from_world.world() - fk[f])) < 1e-9
        # the skeleton view draws its joint spheres exactly at the FK joint positions
        view = SkeletonView(sk.parents)
        view.update(fk[0])
        assert np.allclose(view.joints.instances[:, :3, 3], fk[0, :, :3, 3])


def test_world_transforms_are_cached_and_recomputed_only_below_a_change():
    car = Car()
    collect(car.root)
    nodes = list(car.root.iter_nodes())
    assert all(n.world_updates == 1 for n in nodes)
    collect(car.root)  # nothing changed: nothing recomputed
    assert all(n.world_updates == 1 for n in nodes)
    spin0 = car.spins[0]
    spin0.local = matrix_from_axis_angle([0, 1, 0], 0.3)
    collect(car.root)
    changed = {n.name for n in nodes if n.world_updates == 2}
    assert changed == {"spin0", "wheel0", "hub0"}
    car.set_time(1.0)  # moves the body: everything under it
    collect(car.root)
    assert {n.name for n in nodes if n.world_updates == 1} == {"car"}
    # the lazily computed world of a node agrees with the traversal
    car.body.local = matrix_from_translation([5, 0, 0])
    wheel = car.root.find("wheel2")
    assert wheel.dirty
    expect = car.body.local @ wheel.parent.parent.local @ wheel.parent.local @ wheel.local
    assert np.allclose(wheel.world, expect)


def test_attributes_are_inherited_down_the_tree():
    mesh = box()
    red, blue = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    shiny = Material(specular=1.0)
    root = Group(Transform(None, Drawable(mesh, name="inherits"), Drawable(mesh, color=blue, name="own")),
                 color=red, material=shiny)
    root.add(Drawable(mesh, instances=np.tile(np.eye(4), (2, 1, 1)), instance_colors=[[0, 1, 0], [0, 0, 0]]))
    dl = collect(root)
    assert len(dl.batches) == 1 and dl.batches[0].material == shiny
    assert dl.batches[0].colors.tolist() == [list(red), list(blue), [0, 1, 0], [0, 0, 0]]
    assert collect(Drawable(mesh)).batches[0].colors.tolist() == [list(render.material.DEFAULT_COLOR)]


def test_car_uses_one_wheel_mesh_four_times():
    car = Car()
    wheels = [n for n in car.root.iter_nodes() if n.name.startswith("wheel") and isinstance(n, Drawable)]
    assert len(wheels) == 4 and all(w.mesh is car.wheel_mesh for w in wheels)
    dl = collect(car.root)
    by_mesh = {b.mesh.name: b.n_instances for b in dl.batches}
    assert by_mesh == {"body-box": 2, "wheel": 4, "hub": 4}
    # the wheels roll: rotation about the axle (Y) by distance / radius
    car.set_time(0.5, speed=2.0)
    w = car.spins[1].world
    assert np.allclose(w[:3, :3], matrix_from_axis_angle([0, 1, 0], 1.0 / car.wheel_radius)[:3, :3])


def test_scene_graph_is_a_tree():
    a, b = Group(name="a"), Group(name="b")
    a.add(b)
    with pytest.raises(ValueError, match="already has a parent"):
        Group(b)
    with pytest.raises(ValueError, match="cycle"):
        b.add(a)
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        Transform(np.eye(3))


def test_symbol_table_rows_and_flat_scene_agree():
    table = SymbolTable((
        SymbolRow("cube", (1, 2, 0.5), (0.1, 0.2, 0.3), (1, 0, 0), (1, 0, 0)),
        SymbolRow("ball", (0.3, 0.3, 0.3), (0, 0, 0), (-1, 0.5, 0.3), (0, 1, 0)),
        SymbolRow("cube", (0.5, 0.5, 0.5), (0, 0, 1.0), (0, 1, 0.25), (0, 0, 1)),
    ))
    symbols = {"cube": box(), "ball": sphere()}
    direct = table_drawlist(table, symbols)
    graph = collect(table_to_scene(table, symbols))
    for a, b in zip(direct.batches, graph.batches, strict=True):
        assert a.mesh is b.mesh and np.allclose(a.transforms, b.transforms) and np.allclose(a.colors, b.colors)
    t = table.rows[0]
    expect = (matrix_from_translation(t.translation) @ matrix_from_axis_angle([1, 0, 0], 0.1)
              @ matrix_from_axis_angle([0, 1, 0], 0.2) @ matrix_from_axis_angle([0, 0, 1], 0.3)
              @ matrix_from_scale(t.scale))
    assert np.allclose(t.world_T_object(), expect)
    with pytest.raises(ValueError, match="unknown symbol 'cone'; the symbol table defines: ball, cube"):
        table_drawlist(SymbolTable((SymbolRow("cone"),)), symbols)


def test_drawlist_bounds():
    dl = collect(Group(Drawable(sphere(1.0), local=matrix_from_translation([2, 0, 0])),
                       Drawable(sphere(1.0), local=matrix_from_translation([-2, 0, 0]))))
    centre, radius = dl.bounds()
    assert np.allclose(centre, 0, atol=1e-6) and np.isclose(radius, 3.0, atol=1e-5)
    assert DrawList().bounds() is None


# -- mocap views -----------------------------------------------------------------------------------
def test_residual_colors_thresholds():
    bands = ResidualColors()
    c = residual_colors(np.array([0.0, 0.019, 0.020, 0.03, 0.040, 0.041, np.nan]), bands)
    ok, warn, bad, unk = bands.ok_color, bands.warn_color, bands.bad_color, bands.unknown_color
    assert [tuple(x) for x in c] == [ok, ok, ok, warn, warn, bad, unk]
    tight = ResidualColors(good=0.005, bad=0.01)
    assert tuple(residual_colors(np.array([0.008]), tight)[0]) == tight.warn_color
    with pytest.raises(ValueError, match="good <= bad"):
        ResidualColors(good=0.05, bad=0.01)


def test_marker_residuals_and_rms():
    measured = np.array([[[0, 0, 0], [1, 0, 0], [np.nan] * 3]], float)
    model = np.array([[[0.003, 0, 0.004], [1, 0, 0], [0, 0, 0]]], float)
    r = marker_residuals(measured, model)
    assert np.allclose(r[0, :2], [0.005, 0.0]) and np.isnan(r[0, 2])
    assert np.allclose(marker_rms(r), np.sqrt(0.005 ** 2 / 2))
    assert np.isnan(marker_rms(np.full((1, 3), np.nan))[0])


def test_marker_view_skips_missing_markers():
    view = MarkerView()
    measured = np.array([[0, 0, 1.0], [np.nan, np.nan, np.nan], [1, 0, 1], [0, 1, 1]])
    model = np.array([[0, 0, 1.01], [0, 0, 0], [np.nan] * 3, [0, 1.05, 1]])
    res = view.update(measured, model)
    assert view.measured.n_instances == 3 and view.model.n_instances == 3
    assert len(view.lines.segments) == 2  # only markers present in both
    assert np.allclose(res[[0, 3]], [0.01, 0.05]) and np.isnan(res[1]) and np.isnan(res[2])
    bands = view.style.bands
    assert [tuple(c) for c in view.measured.instance_colors] == [bands.ok_color, bands.unknown_color, bands.bad_color]
    t, kept = point_instances(measured, 0.02)
    assert kept.tolist() == [0, 2, 3] and np.allclose(t[:, 0, 0], 0.02)


def test_bones_join_parent_to_child():
    world, parents = robot_arm_pose(np.array([[0.3, 0.4, -0.8]]))
    t, ext, child = bone_instances(world[0], parents, 0.05)
    assert child.tolist() == [1, 2, 3]
    # the capsule's far end (extend along its +Z, in radius units) lands on the child joint
    far = t[:, :3, :3] @ np.array([0, 0, 1.0]) * ext[:, None] + t[:, :3, 3]
    assert np.allclose(far, world[0, child, :3, 3])
    assert np.allclose(t[:, :3, 3], world[0, parents[child], :3, 3])


def test_skeleton_view_is_two_instanced_drawables():
    d = demo_walk(5, 30.0)
    view = SkeletonView(d.parents)
    view.update(d.world_T_joint[2])
    dl = collect(view.node)
    assert [b.n_instances for b in dl.batches] == [20, 21]  # bones, joints: two draw calls
    with pytest.raises(ValueError, match="expected"):
        view.update(d.world_T_joint[2, :5])


def test_trails_fade_and_skip_gaps():
    p = np.zeros((10, 1, 3))
    p[:, 0, 0] = np.arange(10)
    p[5] = np.nan
    seg, col = trail_segments(p, 9, 6, (0.0, 0.0, 0.0), background=(1.0, 1.0, 1.0))
    assert len(seg) == 4  # frames 3..9 give 6 segments, 2 touch the gap
    assert np.all(np.diff(col[:, 0]) <= 0)  # newer segments are darker (nearer the trail colour)
    assert trail_segments(p, 0, 6, (0, 0, 0))[0].shape == (0, 2, 3)


def test_lines_node_transforms_segments():
    ln = Lines(np.array([[[0, 0, 0], [1, 0, 0]]], float), local=matrix_from_translation([0, 0, 2]))
    dl = collect(Group(ln, color=(1, 0, 0)))
    assert np.allclose(dl.lines[0].segments[0], [[0, 0, 2], [1, 0, 2]])
    assert dl.lines[0].colors.tolist() == [[1, 0, 0]]


def test_follow_camera_smooths_without_lag():
    rate = 60.0
    t = np.arange(240) / rate
    path = np.stack([1.2 * t, 0.03 * np.sin(2 * np.pi * 2 * t), 0 * t], 1)  # walking with a sway
    sm = smooth_path(path, rate, 0.5)
    mid = slice(60, 180)
    assert np.max(np.abs(sm[mid, 0] - path[mid, 0])) < 0.01  # no lag along the walk
    assert np.std(sm[mid, 1]) < 0.3 * np.std(path[mid, 1])  # the sway is smoothed out
    gaps = path.copy()
    gaps[10:20] = np.nan
    assert np.all(np.isfinite(fill_gaps(gaps)))
    poses = follow_poses(sm, distance=4.0)
    assert poses.shape == (240, 4, 4)
    assert np.allclose(np.linalg.norm(poses[:, :3, 3] - sm, axis=1), 4.0)
    assert np.allclose(np.einsum("fi,fi->f", poses[:, :3, 2], (sm - poses[:, :3, 3]) / 4.0), 1.0)


def test_panel_validation():
    from render.clip import Panel

    d = demo_walk(4, 30.0)
    with pytest.raises(ValueError, match="parents"):
        Panel(world_T_joint=d.world_T_joint)
    with pytest.raises(ValueError, match="shape of markers"):
        Panel(markers=d.markers, model_markers=d.model_markers[:, :3])
    with pytest.raises(ValueError, match="give world_T_joint"):
        Panel()
    p = Panel("x", d.world_T_joint, d.parents, d.markers, d.model_markers)
    assert not p.world_T_joint.flags.writeable and p.n_frames == 4
    assert p.frame_rms().shape == (4,)


def test_report_rms():
    from render.adapters import report_rms, resample_nearest

    report = {"residuals": {"rms_mm": 3.0, "per_frame_rms_mm": [1.0, None, 3.0]}}
    r = report_rms(report)
    assert np.allclose(r[[0, 2]], [0.001, 0.003]) and np.isnan(r[1])
    assert report_rms({"nothing": 1}) is None
    x = np.arange(10.0)[:, None]
    y = resample_nearest(x, 100.0, 50.0, 6)
    assert y[:5, 0].tolist() == [0, 2, 4, 6, 8] and np.isnan(y[5, 0])
