"""Grafting: finger bones for an armature whose wrists have none, from the database's hand rig.

The rules are the server's (the FindHands RPC; in local mode `fingersynth hands --graft --db`, the
same code in process): core/graft.h adds under each finger-less wrist a hand-frame joint held at one
constant rotation and the rig's five chains, scaled to the forearm. The add-on never grafts by
itself: it sends the armature's skeleton (the exported frame, metres), receives the grafted
skeleton and the grafted hands' maps, and

1. extends the take it synthesizes (`extend_take`): the new joints appended to the skeleton, the
   hand frame's constant rotation as its channels at every frame, the fingers at rest;
2. after a successful synthesis, creates the bones (`add_bones`): each new joint a bone whose head
   is the joint's rest position (BVH rest pose: every rotation zero, so the fingers point the way
   the rig's do in its own rest frame, and the constant hand-frame key turns them onto the hand),
   its tail at its first child or End Site, parented as in the grafted skeleton, not connected;
   and records the grafted hands' maps on the armature (`HANDS_PROPERTY`, JSON) so that the next
   synthesis finds them (the grafted names follow no preset).

The hand-frame bones are keyed with their constant rotation over the frame range, as the finger
bones are keyed with the synthesized rotations: one undo step with the rest of the operator.
"""
import json
import os
import subprocess
import tempfile

from . import export as ex
from . import mathx as mx

HANDS_PROPERTY = "fingersynth_hands"  # on the armature data: {side: hand map}
_MIN_BONE_M = 1e-4  # a bone shorter than this gets the direction of its parent


class GraftError(RuntimeError):
    pass


def stored_hands(arm):
    """The hand maps a previous graft recorded on the armature data, {side: map}; only those
    whose bones all still exist."""
    raw = arm.get(HANDS_PROPERTY)
    if not raw:
        return {}
    try:
        maps = json.loads(raw)
    except (TypeError, ValueError):
        return {}
    out = {}
    for side, m in maps.items():
        names = [m.get("wrist")] + [n for f in ex.FINGERS for n in m.get(f, [])]
        if all(n in arm.bones for n in names):
            out[side] = m
    return out


def _map_of(hand):
    """A FindHands HandSpec (as a dict with proto field names) → the add-on's hand map."""
    m = {"wrist": hand["wrist"]}
    for f in ex.FINGERS:
        m[f] = list(hand.get(f, []))
    tips = list(hand.get("tips", []))
    m["tips"] = tips if len(tips) == 5 else [""] * 5
    return m


def _skeleton_request(pb, joints, hand_side, graft):
    req = pb.FindHandsRequest(graft=graft, hand_side=hand_side or "")
    for j in joints:
        pj = req.skeleton.joints.add(name=j["name"], parent=j["parent"], channels=j["channels"])
        pj.offset.x, pj.offset.y, pj.offset.z = j["offset"]
        if j.get("end_site") is not None:
            pj.end_site.x, pj.end_site.y, pj.end_site.z = j["end_site"]
    return req


def find_hands_server(server, joints, hand_side, timeout_s, graft=True):
    """The server's FindHands answer as a dict (proto field names)."""
    import grpc
    from google.protobuf.json_format import MessageToDict
    from fingersynth.v1 import fingersynth_pb2 as pb
    from fingersynth_client import Client

    c = Client(server)
    try:
        resp = c.find_hands(_skeleton_request(pb, joints, hand_side, graft),
                            timeout=timeout_s)
    except grpc.RpcError as e:
        raise GraftError(f"server {server}: {e.code().name}: {e.details()}") from e
    finally:
        c.close()
    return MessageToDict(resp, preserving_proto_field_name=True)


def find_hands_local(cli, db, joints, hand_side, timeout_s, graft=True):
    """`fingersynth hands [--graft] --db DB --json` on the skeleton (a one-frame BVH in metres)."""
    from fingersynth_client import write_bvh

    with tempfile.TemporaryDirectory(prefix="fingersynth_graft_") as folder:
        path = os.path.join(folder, "skeleton.bvh")
        width = sum(len(j["channels"]) for j in joints)
        write_bvh(path, joints, 1.0 / 30, [[0.0] * width])
        args = [cli, "hands", "--bvh", path, "--db", db, "--json"] + (["--graft"] if graft else [])
        if hand_side:
            args += ["--hand-side", hand_side]
        try:
            p = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired as e:
            raise GraftError(f"fingersynth hands took more than {timeout_s} s") from e
    if p.returncode != 0:
        msg = (p.stderr.strip() or p.stdout.strip()).splitlines()
        raise GraftError("fingersynth hands: " + (msg[-1] if msg else f"exit {p.returncode}"))
    try:
        return json.loads(p.stdout)
    except ValueError as e:
        raise GraftError(f"fingersynth hands --json printed no JSON ({e})") from e


def _joint_of(pj):
    def v(d):
        return [float(d.get("x", 0.0)), float(d.get("y", 0.0)), float(d.get("z", 0.0))]

    return {"name": pj["name"], "parent": int(pj.get("parent", 0)), "offset": v(pj.get("offset", {})),
            "channels": list(pj.get("channels", [])),
            "end_site": v(pj["end_site"]) if "end_site" in pj else None}


