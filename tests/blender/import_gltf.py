"""Import a glTF/GLB into Blender (bpy) and print its joints' world positions as JSON.

Run with the Python of a virtual environment that has bpy (it needs numpy < 2,
so it lives apart from padlc's):  python import_gltf.py FILE.glb FPS FRAMES_JSON OUT.json
FRAMES_JSON is a JSON list of animation frame indices (time k / FPS) to sample.
Blender's glTF importer names each bone after its joint node, and turns glTF's
+Y up into its own +Z up: a glTF point (x, y, z) is (x, -z, y) in Blender.
"""

import json
import sys

import bpy
from materials import base_colour as _base_colour  # beside this script


def main() -> None:
    path, fps, frames_json, out = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
    frames = json.loads(frames_json)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    # the importer turns seconds into frames at the scene's rate: set it first
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    bpy.ops.import_scene.gltf(filepath=path)
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    result = {"fps": scene.render.fps / scene.render.fps_base, "armatures": {},
              "meshes": sorted(o.name for o in scene.objects if o.type == "MESH"),
              "base_colours": {m.name: _base_colour(m) for m in bpy.data.materials}}
    result["base_colours_at"] = {}
    for f in frames:                              # animated materials (KHR_animation_pointer)
        scene.frame_set(f)
        result["base_colours_at"][str(f)] = {m.name: _base_colour(m) for m in bpy.data.materials}
    for arm in arms:
        names = [b.name for b in arm.pose.bones]
        positions = {}
        for f in frames:
            scene.frame_set(f)                    # the importer puts time k / fps on frame k
            positions[str(f)] = [list(arm.matrix_world @ arm.pose.bones[n].head)
                                 for n in names]
        action = arm.animation_data.action if arm.animation_data else None
        rng = list(action.frame_range) if action else None
        result["armatures"][arm.name] = {"bones": names, "positions": positions,
                                         "frame_range": rng}
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(result, fh)


main()
