"""Import a file with Blender's own importer (default options) and dump joint world positions per frame.

Run with the Python of the Blender virtualenv (``.venv-blender``, PyPI's ``bpy``), not the project's:

    .venv-blender/bin/python tests/blender/dump_heads.py REQUEST.json OUT.json

``REQUEST.json``: ``{"file": path, "names": [...], "times": [...] (glTF only, seconds)}``.

* ``.bvh``: ``bpy.ops.import_anim.bvh`` with its defaults; every frame of the action is evaluated at
  the integer scene frames it was imported to (``frame_start`` 1, one BVH frame per scene frame: the
  importer does not change the scene's rate unless asked).
* ``.gltf``/``.glb``: ``bpy.ops.import_scene.gltf`` with its defaults; keys land at ``t · fps`` scene
  frames (the scene keeps its 24 fps), so each requested time is evaluated at that frame and subframe.

For each name, the world position (Blender units: the file's, Z up) of the pose bone's head, or of the
object's origin when the importer made an object (glTF nodes outside a skin). Writes
``{"blender": version, "fps": …, "frame_start": …, "frames": n, "names": [...], "heads": (N, J, 3),
"missing": [...], "interpolation": {...}}``.
"""

from __future__ import annotations

import json
import math
import sys

import bpy


def _bone_head(ob, pb):
    return ob.matrix_world @ pb.head


def _origin(ob, _=None):
    return ob.matrix_world.translation


def _locators(names):
    """``name -> (function, object, bone)`` for pose bones, then objects, with that name."""
    found = {}
    for ob in bpy.data.objects:
        if ob.type == "ARMATURE" and ob.pose is not None:
            for pb in ob.pose.bones:
                if pb.name in names and pb.name not in found:
                    found[pb.name] = (_bone_head, ob, pb)
    for ob in bpy.data.objects:
        if ob.name in names and ob.name not in found:
            found[ob.name] = (_origin, ob, None)
    return found


def _fcurve_facts():
    """What the importer made: interpolation modes, handle types and smoothing of the F-curves."""
    interp, handles, smoothing, n_keys = set(), set(), set(), []
    for action in bpy.data.actions:
        for layer in action.layers:
            for strip in layer.strips:
                for bag in strip.channelbags:
                    for fc in bag.fcurves:
                        smoothing.add(fc.auto_smoothing)
                        n_keys.append(len(fc.keyframe_points))
                        for kp in fc.keyframe_points:
                            interp.add(kp.interpolation)
                            handles.add(kp.handle_left_type)
    return {"interpolation": sorted(interp), "handle_types": sorted(handles), "auto_smoothing": sorted(smoothing),
            "max_keys_per_fcurve": max(n_keys, default=0)}


def main(request_path: str, out_path: str) -> int:
    with open(request_path) as f:
        req = json.load(f)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    path = req["file"]
    names = list(req["names"])
    if path.lower().endswith(".bvh"):
        bpy.ops.import_anim.bvh(filepath=path)
        action = next(iter(bpy.data.actions))
        first, last = (round(v) for v in action.frame_range)
        samples = [(f, 0.0) for f in range(first, last + 1)]
    else:
        bpy.ops.import_scene.gltf(filepath=path)
        fps = scene.render.fps / scene.render.fps_base
        samples = []
        for t in req["times"]:
            x = t * fps
            f = math.floor(x)
            samples.append((f, x - f))
    loc = _locators(set(names))
    heads = []
    for f, sub in samples:
        scene.frame_set(f, subframe=sub)
        heads.append([list(loc[n][0](*loc[n][1:])) if n in loc else [math.nan] * 3 for n in names])
    out = {"blender": bpy.app.version_string, "fps": scene.render.fps / scene.render.fps_base,
           "frame_start": samples[0][0] if samples else None, "frames": len(samples), "names": names,
           "missing": [n for n in names if n not in loc], "heads": heads, "fcurves": _fcurve_facts()}
    with open(out_path, "w") as f:
        json.dump(out, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
