"""The scene → a synthesis take (motion, hands, colliders), and synthesized tracks → keyframes.

Coordinates: everything is expressed in the armature object's space (the armature's own world
motion does not enter), converted to the Y-up frame of BVH files when `y_up` (the inverse of the
axis conversion of Blender's BVH importer, p_bvh = C⁻¹ · p_blender), and scaled by the armature
object's scale, in metres (the scene's unit scale is applied too).

A bone's BVH-local rotation is R = rest · pose · rest⁻¹ with rest = bone.matrix_local's 3 × 3 (the
inverse of the importer's pose = rest⁻¹ · R · rest), conjugated by C⁻¹. Every product is computed
in double precision from Blender's single-precision values.
"""
import math

from . import mathx as mx

ROT_ORDER = "ZXY"  # channels "Zrotation Xrotation Yrotation": M = Rz · Rx · Ry
ROT_CHANNELS = ["Zrotation", "Xrotation", "Yrotation"]
POS_CHANNELS = ["Xposition", "Yposition", "Zposition"]
FINGERS = ("thumb", "index", "middle", "ring", "pinky")


class ExportError(ValueError):
    """A scene the add-on cannot turn into a take: the message names what is wrong."""


def _m3(m):
    """The 3 × 3 of a mathutils matrix, as doubles."""
    return [[float(m[i][j]) for j in range(3)] for i in range(3)]


def _v3(v):
    return [float(v[0]), float(v[1]), float(v[2])]


class Frame:
    """Armature space → the exported frame: p ↦ A · (S ∘ p), A = C⁻¹ or the identity."""

    def __init__(self, scale, y_up):
        self.scale = [float(s) for s in scale]
        self.a = mx.C_INV if y_up else mx.IDENTITY
        self.a_inv = mx.transpose(self.a)

    def point(self, p):
        return mx.mulv(self.a, [p[0] * self.scale[0], p[1] * self.scale[1], p[2] * self.scale[2]])

    def rotation(self, r):
        """An armature-space rotation (under uniform scale) in the exported frame."""
        return mx.mul(mx.mul(self.a, r), self.a_inv)

    def orientation(self, r):
        """An object's orientation (its own frame → armature space) in the exported frame: only the
        world axes change, p_bvh = A · R · p_object."""
        return mx.mul(self.a, r)

    def rotation_back(self, r):
        return mx.mul(mx.mul(self.a_inv, r), self.a)

    def point_back(self, p):
        """The exported frame → armature space (the inverse of point)."""
        q = mx.mulv(self.a_inv, p)
        return [q[0] / self.scale[0], q[1] / self.scale[1], q[2] / self.scale[2]]


def armature_frame(arm_ob, y_up, unit_scale=1.0):
    s = arm_ob.matrix_world.to_scale()
    if max(abs(s[0] - s[1]), abs(s[1] - s[2])) > 1e-6 * max(abs(s[0]), 1e-12):
        raise ExportError(f"armature {arm_ob.name}: non-uniform object scale {tuple(s)} is not "
                          "supported (apply the scale)")
    return Frame([float(c) * unit_scale for c in s], y_up)


def bone_order(arm):
    """Bones, parents before children (depth first, Blender's child order)."""
    out = []

    def visit(b):
        out.append(b)
        for c in b.children:
            visit(c)

    for b in arm.bones:
        if b.parent is None:
            visit(b)
    return out


def skeleton_joints(arm_ob, frame):
    """[{"name", "parent", "offset", "channels", "end_site"}] of the armature's bones, with the
    rest matrices (3 × 3, doubles) and their inverses."""
    bones = bone_order(arm_ob.data)
    index = {b.name: i for i, b in enumerate(bones)}
    joints, rests = [], []
    for b in bones:
        head = _v3(b.head_local)
        if b.parent is None:
            offset = frame.point(head)
            channels = POS_CHANNELS + ROT_CHANNELS
        else:
            ph = _v3(b.parent.head_local)
            offset = frame.point([head[0] - ph[0], head[1] - ph[1], head[2] - ph[2]])
            channels = list(ROT_CHANNELS)
        end_site = None
        if not b.children:
            tail = _v3(b.tail_local)
            end_site = frame.point([tail[0] - head[0], tail[1] - head[1], tail[2] - head[2]])
        joints.append({"name": b.name, "parent": index[b.parent.name] if b.parent else -1,
                       "offset": offset, "channels": channels, "end_site": end_site})
        rest = _m3(b.matrix_local)
        rests.append((rest, mx.inverse(rest)))
    return joints, rests