def plan(resp, joints, sides):
    """What FindHands gives for `sides` (None: every hand it found): {"joints": the grafted
    skeleton's joints (the add-on's dicts), "hands": {side: map}, "frames": {side: (frame joint,
    w x y z)} of the grafted ones, "added": [names]}. The original joints must come back
    unchanged (name, parent, channels), else an error."""
    gj = [_joint_of(pj) for pj in resp.get("skeleton", {}).get("joints", [])]
    if len(gj) < len(joints):
        raise GraftError("the grafted skeleton has fewer joints than the armature")
    for a, b in zip(joints, gj):
        if (a["name"], a["parent"], a["channels"]) != (b["name"], b["parent"], b["channels"]):
            raise GraftError(f"the grafted skeleton changed joint {a['name']}")
    out = {"joints": gj, "hands": {}, "frames": {}, "added": []}
    for h in resp.get("hands", []):
        side = h["hand"]["side"]
        if sides is not None and (h.get("rule") != "graft" or side not in sides):
            continue
        out["hands"][side] = _map_of(h["hand"])
        if h.get("rule") != "graft":
            continue
        q = [float(c) for c in h.get("frame_rotation", [])]
        if len(q) != 4:
            raise GraftError(f"the {side} graft came without its hand-frame rotation")
        out["frames"][side] = (h["hand"]["wrist"], q)
        out["added"] += list(h.get("added", []))
    missing = [s for s in (sides or []) if s not in out["hands"]]
    if missing:
        raise GraftError("the server grafted no " + " and no ".join(missing) + " hand")
    if not out["hands"]:
        raise GraftError("it found no hand")
    return out


def extend_take(take, g):
    """The take with the grafted joints: the hand frames' channels hold their constant rotation
    (Euler angles in their own channel order, degrees), the fingers their rest (zeros)."""
    import math

    known = {j["name"] for j in take["joints"]}
    extra = []
    frame_q = {name: q for name, q in g["frames"].values()}
    for j in g["joints"]:
        if j["name"] in known:
            continue
        rot = [c for c in j["channels"] if c.endswith("rotation")]
        if len(rot) != len(j["channels"]):
            raise GraftError(f"grafted joint {j['name']} has position channels")
        if j["name"] in frame_q and rot:
            order = "".join(c[0] for c in rot)
            extra += [math.degrees(a) for a in
                      mx.matrix_to_euler(order, mx.quat_to_matrix(frame_q[j["name"]]))]
        else:
            extra += [0.0] * len(rot)
    out = dict(take)
    out["joints"] = g["joints"]
    out["rows"] = [r + extra for r in take["rows"]]
    out["hands"] = dict(take["hands"])
    out["hands"].update(g["hands"])
    return out


def add_bones(context, arm_ob, frame, g):
    """Creates the grafted bones on `arm_ob` (edit mode, restored) and records the grafted hands'
    maps. Returns the names created."""
    import bpy
    from mathutils import Vector

    joints = g["joints"]
    rest = []  # rest positions in the exported frame (BVH rest: offsets summed)
    for j in joints:
        p = rest[j["parent"]] if j["parent"] >= 0 else [0.0, 0.0, 0.0]
        rest.append([p[0] + j["offset"][0], p[1] + j["offset"][1], p[2] + j["offset"][2]])
    children = {i: [] for i in range(len(joints))}
    for i, j in enumerate(joints):
        if j["parent"] >= 0:
            children[j["parent"]].append(i)
    existing = set(arm_ob.data.bones.keys())
    new = [i for i, j in enumerate(joints) if j["name"] not in existing]
    if not new:
        return []
    view_layer = context.view_layer
    active, mode = view_layer.objects.active, arm_ob.mode
    hidden = arm_ob.hide_get()
    arm_ob.hide_set(False)
    view_layer.objects.active = arm_ob
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        eb = arm_ob.data.edit_bones
        for i in new:
            j = joints[i]
            head = Vector(frame.point_back(rest[i]))
            kids = children[i]
            if kids:
                d = [sum(joints[k]["offset"][c] for k in kids) / len(kids) for c in range(3)]
            else:
                d = j["end_site"] or [0.0, 0.0, 0.0]
            tail = Vector(frame.point_back([rest[i][c] + d[c] for c in range(3)]))
            if (tail - head).length < _MIN_BONE_M:
                parent = eb.get(joints[j["parent"]]["name"]) if j["parent"] >= 0 else None
                axis = (parent.tail - parent.head).normalized() if parent else Vector((0, 0, 1))
                tail = head + axis * 0.01
            b = eb.new(j["name"])
            b.head, b.tail, b.roll = head, tail, 0.0
            b.use_connect = False
            if j["parent"] >= 0:
                b.parent = eb[joints[j["parent"]]["name"]]
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        if mode != "OBJECT":
            bpy.ops.object.mode_set(mode=mode)
        view_layer.objects.active = active
        arm_ob.hide_set(hidden)
    maps = {}
    raw = arm_ob.data.get(HANDS_PROPERTY)
    if raw:
        try:
            maps = json.loads(raw)
        except ValueError:
            maps = {}
    maps.update(g["hands"])
    arm_ob.data[HANDS_PROPERTY] = json.dumps(maps)
    return [joints[i]["name"] for i in new]


def frame_tracks(g, n_frames):
    """The hand-frame bones' constant rotations as key_tracks tracks."""
    return [(side, [name], [[tuple(q)]] * n_frames) for side, (name, q) in g["frames"].items()]
