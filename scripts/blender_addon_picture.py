"""The picture of the Blender add-on in docs/tools.md (docs/images/blender_addon.png): the demo take
029_grasp_ball imported, its ball, a synthesis against a running server, the panel, frame 380.
Blender needs a window, so it runs under Xvfb (Debian's xvfb), from a saved empty file (no splash):

    build/service/fingersynth-server --db out/democap.h5 --listen 127.0.0.1:0 --port-file /tmp/fs.port &
    blender -b --factory-startup --python-expr \
        "import bpy; bpy.ops.wm.save_as_mainfile(filepath='/tmp/empty.blend')"
    HOME=$(mktemp -d) xvfb-run -a -s "-screen 0 1600x900x24" blender --factory-startup /tmp/empty.blend \
        --python scripts/blender_addon_picture.py -- --zip build/clients/blender/fingersynth_blender.zip \
        --takes out/democap/takes --port-file /tmp/fs.port --out /tmp/blender_addon.png

(then cropped to the 3D view and its sidebar and scaled by 0.8 for the docs).
"""
import argparse
import math
import os
import sys

import bpy

_p = argparse.ArgumentParser()
_p.add_argument("--zip", required=True)
_p.add_argument("--takes", required=True)
_p.add_argument("--port-file", required=True)
_p.add_argument("--out", required=True)
_a = _p.parse_args(sys.argv[sys.argv.index("--") + 1:])
TAKES, ZIP, OUT = _a.takes, _a.zip, _a.out
PORT = open(_a.port_file).read().strip()
bpy.ops.preferences.addon_install(filepath=ZIP)
bpy.ops.preferences.addon_enable(module="fingersynth_blender")
for ob in list(bpy.data.objects):
    bpy.data.objects.remove(ob)
bpy.ops.import_anim.bvh(filepath=f"{TAKES}/029_grasp_ball.bvh", global_scale=0.01, rotate_mode="NATIVE",
                        use_fps_scale=False, update_scene_fps=True, update_scene_duration=True)
arm = bpy.context.scene.objects[0]
# The ball: its mesh and its track (BVH Y-up -> Blender Z-up: (x, -z, y)).
verts, faces = [], []
for line in open(f"{TAKES}/../meshes/ball_l.obj"):
    p = line.split()
    if p and p[0] == "v":
        x, y, z = map(float, p[1:4])
        verts.append((x, -z, y))
    elif p and p[0] == "f":
        faces.append([int(q.split("/")[0]) - 1 for q in p[1:]])
mesh = bpy.data.meshes.new("ball")
mesh.from_pydata(verts, [], faces)
ball = bpy.data.objects.new("ball", mesh)
bpy.context.scene.collection.objects.link(ball)
rows = open(f"{TAKES}/029_grasp_ball_ball.bvh").read().split("Frame Time:")[1].split("\n")[1:]
for f, r in enumerate(rows):
    v = r.split()
    if len(v) < 3:
        continue
    x, y, z = (0.01 * float(c) for c in v[:3])  # the track is in centimetres
    ball.location = (x, -z, y)
    ball.keyframe_insert("location", frame=f + 1)
s = bpy.context.scene.fingersynth
s.armature = arm
s.server = f"127.0.0.1:{PORT}"
item = s.colliders.add()
item.object = ball
item.class_name = "ball"
bpy.context.scene.frame_set(380)
# Blender 3.4 has no API to pick a sidebar tab: for the picture, the panel goes to the tab shown.
panel = bpy.types.FINGERSYNTH_PT_panel
bpy.utils.unregister_class(panel)
panel.bl_category = "Item"
panel.bl_order = -1
bpy.utils.register_class(panel)


def run():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type != "VIEW_3D":
                continue
            area.spaces[0].show_region_ui = True
            area.spaces[0].shading.type = "SOLID"
            region = [r for r in area.regions if r.type == "WINDOW"][0]
            with bpy.context.temp_override(window=window, area=area, region=region):
                r = bpy.ops.fingersynth.synthesize()
                print("synthesize", r, s.status, flush=True)
                for ob in bpy.context.scene.objects:
                    ob.select_set(ob.name == "ball")
                bpy.context.view_layer.objects.active = ball
                bpy.ops.view3d.view_selected()
                r3d = area.spaces[0].region_3d
                r3d.view_distance = 0.7
                r3d.view_rotation = (r3d.view_rotation @ __import__("mathutils").Euler((0, 0, math.radians(-30))).to_quaternion())
            for ob in bpy.context.scene.objects:
                ob.select_set(False)
    bpy.context.scene.frame_set(380)
    return None


def shoot():
    bpy.ops.screen.screenshot(filepath=OUT)
    print("shot", OUT, flush=True)
    os._exit(0)


bpy.app.timers.register(run, first_interval=1.0)
bpy.app.timers.register(shoot, first_interval=8.0)