def basis_rotation(pb):
    """A pose bone's basis rotation (3 × 3, doubles)."""
    mode = pb.rotation_mode
    if mode == "QUATERNION":
        return mx.quat_to_matrix([float(c) for c in pb.rotation_quaternion])
    if mode == "AXIS_ANGLE":
        return mx.axis_angle_to_matrix([float(c) for c in pb.rotation_axis_angle])
    return mx.blender_euler_to_matrix(mode, _v3(pb.rotation_euler))


def sample_motion(scene, arm_ob, frames, frame, joints, rests, colliders=(), progress=None):
    """Channel rows (one per frame) of the armature's animation, and each collider object's matrix
    in armature space per frame (4 × 4 as lists of doubles). Sets the scene's frame (restored)."""
    rows = []
    bones = [arm_ob.pose.bones[j["name"]] for j in joints]
    arm_inv = arm_ob.matrix_world.inverted_safe()
    col_mats = [[] for _ in colliders]
    current = scene.frame_current
    try:
        for fi, f in enumerate(frames):
            scene.frame_set(f)
            row = []
            for j, pb, (rest, rest_inv) in zip(joints, bones, rests):
                r = frame.rotation(mx.mul(mx.mul(rest, basis_rotation(pb)), rest_inv))
                if j["parent"] < 0:
                    loc = mx.mulv(rest, _v3(pb.location))
                    head = _v3(pb.bone.head_local)
                    row += frame.point([head[0] + loc[0], head[1] + loc[1], head[2] + loc[2]])
                row += [math.degrees(a) for a in mx.matrix_to_euler(ROT_ORDER, r)]
            rows.append(row)
            for ci, ob in enumerate(colliders):
                m = arm_inv @ ob.matrix_world
                col_mats[ci].append([[float(m[i][k]) for k in range(4)] for i in range(4)])
            if progress and fi % 25 == 0:
                progress(fi / max(1, len(frames)))
    finally:
        scene.frame_set(current)
    return rows, col_mats


def collider_mesh(ob, depsgraph, frame):
    """Triangulated evaluated mesh: vertices (flat, metres) in the object's frame including its
    scale relative to the armature (the scale taken from the first sampled matrix), faces."""
    ev = ob.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    try:
        mesh.calc_loop_triangles()
        verts = [_v3(v.co) for v in mesh.vertices]
        faces = []
        for t in mesh.loop_triangles:
            faces += [int(t.vertices[0]), int(t.vertices[1]), int(t.vertices[2])]
    finally:
        ev.to_mesh_clear()
    if not faces:
        raise ExportError(f"collider {ob.name}: its mesh has no faces")
    return verts, faces


def split_scale(m):
    """4 × 4 (armature space) → (rotation 3 × 3, translation, column scales)."""
    cols = [[m[0][c], m[1][c], m[2][c]] for c in range(3)]
    scale = [math.sqrt(sum(v * v for v in col)) for col in cols]
    if min(scale) <= 0:
        raise ExportError("a collider has a zero scale")
    r = [[m[i][c] / scale[c] for c in range(3)] for i in range(3)]
    return r, [m[0][3], m[1][3], m[2][3]], scale


def collider_spec(ob, class_name, mats, frame, depsgraph):
    """{"name", "class", "vertices", "faces", "pose": ("static", [R|t] 3 × 4) or ("track", rows)}."""
    verts, faces = collider_mesh(ob, depsgraph, frame)
    _, _, scale0 = split_scale(mats[0])
    s = [scale0[c] * frame.scale[c] for c in range(3)]
    flat = []
    for v in verts:
        flat += [v[0] * s[0], v[1] * s[1], v[2] * s[2]]
    poses = []
    for m in mats:
        r, t, sc = split_scale(m)
        if max(abs(sc[c] - scale0[c]) for c in range(3)) > 1e-5 * max(scale0):
            raise ExportError(f"collider {ob.name}: its scale changes over the frames, which a "
                              "rigid collider cannot follow")
        r = frame.orientation(mx.orthonormalize(r))
        poses.append((r, frame.point(t)))
    static = all(m == mats[0] for m in mats)
    if static:
        r, t = poses[0]
        pose = ("static", [r[0] + [t[0]], r[1] + [t[1]], r[2] + [t[2]]])
    else:
        rows = []
        for r, t in poses:
            rows.append(list(t) + [math.degrees(a) for a in mx.matrix_to_euler(ROT_ORDER, r)])
        pose = ("track", rows)
    return {"name": ob.name, "class": class_name, "vertices": flat, "faces": faces, "pose": pose}


