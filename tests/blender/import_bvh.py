"""Import a BVH into Blender (bpy) and print its bone head positions as JSON.

Run with the Python of a virtual environment that has bpy (it needs numpy < 2,
so it lives apart from padlc's):  python import_bvh.py FILE.bvh FRAMES_JSON OUT.json
FRAMES_JSON is a JSON list of BVH frame indices to sample.
"""

import json
import sys

import bpy


def main() -> None:
    path, frames_json, out = sys.argv[1], sys.argv[2], sys.argv[3]
    frames = json.loads(frames_json)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=path, global_scale=1.0, frame_start=1,
                            use_fps_scale=False, update_scene_fps=True, rotate_mode="NATIVE",
                            axis_forward="-Z", axis_up="Y")
    scene = bpy.context.scene
    arm = next(o for o in scene.objects if o.type == "ARMATURE")
    names = [b.name for b in arm.pose.bones]
    positions = {}
    for f in frames:
        scene.frame_set(1 + f)                 # BVH frame i is Blender frame 1 + i
        positions[str(f)] = [list(arm.matrix_world @ arm.pose.bones[n].head) for n in names]
    action = arm.animation_data.action if arm.animation_data else None
    first, last = (action.frame_range if action else (scene.frame_start, scene.frame_end))
    result = {"fps": scene.render.fps / scene.render.fps_base,
              "frame_start": int(round(first)), "frame_end": int(round(last)),
              "bones": names, "positions": positions}
    with open(out, "w", encoding="utf-8") as fh:
        json.dump(result, fh)


main()
