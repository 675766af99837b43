"""Scene graph: nodes with a local transform and children, traversed like the seed's matrix stack.

``draw_tree(node)``: *push* the matrix stack, *multiply* by ``node.local``, *draw* the node, *recurse*
into the children, *pop* (the seed's ``glPushMatrix; glMultMatrixf; draw; children; glPopMatrix``).
Colour and material ride down the tree the same way on an attribute stack (``glPushAttrib``): a node
without a colour draws in its nearest ancestor's.

World transforms are cached in the nodes: setting ``node.local`` marks that node and its subtree
dirty, and a traversal multiplies only for dirty nodes; clean ones reuse their cached ``world``
(``Node.world_updates`` counts the recomputations, so tests can see it).

Node kinds: :class:`Group` (children only), :class:`Transform` (a local transform),
:class:`Drawable` (a mesh and material under one or many instance transforms: ONE draw call per
mesh and material, whatever the number of nodes or instances), :class:`Lines`, :class:`Camera`,
:class:`Light`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from mocap.arrays import frozen_array
from render.camera import Intrinsics, PinholeCamera
from render.drawlist import BatchBuilder, DrawList, LineSet
from render.geometry import Mesh
from render.light import DirectionalLight
from render.material import DEFAULT_COLOR, DEFAULT_MATERIAL, Color, Material, as_color

__all__ = [
    "AttributeStack",
    "Camera",
    "Drawable",
    "Group",
    "Light",
    "Lines",
    "MatrixStack",
    "Node",
    "Transform",
    "collect",
]

_EYE = np.eye(4)
_EYE.flags.writeable = False


def _as_matrix(m: np.ndarray | None, what: str) -> np.ndarray:
    if m is None:
        return _EYE
    return frozen_array(m, shape=(4, 4), what=f"{what} (a transform)")


class MatrixStack:
    """The seed's matrix stack: ``push`` duplicates the top, ``multiply`` post-multiplies it."""

    def __init__(self, top: np.ndarray = _EYE) -> None:
        self._stack = [np.asarray(top, dtype=float)]

    @property
    def top(self) -> np.ndarray:
        return self._stack[-1]

    def push(self) -> None:
        self._stack.append(self._stack[-1])

    def pop(self) -> None:
        if len(self._stack) == 1:
            raise IndexError("MatrixStack.pop: stack underflow")
        self._stack.pop()

    def multiply(self, m: np.ndarray) -> None:
        self._stack[-1] = self._stack[-1] @ m

    def load(self, m: np.ndarray) -> None:
        self._stack[-1] = m


class AttributeStack:
    """The seed's attribute stack: ``push`` inherits every attribute the node does not set."""

    def __init__(self, color: Color = DEFAULT_COLOR, material: Material = DEFAULT_MATERIAL) -> None:
        self._stack: list[tuple[Color, Material]] = [(color, material)]

    @property
    def color(self) -> Color:
        return self._stack[-1][0]

    @property
    def material(self) -> Material:
        return self._stack[-1][1]

    def push(self, color: Color | None = None, material: Material | None = None) -> None:
        c, m = self._stack[-1]
        self._stack.append((c if color is None else color, m if material is None else material))

    def pop(self) -> None:
        if len(self._stack) == 1:
            raise IndexError("AttributeStack.pop: stack underflow")
        self._stack.pop()


