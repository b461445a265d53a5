"""fingersynth for Blender: synthesize an armature's finger motion, with colliders.

3D viewport → sidebar (N) → tab "fingersynth". See README.md next to this package.
"""

bl_info = {
    "name": "fingersynth",
    "author": "fingersynth",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > fingersynth",
    "description": "Synthesize finger motion for a body animation (fingersynth server or CLI), "
                   "taking the objects the hands touch into account",
    "category": "Animation",
}

import os
import sys

_VENDOR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_vendor")
if os.path.isdir(_VENDOR) and _VENDOR not in sys.path:
    sys.path.insert(0, _VENDOR)  # the bundled fingersynth_client and fingersynth.v1 stubs

import bpy  # noqa: E402
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, IntProperty,  # noqa: E402
                       PointerProperty, StringProperty)

from . import compat  # noqa: E402
from . import export as ex  # noqa: E402
from . import synth  # noqa: E402


def _is_armature(_self, ob):
    return ob.type == "ARMATURE"


def _is_mesh(_self, ob):
    return ob.type == "MESH"


class FINGERSYNTH_PG_collider(bpy.types.PropertyGroup):
    object: PointerProperty(name="Object", type=bpy.types.Object, poll=_is_mesh,
                            description="A mesh the hands may touch")
    class_name: StringProperty(name="Class", default="",
                               description="Collider class (what the database's variants are "
                                           "indexed by: cup, ball, table, head, hand, ...)")


class FINGERSYNTH_PG_settings(bpy.types.PropertyGroup):
    mode: EnumProperty(name="Mode", items=[
        ("SERVER", "Server", "Send the take to a fingersynth-server over gRPC"),
        ("LOCAL", "Local", "Run the fingersynth command line tool on a database file"),
    ], default="SERVER")
    server: StringProperty(name="Server", default="127.0.0.1:50051",
                           description="HOST:PORT of a fingersynth-server")
    timeout_s: IntProperty(name="Timeout (s)", default=600, min=1, max=86400)
    database: StringProperty(name="Database", subtype="FILE_PATH",
                             description="Local mode: the database file (fingersynth-ingest build)")
    cli: StringProperty(name="fingersynth CLI", subtype="FILE_PATH", default="fingersynth",
                        description="Local mode: path of the fingersynth command line tool")
    armature: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature)
    colliders: CollectionProperty(type=FINGERSYNTH_PG_collider)
    collider_index: IntProperty(default=0)
    use_scene_range: BoolProperty(name="Scene frame range", default=True)
    frame_start: IntProperty(name="Start", default=1)
    frame_end: IntProperty(name="End", default=250)
    y_up: BoolProperty(name="Convert to Y-up", default=True,
                       description="Send the motion in the Y-up frame of BVH files (the inverse of "
                                   "Blender's BVH import conversion), as the database expects")
    one_hand_side: EnumProperty(name="One-hand rig side", items=[
        ("NONE", "From names", "Sides from the bone names"),
        ("left", "Left", "A one-hand rig whose names carry no side (ManipNet's WRIST ...)"),
        ("right", "Right", "A one-hand rig whose names carry no side (ManipNet's WRIST ...)"),
    ], default="NONE")
    graft: BoolProperty(name="Graft missing fingers", default=True,
                        description="Wrists without finger bones get the database's hand "
                                    "(bones created under the wrist, scaled to the forearm)")
    status: StringProperty(name="Status", default="")


class FINGERSYNTH_UL_colliders(bpy.types.UIList):
    def draw_item(self, _context, layout, _data, item, _icon, _active_data, _active_propname,
                  _index=0):
        row = layout.row(align=True)
        row.prop(item, "object", text="")
        row.prop(item, "class_name", text="")


class FINGERSYNTH_OT_collider_add(bpy.types.Operator):
    bl_idname = "fingersynth.collider_add"
    bl_label = "Add collider"
    bl_description = "Add a collider (the active mesh object, if any)"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        s = context.scene.fingersynth
        item = s.colliders.add()
        ob = context.active_object
        if ob is not None and ob.type == "MESH" and all(c.object != ob for c in s.colliders):
            item.object = ob
            item.class_name = ob.name.split(".")[0].lower()
        s.collider_index = len(s.colliders) - 1
        return {"FINISHED"}