def finger_bones(hand_map):
    return [n for f in FINGERS for n in hand_map[f]]


# ------------------------------------------------------------------------------------------------
# Results → keyframes.

def key_tracks(arm_ob, frame, rests_by_name, tracks, frames):
    """tracks: [(side, joints, rotations)] with rotations[frame_index][joint] = (w, x, y, z), the
    BVH-local rotation in the exported frame. Keys every joint's pose rotation at every frame:
    pose = rest⁻¹ · R · rest, in the pose bone's rotation mode (Euler continuity kept)."""
    import mathutils

    if arm_ob.animation_data is None:
        arm_ob.animation_data_create()
    action = arm_ob.animation_data.action
    if action is None:
        action = arm_ob.animation_data.action = __import__("bpy").data.actions.new(arm_ob.name + "Action")
    keyed = 0
    for _side, names, rots in tracks:
        for ji, name in enumerate(names):
            pb = arm_ob.pose.bones.get(name)
            if pb is None:
                raise ExportError(f"the result names bone {name}, which the armature lacks")
            rest, rest_inv = rests_by_name[name]
            mode = pb.rotation_mode
            if mode == "QUATERNION":
                path, n = "rotation_quaternion", 4
            elif mode == "AXIS_ANGLE":
                path, n = "rotation_axis_angle", 4
            else:
                path, n = "rotation_euler", 3
            data_path = f'pose.bones["{_escape(name)}"].{path}'
            curves = []
            for i in range(n):
                fc = action.fcurves.find(data_path, index=i)
                if fc is None:
                    fc = action.fcurves.new(data_path, index=i, action_group=name)
                curves.append(fc)
            prev_e, prev_q = None, None
            values = []
            for fi in range(len(frames)):
                r = frame.rotation_back(mx.quat_to_matrix(rots[fi][ji]))
                basis = mx.mul(mx.mul(rest_inv, r), rest)
                if mode in ("QUATERNION", "AXIS_ANGLE"):
                    q = mx.matrix_to_quat(basis)
                    if prev_q is not None and sum(a * b for a, b in zip(q, prev_q)) < 0:
                        q = [-c for c in q]
                    prev_q = q
                    if mode == "QUATERNION":
                        values.append(q)
                    else:
                        qq = mathutils.Quaternion(q)
                        axis, angle = qq.to_axis_angle()
                        values.append([angle, axis[0], axis[1], axis[2]])
                else:
                    e = mathutils.Matrix(basis).to_euler(mode, prev_e) if prev_e else \
                        mathutils.Matrix(basis).to_euler(mode)
                    prev_e = e
                    values.append([e[0], e[1], e[2]])
            for i, fc in enumerate(curves):
                kp = fc.keyframe_points
                for fi, f in enumerate(frames):
                    kp.insert(f, values[fi][i], options={"REPLACE", "FAST"})
                fc.update()
            keyed += 1
    return keyed


def _escape(name):
    return name.replace("\\", "\\\\").replace('"', '\\"')


def tracks_from_response(resp):
    out = []
    for t in resp.tracks:
        nj = len(t.joints)
        rots = []
        r = t.rotations
        for f in range(t.num_frames):
            base = f * nj * 4
            rots.append([tuple(r[base + 4 * j: base + 4 * j + 4]) for j in range(nj)])
        out.append((t.side, list(t.joints), rots))
    return out


def tracks_from_bvh(path, hand_maps, joints_sent):
    """The finger rotations of a BVH the CLI wrote (local mode): same structure as
    tracks_from_response (rotations of the joints' own channel order)."""
    from fingersynth_client import read_bvh

    joints, _ft, frames, rows = read_bvh(path)
    col = 0
    where = {}
    for j in joints:
        rc = [c for c in j["channels"] if c.endswith("rotation")]
        if rc:
            first = col + j["channels"].index(rc[0])
            where[j["name"]] = (first, "".join(c[0] for c in rc))
        col += len(j["channels"])
    out = []
    for side, hm in hand_maps.items():
        names = finger_bones(hm)
        rots = []
        for r in rows:
            fr = []
            for n in names:
                c, order = where[n]
                m = mx.euler_to_matrix(order, [math.radians(a) for a in r[c:c + 3]])
                fr.append(tuple(mx.matrix_to_quat(m)))
            rots.append(fr)
        out.append((side, names, rots))
    return out
