"""Headless test of the fingersynth Blender add-on (run by blender_addon_test.sh):

    blender -b --factory-startup --python run_addon_test.py -- \
        ADDON_ZIP TAKE.take.json CLI_OUTPUT.bvh SERVER_ADDRESS FINGERSYNTH_CLI WORK_DIR [DB]

Installs and enables the add-on from the zip, imports the take's body BVH with Blender's own
importer, builds the take's colliders as objects posed as the take says (in the armature's space),
runs the add-on's operator against the server, and compares every synthesized finger joint's keyed
rotation, at every frame, with the local rotation the CLI wrote for the same take (tolerance
0.01°). Also: a bad server address and a missing armature are error reports that leave the scene
unchanged, and the operator is one undo step (when undo works headless).
"""
import json
import math
import os
import subprocess
import sys
import time

import bpy
import mathutils

TOLERANCE_DEG = 0.01
C = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]  # BVH Y-up → Blender Z-up
C_INV = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
AX = {"X": 0, "Y": 1, "Z": 2}


def fail(msg):
    print(f"FAIL: {msg}", flush=True)
    sys.stdout.flush()
    os._exit(1)


def mul(a, b):
    n, m, p = len(a), len(b), len(b[0])
    return [[sum(a[i][k] * b[k][j] for k in range(m)) for j in range(p)] for i in range(n)]


def transpose(a):
    return [list(r) for r in zip(*a)]


def inv3(a):
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = a
    c00, c01, c02 = a11 * a22 - a12 * a21, a12 * a20 - a10 * a22, a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = [[c00, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11],
           [c01, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12],
           [c02, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10]]
    return [[x / det for x in r] for r in inv]


