"""Import a USD stage into Blender (bpy) and print its joints' world positions as JSON.

Run with the Python of a virtual environment that has bpy (it needs numpy < 2,
so it lives apart from padlc's):  python import_usd.py FILE.usd FRAMES_JSON OUT.json
FRAMES_JSON is a JSON list of time codes to sample (padlc writes frame k at time
code k).  Blender's USD importer makes an armature per UsdSkel Skeleton, a bone per
joint (named after the joint path's last element), sets the scene's frame range and
rate from the stage, and turns a +Y-up stage into its own +Z up: a USD point
(x, y, z) is (x, -z, y) in Blender.
"""

import json
import sys

import bpy
from materials import base_colour as _base_colour  # beside this script


def main() -> None:
    path, frames_json, out = sys.argv[1], sys.argv[2], sys.argv[3]
    frames = json.loads(frames_json)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.wm.usd_import(filepath=path, set_frame_range=True, import_skeletons=True)
    arms = [o for o in scene.objects if o.type == "ARMATURE"]
    result = {"fps": scene.render.fps / scene.render.fps_base,
              "frame_range": [scene.frame_start, scene.frame_end], "armatures": {},
              "meshes": sorted(o.name for o in scene.objects if o.type == "MESH"),
              "base_colours": {m.name: _base_colour(m) for m in bpy.data.materials}}
    for arm in arms:
        names = [b.name for b in arm.pose.bones]
        positions = {}
        for f in frames:
            scene.frame_set(f)
            positions[str(f)] = [list(arm.matrix_world @ arm.pose.bones[n].head)
                                 for n in names]
        action = arm.animation_data.action if arm.animation_data else None
        rng = list(action.frame_range) if action else None
        result["armatures"][arm.name] = {"bones": names, "positions": positions,
                                         "frame_range": rng}
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(result, fh)


main()