class FINGERSYNTH_OT_collider_remove(bpy.types.Operator):
    bl_idname = "fingersynth.collider_remove"
    bl_label = "Remove collider"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return len(context.scene.fingersynth.colliders) > 0

    def execute(self, context):
        s = context.scene.fingersynth
        s.colliders.remove(s.collider_index)
        s.collider_index = max(0, min(s.collider_index, len(s.colliders) - 1))
        return {"FINISHED"}



def _cancel(op, settings, message, prefix=""):
    """An operator's error: in the panel's status line and Blender's report; nothing changed."""
    settings.status = prefix + message
    op.report({"ERROR"}, message)
    return {"CANCELLED"}


def _finish(op, settings, message):
    settings.status = message
    op.report({"INFO"}, message)
    return {"FINISHED"}

class FINGERSYNTH_OT_test_connection(bpy.types.Operator):
    bl_idname = "fingersynth.test_connection"
    bl_label = "Test connection"
    bl_description = "Ask the server whether it is serving (grpc.health.v1)"

    def execute(self, context):
        s = context.scene.fingersynth
        try:
            msg = synth.test_connection(s)
        except synth.SynthError as e:
            return _cancel(self, s, str(e))
        return _finish(self, s, msg)


class FINGERSYNTH_OT_synthesize(bpy.types.Operator):
    bl_idname = "fingersynth.synthesize"
    bl_label = "Synthesize fingers"
    bl_description = ("Send the armature's animation and the colliders to fingersynth and key the "
                      "synthesized finger rotations (one undo step)")
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        s = context.scene.fingersynth
        wm = context.window_manager
        wm.progress_begin(0, 1000)

        def progress(stage, fraction):
            wm.progress_update(int(1000 * max(0.0, min(1.0, fraction))))
            text = f"fingersynth: {stage} {100 * fraction:.0f} %"
            if context.area is not None:
                context.area.header_text_set(text)
            if context.workspace is not None:
                context.workspace.status_text_set(text)
            if bpy.app.background:
                print(text, flush=True)

        try:
            result = synth.synthesize(context, s, progress)
        except (synth.SynthError, ex.ExportError) as e:
            return _cancel(self, s, str(e), prefix="error: ")
        finally:
            wm.progress_end()
            if context.area is not None:
                context.area.header_text_set(None)
            if context.workspace is not None:
                context.workspace.status_text_set(None)
        return _finish(self, s, result)


class FINGERSYNTH_PT_panel(bpy.types.Panel):
    bl_label = "fingersynth"
    bl_idname = "FINGERSYNTH_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "fingersynth"

    def draw(self, context):
        s = context.scene.fingersynth
        col = self.layout.column()
        col.prop(s, "mode", expand=True)
        if s.mode == "SERVER":
            row = col.row(align=True)
            row.prop(s, "server")
            row.operator("fingersynth.test_connection", text="", icon="LINKED")
            col.operator("fingersynth.test_connection")
        else:
            col.prop(s, "database")
            col.prop(s, "cli")
        col.prop(s, "timeout_s")
        col.separator()
        col.prop(s, "armature")
        col.prop(s, "one_hand_side")
        col.prop(s, "graft")
        col.label(text="Colliders (object, class):")
        row = col.row()
        row.template_list("FINGERSYNTH_UL_colliders", "", s, "colliders", s, "collider_index",
                          rows=3)
        sub = row.column(align=True)
        sub.operator("fingersynth.collider_add", text="", icon="ADD")
        sub.operator("fingersynth.collider_remove", text="", icon="REMOVE")
        col.prop(s, "use_scene_range")
        if not s.use_scene_range:
            row = col.row(align=True)
            row.prop(s, "frame_start")
            row.prop(s, "frame_end")
        col.prop(s, "y_up")
        col.separator()
        col.operator("fingersynth.synthesize", icon="HAND")
        if s.status:
            col.label(text=s.status)


_CLASSES = (FINGERSYNTH_PG_collider, FINGERSYNTH_PG_settings, FINGERSYNTH_UL_colliders,
            FINGERSYNTH_OT_collider_add, FINGERSYNTH_OT_collider_remove,
            FINGERSYNTH_OT_test_connection, FINGERSYNTH_OT_synthesize, FINGERSYNTH_PT_panel)


def register():
    compat.patch_bvh_importer()  # so that Blender's own BVH import works on Debian's Blender 3.4
    for c in _CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.fingersynth = PointerProperty(type=FINGERSYNTH_PG_settings)


def unregister():
    del bpy.types.Scene.fingersynth
    for c in reversed(_CLASSES):
        bpy.utils.unregister_class(c)