def axis_rot(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return ([[1, 0, 0], [0, c, -s], [0, s, c]] if axis == 0 else
            [[c, 0, s], [0, 1, 0], [-s, 0, c]] if axis == 1 else [[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_matrix(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def angle_deg(a, b):
    r = mul(transpose(a), b)
    return math.degrees(math.acos(max(-1.0, min(1.0, (r[0][0] + r[1][1] + r[2][2] - 1) / 2))))


def h4(r, t):
    return [r[0] + [t[0]], r[1] + [t[1]], r[2] + [t[2]], [0.0, 0.0, 0.0, 1.0]]


def c4(r):
    return h4(r, [0.0, 0.0, 0.0])


# ------------------------------------------------------------------------------------------------
# BVH (doubles; positions × unit).

def read_bvh(path, unit=1.0):
    tokens = open(path, encoding="utf-8").read().split()
    pos = 0
    joints, stack = [], []
    assert tokens[0] == "HIERARCHY"
    pos = 1
    while True:
        t = tokens[pos]
        pos += 1
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tokens[pos], "parent": stack[-1] if stack else -1,
                           "channels": []})
            stack.append(len(joints) - 1)
            pos += 2
        elif t == "End":
            pos += 7  # Site { OFFSET x y z }
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = [float(v) * unit for v in tokens[pos:pos + 3]]
            pos += 3
        elif t == "CHANNELS":
            n = int(tokens[pos])
            joints[stack[-1]]["channels"] = tokens[pos + 1:pos + 1 + n]
            pos += 1 + n
        elif t == "}":
            stack.pop()
            if not stack and tokens[pos] == "MOTION":
                break
    frames = int(tokens[pos + 2])
    frame_time = float(tokens[pos + 5])
    pos += 6
    cols = sum(len(j["channels"]) for j in joints)
    rows = [[float(v) for v in tokens[pos + r * cols:pos + (r + 1) * cols]] for r in range(frames)]
    return joints, frame_time, rows


def local_transforms(joints, row, unit):
    """Per joint: (rotation 3 × 3, translation) of its local transform at one frame."""
    out, col = [], 0
    for j in joints:
        r = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
        t = list(j["offset"])
        for c in j["channels"]:
            v = row[col]
            col += 1
            if c.endswith("position"):
                t[AX[c[0]]] = v * unit
            else:
                r = mul(r, axis_rot(AX[c[0]], v))
        out.append((r, t))
    return out


def world_transforms(joints, row, unit):
    loc = local_transforms(joints, row, unit)
    out = []
    for j, (r, t) in zip(joints, loc):
        m = h4(r, t)
        out.append(m if j["parent"] < 0 else mul(out[j["parent"]], m))
    return out


def read_obj(path, unit):
    verts, faces = [], []
    for line in open(path, encoding="utf-8", errors="replace"):
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            verts.append(tuple(float(v) * unit for v in p[1:4]))
        elif p[0] == "f":
            idx = [int(q.split("/")[0]) for q in p[1:]]
            faces.append(tuple(i - 1 if i > 0 else len(verts) + i for i in idx))
    return verts, faces


def pose_matrix(pose):
    w, x, y, z = pose.get("rotation_wxyz", [1, 0, 0, 0])
    return h4(quat_matrix(w, x, y, z), list(pose.get("translation", [0, 0, 0])))


# ------------------------------------------------------------------------------------------------

def set_key_matrix(ob, m, frame):
    """Keys an object's location and quaternion from a 4 × 4 (doubles; rigid)."""
    ob.location = (m[0][3], m[1][3], m[2][3])
    q = mathutils.Matrix([r[:3] for r in m[:3]]).to_quaternion()
    ob.rotation_quaternion = q
    ob.keyframe_insert("location", frame=frame)
    ob.keyframe_insert("rotation_quaternion", frame=frame)


def build_scene(take_path):
    spec = json.load(open(take_path, encoding="utf-8"))
    base = os.path.dirname(os.path.abspath(take_path))
    unit = spec.get("unit_scale", 1.0)
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    # The add-on's register() mends Blender 3.4's BVH importer (fingersynth_blender/compat.py).
    body = spec["motions"][0]
    body_path = os.path.join(base, body["file"])
    bpy.ops.import_anim.bvh(filepath=body_path, global_scale=body.get("unit_scale", unit),
                            rotate_mode="NATIVE", frame_start=1, use_fps_scale=False,
                            update_scene_fps=True, update_scene_duration=True)
    arm = bpy.context.view_layer.objects.active
    if arm is None or arm.type != "ARMATURE":
        fail("the BVH import made no armature")
    joints, frame_time, rows = read_bvh(body_path, 1.0)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, len(rows)
    bu = body.get("unit_scale", unit)
    names = [j["name"] for j in joints]
    worlds = None
    colliders = []
    for c in spec.get("colliders", []):
        verts, faces = read_obj(os.path.join(base, c["mesh"]), c.get("unit_scale", unit))
        me = bpy.data.meshes.new(c["name"])
        me.from_pydata(verts, [], faces)
        me.update()
        ob = bpy.data.objects.new(c["name"], me)
        scene.collection.objects.link(ob)
        ob.rotation_mode = "QUATERNION"
        pose = c["pose"]
        if pose["type"] == "static":
            m = mul(c4(C), pose_matrix(pose))
            ob.location = (m[0][3], m[1][3], m[2][3])
            ob.rotation_quaternion = mathutils.Matrix([r[:3] for r in m[:3]]).to_quaternion()
        elif pose["type"] == "joint":
            if worlds is None:
                worlds = [world_transforms(joints, r, bu) for r in rows]
            ji = names.index(pose["joint"])
            off = pose_matrix(pose)
            for f in range(len(rows)):
                set_key_matrix(ob, mul(c4(C), mul(worlds[f][ji], off)), f + 1)
        elif pose["type"] == "track":
            tj, _ft, trows = read_bvh(os.path.join(base, pose["file"]), 1.0)
            tu = pose.get("unit_scale", unit)
            off = pose_matrix(pose)
            for f, r in enumerate(trows):
                set_key_matrix(ob, mul(c4(C), mul(world_transforms(tj, r, tu)[0], off)), f + 1)
        else:
            fail(f"collider {c['name']}: pose type {pose['type']}")
        colliders.append((ob, c["class"]))
    return arm, colliders, len(rows)


def finger_state(arm):
    """A fingerprint of the armature's animation (fcurve paths and key counts)."""
    act = arm.animation_data.action if arm.animation_data else None
    if act is None:
        return ()
    return tuple(sorted((fc.data_path, fc.array_index, len(fc.keyframe_points),
                         round(sum(k.co[1] for k in fc.keyframe_points), 9)) for fc in act.fcurves))


def basis_matrix(arm, name, frame):
    """The keyed pose rotation (fcurves evaluated at `frame`), 3 × 3 doubles."""
    pb = arm.pose.bones[name]
    act = arm.animation_data.action
    mode = pb.rotation_mode
    path = (f'pose.bones["{name}"].rotation_quaternion' if mode == "QUATERNION" else
            f'pose.bones["{name}"].rotation_axis_angle' if mode == "AXIS_ANGLE" else
            f'pose.bones["{name}"].rotation_euler')
    n = 3 if path.endswith("euler") else 4
    vals = []
    for i in range(n):
        fc = act.fcurves.find(path, index=i)
        if fc is None:
            fail(f"bone {name}: no fcurve {path}[{i}]")
        vals.append(fc.evaluate(frame))
    if mode == "QUATERNION":
        return quat_matrix(*vals)
    if mode == "AXIS_ANGLE":
        a, x, y, z = vals
        n = math.sqrt(x * x + y * y + z * z)
        return quat_matrix(math.cos(a / 2), *(v / n * math.sin(a / 2) for v in (x, y, z)))
    order = mode[::-1]  # Blender "XYZ" = Rz · Ry · Rx
    m = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    for a in order:
        m = mul(m, axis_rot(AX[a], math.degrees(vals[AX[a]])))
    return m


def synthesize_ok(arm_name, what):
    """Runs the operator, which must finish; prints its status; the armature object afterwards."""
    t = time.time()
    r, err = run_op(bpy.ops.fingersynth.synthesize)
    if r != {"FINISHED"}:
        fail(f"{what}: the operator returned {r}: {err}")
    print(f"{what}: {bpy.context.scene.fingersynth.status} ({time.time() - t:.1f} s)")
    return bpy.data.objects[arm_name]


def run_op(op):
    """(result, error text): an operator that reports an ERROR raises RuntimeError from bpy.ops."""
    try:
        return op(), ""
    except RuntimeError as e:
        return {"CANCELLED"}, str(e)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:]
    zip_path, take_path, cli_bvh, server, cli, work = argv[:6]
    db = argv[6] if len(argv) > 6 else ""
    t0 = time.time()
    # Install and enable the add-on (HOME / BLENDER_USER_SCRIPTS point at a temporary folder).
    r = bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    if r != {"FINISHED"}:
        fail(f"addon_install: {r}")
    r = bpy.ops.preferences.addon_enable(module="fingersynth_blender")
    if r != {"FINISHED"} or not hasattr(bpy.types.Scene, "fingersynth"):
        fail(f"addon_enable: {r}")
    import fingersynth_blender
    print(f"add-on installed from {zip_path}: {fingersynth_blender.__file__}")
    from fingersynth_client.hands import detect_hands

    arm, colliders, nframes = build_scene(take_path)
    scene = bpy.context.scene
    print(f"scene built: armature {arm.name} ({len(arm.data.bones)} bones), {len(colliders)} "
          f"colliders, {nframes} frames at {scene.render.fps / scene.render.fps_base:g} fps "
          f"({time.time() - t0:.1f} s)")
    s = scene.fingersynth

    # A validation error: no armature.
    before = finger_state(arm)
    r, err = run_op(bpy.ops.fingersynth.synthesize)
    if r != {"CANCELLED"} or "armature" not in err:
        fail(f"without an armature the operator returned {r}, {err!r}")
    print(f"no armature → error report: {err.strip()}")
    s.armature = arm
    for ob, cls in colliders:
        item = s.colliders.add()
        item.object = ob
        item.class_name = cls

    # A bad server address: an error report, the scene unchanged.
    s.mode = "SERVER"
    s.server = "127.0.0.1:1"
    s.timeout_s = 20
    t = time.time()
    r, err = run_op(bpy.ops.fingersynth.synthesize)
    if r != {"CANCELLED"} or "127.0.0.1:1" not in err:
        fail(f"a bad server address gave {r}, {err!r}")
    if finger_state(arm) != before:
        fail("the failed call changed the armature's animation")
    print(f"bad server → error report in {time.time() - t:.1f} s: {err.strip()}")
    r, err = run_op(bpy.ops.fingersynth.test_connection)
    if r != {"CANCELLED"} or not err:
        fail(f"test connection to a bad address gave {r}")

    # The real call.
    s.server = server
    s.timeout_s = 240
    r, err = run_op(bpy.ops.fingersynth.test_connection)
    if r != {"FINISHED"}:
        fail(f"test connection to {server}: {r}: {err}")
    # The add-on's take as it will send it (for reference 2 below), before the keys change it.
    from fingersynth_blender import synth as fs_synth
    take_dir = os.path.join(work, "addon_take")
    os.makedirs(take_dir, exist_ok=True)
    exported = fs_synth.scene_take(bpy.context, s)
    compare_inputs(exported, take_path)
    take2 = fs_synth.write_take_files(exported, take_dir)
    undo_ok = None
    try:
        bpy.ops.ed.undo_push(message="before fingersynth")
        undo_ok = True
    except RuntimeError as e:
        print(f"note: undo_push unavailable headless ({e})")
    t = time.time()
    r, err = run_op(bpy.ops.fingersynth.synthesize)
    dt_op = time.time() - t
    if r != {"FINISHED"}:
        fail(f"the operator returned {r}: {err}")
    print(f"operator: {s.status} ({dt_op:.1f} s)")
    arm = bpy.data.objects[arm.name]
    after = finger_state(arm)
    if after == before:
        fail("the operator keyed nothing")

    # One undo step: undo brings the animation back, redo the synthesized keys.
    if undo_ok:
        try:
            bpy.ops.ed.undo()
            arm_u = bpy.data.objects[arm.name]
            undone = finger_state(arm_u)
            bpy.ops.ed.redo()
            arm = bpy.data.objects[arm.name]
            redone = finger_state(arm)
            if undone != before:
                fail("one undo did not restore the animation from before the operator")
            if redone != after:
                fail("redo did not bring the synthesized keys back")
            print("undo: one step restores the animation, redo brings the keys back")
        except RuntimeError as e:
            print(f"note: undo not testable headless ({e})")

    # The references. (1) The CLI on the take file itself. (2) The CLI on the take the add-on
    # exports (written by the add-on's local-mode writer, every number in full precision): the
    # synthesis engine is not continuous in its input (a segment boundary of the input's
    # segmentation moves by a frame when the channels carry Blender's single-precision rounding,
    # ~1e-5°), so (1) is reported, and the add-on's pipeline (export, protocol, keying) is checked
    # against (2) at 0.01°.
    hands = detect_hands([{"name": j["name"], "parent": j["parent"]}
                          for j in read_bvh(cli_bvh, 1.0)[0]])
    if not hands:
        fail("no hands in the CLI output BVH")
    keyed = keyed_rotations(arm, hands, nframes)
    w1 = compare(keyed, cli_rotations(cli_bvh, hands, nframes), "the CLI on the take file")
    out2 = os.path.join(work, "cli_on_addon_take")
    t = time.time()
    p = subprocess.run([cli, "synthesize", "--server", server, "--take", take2, "--out", out2],
                       capture_output=True, text=True, timeout=180)
    if p.returncode != 0:
        fail(f"the CLI on the add-on's take: {p.stderr.strip() or p.stdout.strip()}")
    print(f"CLI on the add-on's exported take: {time.time() - t:.1f} s")
    ref2 = cli_rotations(os.path.join(out2, fs_synth.MOTION_ID + ".bvh"), hands, nframes)
    w2 = compare(keyed, ref2, "the CLI on the add-on's exported take")

    # Local mode: the add-on runs the CLI on the database itself; the same keys are expected.
    w3 = None
    if db:
        s.mode = "LOCAL"
        s.cli = cli
        s.database = db
        arm = synthesize_ok(arm.name, "local mode")
        w3 = compare(keyed_rotations(arm, hands, nframes), ref2, "local mode vs the CLI on the "
                     "add-on's exported take")
    w4 = graft_scenario(take_path, hands, server, cli, db, work)
    w4.append(("a rig no preset names", structural_scenario(take_path, server, cli, work)))
    print(f"total {time.time() - t0:.1f} s in Blender")
    print(f"WORST ANGLE {w2[0]:.6f} deg (add-on vs the CLI on the same input; vs the CLI on the "
          f"take file: {w1[0]:.6f} deg)")
    for w, what in ((w2, "the CLI on the add-on's exported take"),
                    (w3, "local mode")) + tuple((w, f"grafted, {m}") for m, w in w4):
        if w is not None and w[0] > TOLERANCE_DEG:
            fail(f"{what}: the keyed rotation of {w[1]} at frame {w[2]} differs by {w[0]:.6f}° "
                 f"(> {TOLERANCE_DEG}°)")
    print("PASS")
    sys.stdout.flush()
    os._exit(0)


def strip_fingers(arm, hands):
    """Deletes the hands' finger bones (and everything below them) and their fcurves: an armature
    whose wrists have no fingers, as a body-only capture has."""
    doomed = set()
    for hm in hands.values():
        for f_name in ("thumb", "index", "middle", "ring", "pinky"):
            for name in hm[f_name]:
                b = arm.data.bones[name]
                doomed.add(b.name)
                doomed.update(c.name for c in b.children_recursive)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    for name in doomed:
        eb = arm.data.edit_bones.get(name)
        if eb is not None:
            arm.data.edit_bones.remove(eb)
    bpy.ops.object.mode_set(mode="OBJECT")
    act = arm.animation_data.action
    for fc in list(act.fcurves):
        if any(f'"{n}"' in fc.data_path for n in doomed):
            act.fcurves.remove(fc)
    return doomed


def select(arm, colliders):
    """The panel's settings with this armature and these colliders (and no others)."""
    s = bpy.context.scene.fingersynth
    s.armature = arm
    s.colliders.clear()
    for ob, cls in colliders:
        item = s.colliders.add()
        item.object, item.class_name = ob, cls
    return s


def graft_scenario(take_path, hands, server, cli, db, work):
    """An armature without finger bones: refused without grafting (scene unchanged); with it, the
    server's graft creates the bones and the keys, which must match the CLI on the take the add-on
    sends (within 0.01°), the re-exported skeleton the grafted one, the hand frames their constant
    rotation; a second run reuses the grafted hands; local mode grafts the same."""
    from fingersynth_blender import export as fs_ex
    from fingersynth_blender import graft as fs_gr
    from fingersynth_blender import synth as fs_synth

    results = []
    reference = None
    for mode in ("SERVER", "LOCAL") if db else ("SERVER",):
        arm, colliders, nframes = build_scene(take_path)
        removed = strip_fingers(arm, hands)
        s = select(arm, colliders)
        s.mode, s.server, s.cli, s.database, s.timeout_s = mode, server, cli, db, 240
        heads = {b.name: tuple(b.head_local) for b in arm.data.bones}
        print(f"graft ({mode.lower()}): removed {len(removed)} finger bones, {len(heads)} left")
        s.graft = False
        before = finger_state(arm)
        r, err = run_op(bpy.ops.fingersynth.synthesize)
        if r != {"CANCELLED"} or "Graft missing fingers" not in err:
            fail(f"without grafting a finger-less armature gave {r}, {err!r}")
        if len(arm.data.bones) != len(heads) or finger_state(arm) != before:
            fail("the refused call changed the armature")
        s.graft = True
        if reference is None:
            # The take the operator will send: the same functions, before the scene changes.
            exported = fs_synth.scene_take(bpy.context, s)
            if sorted(exported["to_graft"]) != sorted(hands):
                fail(f"to graft: {exported['to_graft']}, expected {sorted(hands)}")
            g = fs_synth._graft(s, exported)
            ext = fs_gr.extend_take(exported, g)
            take_dir = os.path.join(work, "graft_take")
            os.makedirs(take_dir, exist_ok=True)
            take_file = fs_synth.write_take_files(ext, take_dir)
            out = os.path.join(work, "cli_on_graft_take")
            p = subprocess.run([cli, "synthesize", "--server", server, "--take", take_file,
                                "--out", out], capture_output=True, text=True, timeout=180)
            if p.returncode != 0:
                fail(f"the CLI on the grafted take: {p.stderr.strip() or p.stdout.strip()}")
            reference = (g, cli_rotations(os.path.join(out, fs_synth.MOTION_ID + ".bvh"),
                                          g["hands"], nframes))
        g, ref = reference
        arm = synthesize_ok(arm.name, f"graft ({mode.lower()})")
        names = {b.name for b in arm.data.bones}
        if names != set(heads) | set(g["added"]):
            fail(f"graft: bones {sorted(names ^ (set(heads) | set(g['added'])))} differ from "
                 "the original ones plus the grafted ones")
        moved = [n for n, h in heads.items() if tuple(arm.data.bones[n].head_local) != h]
        if moved:
            fail(f"graft moved original bones: {moved[:5]}")
        # The armature now exports the grafted skeleton (Blender keeps single precision).
        frame = fs_ex.armature_frame(arm, s.y_up)
        joints, _rests = fs_ex.skeleton_joints(arm, frame)
        got = {j["name"]: j for j in joints}
        worst_off = max(max(abs(a - b) for a, b in zip(j["offset"], got[j["name"]]["offset"]))
                        for j in g["joints"])
        if worst_off > 1e-5:
            fail(f"the grafted bones export offsets {worst_off:.2e} m from the grafted skeleton")
        # The hand frames hold their rotation; the fingers match the CLI on the same take.
        worst_frame = 0.0
        for side, (name, q) in g["frames"].items():
            bone = arm.data.bones[name]
            rest = [[float(bone.matrix_local[i][k]) for k in range(3)] for i in range(3)]
            for f in (1, nframes // 2, nframes):
                m = mul(mul(C_INV, mul(mul(rest, basis_matrix(arm, name, f)), inv3(rest))), C)
                worst_frame = max(worst_frame, angle_deg(m, quat_matrix(*q)))
        if worst_frame > 1e-3:
            fail(f"a grafted hand frame's keyed rotation is {worst_frame:.2e}° off")
        w = compare(keyed_rotations(arm, g["hands"], nframes), ref,
                    f"the CLI on the grafted take ({mode.lower()} mode)")
        results.append((f"{mode.lower()} mode", w))
        print(f"graft ({mode.lower()}): {len(g['added'])} bones, offsets within {worst_off:.1e} m, "
              f"hand frames within {worst_frame:.1e}°")
        if mode == "SERVER":
            # Again on the grafted armature: its recorded hands, no new bones.
            r, err = run_op(bpy.ops.fingersynth.synthesize)
            if r != {"FINISHED"}:
                fail(f"graft: a second run returned {r}: {err}")
            if {b.name for b in bpy.data.objects[arm.name].data.bones} != names:
                fail("graft: a second run changed the bones")
            print(f"graft: a second run uses the recorded hands: {s.status}")
    return results


def structural_scenario(take_path, server, cli, work):
    """Every bone renamed b00, b01, …: no naming preset applies, so the add-on asks the server's
    rules (FindHands: the structural rule, sides by position in the body), and the keys must match
    the CLI on the take the add-on sends (within 0.01°)."""
    from fingersynth_blender import graft as fs_gr
    from fingersynth_blender import synth as fs_synth

    arm, colliders, nframes = build_scene(take_path)
    for i, b in enumerate(list(arm.data.bones)):
        b.name = f"b{i:02d}"  # Blender renames the action's fcurve paths with the bone
    s = select(arm, colliders)
    s.mode, s.server, s.timeout_s, s.graft = "SERVER", server, 240, True
    exported = fs_synth.scene_take(bpy.context, s)
    if exported["hands"] or exported["to_graft"]:
        fail(f"the presets found hands in a renamed rig: {sorted(exported['hands'])}")
    g = fs_synth._graft(s, exported)
    if sorted(g["hands"]) != ["left", "right"] or g["added"]:
        fail(f"the server's rules found {sorted(g['hands'])}, grafted {g['added']}")
    take_dir = os.path.join(work, "structural_take")
    os.makedirs(take_dir, exist_ok=True)
    take_file = fs_synth.write_take_files(fs_gr.extend_take(exported, g), take_dir)
    out = os.path.join(work, "cli_on_structural_take")
    p = subprocess.run([cli, "synthesize", "--server", server, "--take", take_file, "--out", out],
                       capture_output=True, text=True, timeout=180)
    if p.returncode != 0:
        fail(f"the CLI on the renamed rig's take: {p.stderr.strip() or p.stdout.strip()}")
    ref = cli_rotations(os.path.join(out, fs_synth.MOTION_ID + ".bvh"), g["hands"], nframes)
    r, err = run_op(bpy.ops.fingersynth.synthesize)
    if r != {"FINISHED"}:
        fail(f"renamed rig: the operator returned {r}: {err}")
    print(f"renamed rig: {s.status} (left wrist {g['hands']['left']['wrist']}, right wrist "
          f"{g['hands']['right']['wrist']})")
    arm = bpy.data.objects[arm.name]
    return compare(keyed_rotations(arm, g["hands"], nframes), ref,
                   "the CLI on the renamed rig's take")


def keyed_rotations(arm, hands, nframes):
    """{joint: [BVH-local rotation per frame]} of the keyed finger bones: R = C⁻¹ rest pose rest⁻¹ C."""
    out = {}
    for _side, hm in sorted(hands.items()):
        for f_name in ("thumb", "index", "middle", "ring", "pinky"):
            for name in hm[f_name]:
                bone = arm.data.bones[name]
                rest = [[float(bone.matrix_local[i][k]) for k in range(3)] for i in range(3)]
                rest_inv = inv3(rest)
                out[name] = [mul(mul(C_INV, mul(mul(rest, basis_matrix(arm, name, f + 1)), rest_inv)), C)
                             for f in range(nframes)]
    return out


def cli_rotations(path, hands, nframes):
    joints, _ft, rows = read_bvh(path, 1.0)
    if len(rows) != nframes:
        fail(f"{path} has {len(rows)} frames, the scene {nframes}")
    index = {j["name"]: i for i, j in enumerate(joints)}
    out = {}
    for _side, hm in sorted(hands.items()):
        for f_name in ("thumb", "index", "middle", "ring", "pinky"):
            for name in hm[f_name]:
                ji = index[name]
                col = sum(len(j["channels"]) for j in joints[:ji])
                mats = []
                for f in range(nframes):
                    m = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
                    for k, c in enumerate(joints[ji]["channels"]):
                        if c.endswith("rotation"):
                            m = mul(m, axis_rot(AX[c[0]], rows[f][col + k]))
                    mats.append(m)
                out[name] = mats
    return out


def compare(keyed, ref, what):
    worst, compared, over = (0.0, "", 0), 0, 0
    for name, mats in keyed.items():
        for f, (a, b) in enumerate(zip(mats, ref[name])):
            d = angle_deg(a, b)
            compared += 1
            over += d > TOLERANCE_DEG
            if d > worst[0]:
                worst = (d, name, f + 1)
    print(f"vs {what}: {compared} joint-frames, worst angle {worst[0]:.6f}° at "
          f"{worst[1] or '-'} frame {worst[2]}; {over} above {TOLERANCE_DEG}°")
    return worst


def compare_inputs(exported, take_path):
    """How far the add-on's export is from the take file's numbers (the CLI's input)."""
    spec = json.load(open(take_path, encoding="utf-8"))
    base = os.path.dirname(os.path.abspath(take_path))
    unit = spec.get("unit_scale", 1.0)
    joints, _ft, rows = read_bvh(os.path.join(base, spec["motions"][0]["file"]), unit)
    ej = {j["name"]: (i, j) for i, j in enumerate(exported["joints"])}
    worst_off = max(max(abs(a - b) for a, b in zip(j["offset"], ej[j["name"]][1]["offset"]))
                    for j in joints)
    # Rotations: every joint, every frame.
    ecol, col = {}, 0
    for j in exported["joints"]:
        ecol[j["name"]] = col
        col += len(j["channels"])
    worst_rot = worst_pos = 0.0
    for f in range(len(rows)):
        loc = local_transforms(joints, rows[f], unit)
        erow = exported["rows"][f]
        for (r, t), j in zip(loc, joints):
            c = ecol[j["name"]]
            e = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
            ch = exported["joints"][ej[j["name"]][0]]["channels"]
            for k, cn in enumerate(ch):
                if cn.endswith("rotation"):
                    e = mul(e, axis_rot(AX[cn[0]], erow[c + k]))
                elif j["parent"] < 0:
                    worst_pos = max(worst_pos, abs(erow[c + k] - t[AX[cn[0]]]))
            worst_rot = max(worst_rot, angle_deg(r, e))
    print(f"the add-on's export vs the take file: offsets within {worst_off:.2e} m, root positions "
          f"within {worst_pos:.2e} m, joint rotations within {worst_rot:.2e}°")


try:
    main()
except SystemExit:
    raise
except BaseException as e:  # any error: a failing exit code, not Blender's carrying on
    import traceback
    traceback.print_exc()
    fail(f"{type(e).__name__}: {e}")