class Node:
    """A scene-graph node: ``local`` (``parent_T_node``, 4x4), children, optional colour and material."""

    def __init__(self, *children: Node, local: np.ndarray | None = None, color: Color | None = None,
                 material: Material | None = None, name: str = "", visible: bool = True) -> None:
        self.name = name
        self.visible = visible
        self._local = _as_matrix(local, f"{type(self).__name__} {name!r}")
        self._color = None if color is None else as_color(color)
        self.material = material
        self._children: list[Node] = []
        self.parent: Node | None = None
        self._world = _EYE
        self._dirty = True
        #: how many times this node's world transform was (re)computed
        self.world_updates = 0
        self.add(*children)

    # -- structure ---------------------------------------------------------------------------------
    @property
    def children(self) -> tuple[Node, ...]:
        return tuple(self._children)

    def add(self, *children: Node) -> Node:
        """Append children (each may have only one parent: a tree). Returns ``self`` for chaining."""
        for child in children:
            if child.parent is not None:
                raise ValueError(f"node {child.name!r} already has a parent ({child.parent.name!r}); "
                                 "a scene graph is a tree: share the Mesh, not the node")
            node: Node | None = self
            while node is not None:
                if node is child:
                    raise ValueError(f"adding {child.name!r} under {self.name!r} would make a cycle")
                node = node.parent
            child.parent = self
            self._children.append(child)
            child._mark_subtree_dirty()
        return self

    def remove(self, child: Node) -> None:
        self._children.remove(child)
        child.parent = None
        child._mark_subtree_dirty()

    def iter_nodes(self) -> Iterator[Node]:
        """This node and its descendants, depth first, parents before children."""
        yield self
        for c in self._children:
            yield from c.iter_nodes()

    def find(self, name: str) -> Node:
        for n in self.iter_nodes():
            if n.name == name:
                return n
        raise KeyError(f"no node named {name!r} under {self.name!r}")

    # -- attributes --------------------------------------------------------------------------------
    @property
    def color(self) -> Color | None:
        return self._color

    @color.setter
    def color(self, value: Color | None) -> None:
        self._color = None if value is None else as_color(value)

    # -- transforms --------------------------------------------------------------------------------
    @property
    def local(self) -> np.ndarray:
        """``parent_T_node (4, 4)``, read-only; assign a new matrix to change it."""
        return self._local

    @local.setter
    def local(self, m: np.ndarray) -> None:
        self._local = _as_matrix(m, f"{type(self).__name__} {self.name!r}")
        self._invalidate()

    @property
    def world(self) -> np.ndarray:
        """``world_T_node (4, 4)``: cached; recomputed only if this node or an ancestor changed."""
        if self._dirty:
            parent_world = _EYE if self.parent is None else self.parent.world
            self._store_world(parent_world @ self._local)
        return self._world

    @property
    def dirty(self) -> bool:
        return self._dirty

    def _store_world(self, m: np.ndarray) -> None:
        m = np.array(m, dtype=float)
        m.flags.writeable = False
        self._world = m
        self._dirty = False
        self.world_updates += 1

    def _invalidate(self) -> None:
        # invariant: a dirty node's descendants are all dirty, so the walk can stop at one
        if self._dirty:
            return
        self._dirty = True
        for c in self._children:
            c._invalidate()

    def _mark_subtree_dirty(self) -> None:
        self._dirty = True
        for c in self._children:
            c._mark_subtree_dirty()

    def _emit(self, world: np.ndarray, attrs: AttributeStack, builder: BatchBuilder, out: DrawList) -> None:
        """Add what this node draws (nothing for a plain node)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {len(self._children)} children)"


class Group(Node):
    """A node that only groups its children (its local transform stays the identity by default)."""


class Transform(Node):
    """A node whose local transform places its subtree in its parent's frame."""

    def __init__(self, local: np.ndarray | None = None, *children: Node, **kw: object) -> None:
        super().__init__(*children, local=local, **kw)  # type: ignore[arg-type]


class Drawable(Node):
    """A mesh drawn under ``K`` instance transforms (relative to the node), in ONE draw call.

    ``instances (K, 4, 4)`` defaults to one identity instance. ``instance_colors (K, 3)`` override the
    inherited colour per instance; ``extends (K,)`` lengthen capsules (see :mod:`render.geometry`).
    Update the arrays every frame with :meth:`set_instances` (a skeleton's joints, markers, bones).
    """

    def __init__(self, mesh: Mesh, *, material: Material | None = None, color: Color | None = None,
                 instances: np.ndarray | None = None, instance_colors: np.ndarray | None = None,
                 extends: np.ndarray | None = None, local: np.ndarray | None = None, name: str = "",
                 visible: bool = True) -> None:
        if not isinstance(mesh, Mesh):
            raise TypeError(f"Drawable {name!r}: mesh must be a render.geometry.Mesh, got {type(mesh).__name__}")
        super().__init__(local=local, color=color, material=material, name=name or mesh.name, visible=visible)
        self.mesh = mesh
        self.set_instances(instances, instance_colors, extends)

    def set_instances(self, instances: np.ndarray | None = None, colors: np.ndarray | None = None,
                      extends: np.ndarray | None = None) -> None:
        """Replace the instance arrays (``node_T_instance (K, 4, 4)``, colours ``(K, 3)``, extends ``(K,)``)."""
        self.instances = None if instances is None else np.asarray(instances, dtype=float)
        k = 1 if self.instances is None else len(self.instances)
        if self.instances is not None and self.instances.shape[1:] != (4, 4):
            raise ValueError(f"Drawable {self.name!r}: instances must be (K, 4, 4), got {self.instances.shape}")
        self.instance_colors = None if colors is None else np.asarray(colors, dtype=float)
        if self.instance_colors is not None and self.instance_colors.shape != (k, 3):
            raise ValueError(f"Drawable {self.name!r}: instance colours must be ({k}, 3), "
                             f"got {self.instance_colors.shape}")
        self.extends = None if extends is None else np.asarray(extends, dtype=float)
        if self.extends is not None and self.extends.shape != (k,):
            raise ValueError(f"Drawable {self.name!r}: extends must be ({k},), got {self.extends.shape}")

    @property
    def n_instances(self) -> int:
        return 1 if self.instances is None else len(self.instances)

    def _emit(self, world: np.ndarray, attrs: AttributeStack, builder: BatchBuilder, out: DrawList) -> None:
        k = self.n_instances
        if k == 0:
            return
        t = world[None] if self.instances is None else world @ self.instances
        colors = self.instance_colors if self.instance_colors is not None else np.tile(attrs.color, (k, 1))
        extends = self.extends if self.extends is not None else np.zeros(k)
        builder.add(self.mesh, attrs.material, t, colors, extends)


