"""Converts animation files with Blender's own importers and exporters, for pipelines whose format is
FBX (or glTF as Blender writes it): BVH, FBX, glTF/GLB in; BVH, FBX, GLB out.

    blender -b --factory-startup --python clients/blender/fingersynth_convert.py -- \
        IN.{bvh,fbx,glb,gltf} OUT.{bvh,fbx,glb} [--unit-scale S] [--armature NAME]

--unit-scale: metres per BVH unit, for BVH input (the armature is built in metres) and for BVH
output (written in that unit); default 1. --fps: frames per second of glTF input (glTF keys are in
seconds; default 30). --armature: which armature to write when the input has several (default: the
only one). An input without an armature (fingersynth's own GLB, whose skeletons are node trees:
Blender makes them empties) converts to FBX or GLB with every object, not to BVH. Exit codes as the fingersynth command line's (docs/cli.md): 0 ok,
1 the conversion failed (the message names the file), 2 usage.
"""
import argparse
import os
import sys

import bpy

# The add-on's fixes for Debian's Blender 3.4 (its BVH importer's 'rU' mode), from the package beside
# this script.
def _load_compat():
    import importlib.util
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fingersynth_blender", "compat.py")
    spec = importlib.util.spec_from_file_location("fingersynth_blender_compat", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


compat = _load_compat()


def fail(code, message):
    print(f"fingersynth_convert: {message}", file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # Blender would otherwise exit 0 after a Python error


def parse(argv):
    p = argparse.ArgumentParser(prog="fingersynth_convert.py")
    p.add_argument("input")
    p.add_argument("output")
    p.add_argument("--unit-scale", type=float, default=1.0)
    p.add_argument("--armature", default="")
    p.add_argument("--fps", type=float, default=30.0)
    try:
        a = p.parse_args(argv)
    except SystemExit as e:
        os._exit(2 if e.code else 0)
    if not a.unit_scale > 0:
        fail(2, f"--unit-scale {a.unit_scale}: must be > 0")
    return a


def import_file(path, unit_scale, fps):
    ext = os.path.splitext(path)[1].lower()
    if not os.path.exists(path):
        fail(1, f"{path}: no such file")
    try:
        if ext == ".bvh":
            compat.patch_bvh_importer()
            r = bpy.ops.import_anim.bvh(filepath=path, global_scale=unit_scale, rotate_mode="NATIVE",
                                        use_fps_scale=False, update_scene_fps=True,
                                        update_scene_duration=True, frame_start=1)
        elif ext == ".fbx":
            r = bpy.ops.import_scene.fbx(filepath=path, use_anim=True, automatic_bone_orientation=False)
        elif ext in (".glb", ".gltf"):
            # Keys are in seconds: the scene's rate decides the frames.
            bpy.context.scene.render.fps = max(1, round(fps))
            bpy.context.scene.render.fps_base = max(1, round(fps)) / fps
            r = bpy.ops.import_scene.gltf(filepath=path)
        else:
            fail(2, f"{path}: expected a .bvh, .fbx, .glb or .gltf file")
    except RuntimeError as e:  # the importers raise on malformed files
        fail(1, f"{path}: {str(e).strip()}")
    if "FINISHED" not in r:
        fail(1, f"{path}: the importer did not finish ({r})")


def frame_range():
    """The frames the imported actions cover (the scene's range after a BVH import)."""
    lo, hi = None, None
    for action in bpy.data.actions:
        a, b = action.frame_range
        lo = a if lo is None else min(lo, a)
        hi = b if hi is None else max(hi, b)
    s = bpy.context.scene
    if lo is not None:
        s.frame_start, s.frame_end = int(round(lo)), int(round(hi))
    return s.frame_start, s.frame_end


def export_file(path, unit_scale, armature_name):
    ext = os.path.splitext(path)[1].lower()
    armatures = [o for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if armature_name:
        armatures = [o for o in armatures if o.name == armature_name]
    if not armatures and not armature_name and ext != ".bvh":
        # Node trees (empties) and meshes: all of them.
        for o in bpy.context.scene.objects:
            o.select_set(True)
        armatures = [None]
    if len(armatures) != 1:
        names = ", ".join(o.name for o in bpy.context.scene.objects if o.type == "ARMATURE")
        fail(2 if armature_name or len(armatures) > 1 else 1,
             f"{len(armatures)} armatures to write (have: {names or 'none'}); choose one with --armature")
    arm = armatures[0]
    if arm is not None:
        for o in bpy.context.scene.objects:
            o.select_set(o == arm or (o.type == "MESH" and ext != ".bvh"))
        bpy.context.view_layer.objects.active = arm
    start, end = frame_range()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".part" + ext  # written, then renamed: never a partial file under the name
    try:
        if ext == ".bvh":
            r = bpy.ops.export_anim.bvh(filepath=tmp, frame_start=start, frame_end=end,
                                        global_scale=1.0 / unit_scale, rotate_mode="NATIVE",
                                        root_transform_only=False)
        elif ext == ".fbx":
            r = bpy.ops.export_scene.fbx(filepath=tmp, use_selection=True, bake_anim=True,
                                         add_leaf_bones=False, bake_anim_use_all_actions=False,
                                         bake_anim_use_nla_strips=False,
                                         bake_anim_force_startend_keying=True, bake_anim_simplify_factor=0.0,
                                         object_types={"ARMATURE", "MESH", "EMPTY"})
        elif ext == ".glb":
            r = bpy.ops.export_scene.gltf(filepath=tmp, export_format="GLB", use_selection=True,
                                          export_animations=True, export_force_sampling=True)
        else:
            fail(2, f"{path}: expected a .bvh, .fbx or .glb output")
    except RuntimeError as e:
        fail(1, f"{path}: {str(e).strip()}")
    if "FINISHED" not in r or not os.path.exists(tmp):
        fail(1, f"{path}: the exporter did not finish ({r})")
    os.replace(tmp, path)
    print(f"wrote {path} ({arm.name if arm else 'every object'}, frames {start}-{end})")


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    a = parse(argv)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if not a.fps > 0:
        fail(2, f"--fps {a.fps}: must be > 0")
    import_file(a.input, a.unit_scale, a.fps)
    export_file(a.output, a.unit_scale, a.armature)
    sys.stdout.flush()
    os._exit(0)


main()