class Lines(Node):
    """Unlit line segments ``(S, 2, 3)`` in the node's frame; colours ``(S, 3)`` or the inherited one."""

    def __init__(self, segments: np.ndarray | None = None, colors: np.ndarray | None = None, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.set_segments(np.zeros((0, 2, 3)) if segments is None else segments, colors)

    def set_segments(self, segments: np.ndarray, colors: np.ndarray | None = None) -> None:
        seg = np.asarray(segments, dtype=float)
        if seg.ndim != 3 or seg.shape[1:] != (2, 3):
            raise ValueError(f"Lines {self.name!r}: segments must be (S, 2, 3), got {seg.shape}")
        if colors is not None and np.shape(colors) != (len(seg), 3):
            raise ValueError(f"Lines {self.name!r}: colours must be ({len(seg)}, 3), got {np.shape(colors)}")
        self.segments = seg
        self.segment_colors = None if colors is None else np.asarray(colors, dtype=float)

    def _emit(self, world: np.ndarray, attrs: AttributeStack, builder: BatchBuilder, out: DrawList) -> None:
        if not len(self.segments):
            return
        seg = self.segments @ world[:3, :3].T + world[:3, 3]
        colors = self.segment_colors if self.segment_colors is not None else np.tile(attrs.color, (len(seg), 1))
        out.lines.append(LineSet(seg, colors))


class Camera(Node):
    """A pinhole camera; its pose is the node's world transform (OpenCV frame: x right, y down, z ahead)."""

    def __init__(self, intrinsics: Intrinsics, *, near: float = 0.05, far: float = 200.0, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.intrinsics, self.near, self.far = intrinsics, near, far

    def camera(self) -> PinholeCamera:
        return PinholeCamera(self.intrinsics, self.world, self.near, self.far)

    def _emit(self, world: np.ndarray, attrs: AttributeStack, builder: BatchBuilder, out: DrawList) -> None:
        out.cameras.append(PinholeCamera(self.intrinsics, world, self.near, self.far))


class Light(Node):
    """The directional light; ``light.direction`` is in the node's frame."""

    def __init__(self, light: DirectionalLight | None = None, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.light = light or DirectionalLight()

    def _emit(self, world: np.ndarray, attrs: AttributeStack, builder: BatchBuilder, out: DrawList) -> None:
        out.lights.append(self.light.rotated(world))


def collect(root: Node) -> DrawList:
    """Traverse ``root`` with a matrix stack and an attribute stack; return what to draw.

    Instances are grouped by (mesh, material) in first-seen order, so each pair is one draw call.
    """
    start = _EYE if root.parent is None else root.parent.world
    stack = MatrixStack(start)
    attrs = AttributeStack()
    chain = []  # attributes set above ``root`` still apply
    node = root.parent
    while node is not None:
        chain.append(node)
        node = node.parent
    for n in reversed(chain):
        attrs.push(n.color, n.material)
    builder = BatchBuilder()
    out = DrawList()

    def draw_tree(node: Node) -> None:
        if not node.visible:
            return
        stack.push()
        if node._dirty:
            stack.multiply(node._local)
            node._store_world(stack.top)
        else:
            stack.load(node._world)  # cached: nothing above changed
        attrs.push(node.color, node.material)
        node._emit(stack.top, attrs, builder, out)
        for child in node._children:
            draw_tree(child)
        attrs.pop()
        stack.pop()

    draw_tree(root)
    out.batches = builder.build()
    return out
