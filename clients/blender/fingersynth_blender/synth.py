"""Synthesis from the add-on's settings: the scene's take, sent to a server (gRPC) or to the
fingersynth CLI (local mode), and the result keyed. Nothing in the scene changes until the
result is in hand (an error leaves the scene as it was)."""
import json
import os
import shutil
import subprocess
import tempfile
import time

import bpy

from . import export as ex
from . import graft as gr
from . import mathx as mx

MOTION_ID = "body"


class SynthError(RuntimeError):
    pass


def _client():
    try:
        import grpc
        from fingersynth_client import Client
    except ImportError as e:
        raise SynthError(f"the fingersynth client is not importable ({e}): install the add-on "
                         "zip (it bundles fingersynth_client) and python3-grpcio") from e
    return grpc, Client


def _local_paths(s):
    """The local mode's CLI and database, checked to exist."""
    cli = shutil.which(bpy.path.abspath(s.cli)) or bpy.path.abspath(s.cli)
    if not os.path.isfile(cli):
        raise SynthError(f"the fingersynth CLI {s.cli!r} was not found")
    db = bpy.path.abspath(s.database)
    if not os.path.isfile(db):
        raise SynthError(f"the database {s.database!r} was not found")
    return cli, db


def test_connection(s):
    if s.mode == "LOCAL":
        cli, db = _local_paths(s)
        return f"local: {cli} with {db}"
    grpc, Client = _client()
    c = Client(s.server)
    try:
        status = c.health(timeout=5)
    except grpc.RpcError as e:
        raise SynthError(f"server {s.server}: {e.code().name}: {e.details()}") from e
    finally:
        c.close()
    if status != "SERVING":
        raise SynthError(f"server {s.server}: {status}")
    return f"server {s.server}: SERVING"


# ------------------------------------------------------------------------------------------------
# The scene's take.

def _frames(scene, s):
    start, end = ((scene.frame_start, scene.frame_end) if s.use_scene_range
                  else (s.frame_start, s.frame_end))
    if end < start:
        raise SynthError(f"the frame range {start}–{end} is empty")
    return list(range(start, end + 1))


def _hands(joints, s, stored):
    """{side: map} of the hands found (a previous graft's `stored` maps first, then the naming
    presets), the sides whose wrists have no finger bones (to graft when s.graft), and why the
    presets found nothing (when they found no hand)."""
    try:
        from fingersynth_client.hands import HandDetectionError, find_hands
    except ImportError as e:
        raise SynthError(f"the fingersynth client is not importable ({e}): install the add-on "
                         "zip (it bundles fingersynth_client)") from e

    single = None if s.one_hand_side == "NONE" else s.one_hand_side
    if single is None and any(j["name"] == "WRIST" for j in joints) and not stored:
        raise SynthError("the armature has a ManipNet-style WRIST bone whose name carries no side: "
                         "choose the one-hand rig side in the panel")
    maps, notes, to_graft = dict(stored), [], []
    try:
        searches = find_hands(joints, single)
    except HandDetectionError as e:
        if not stored:
            raise SynthError(str(e)) from e
        searches = []
    for h in searches:
        if h["side"] in maps:
            continue
        if h["outcome"] == "found":
            maps[h["side"]] = h["map"]
        elif h["outcome"] == "wrist_only":
            if not s.graft:
                raise SynthError(f"the armature has no finger bones for the {h['side']} hand "
                                 f"(wrist {h['wrist']}): tick \"Graft missing fingers\" to add "
                                 "the database's hand")
            to_graft.append(h["side"])
        elif h["outcome"] == "refused":
            raise SynthError(f"{h['side']} hand: {h['reason']}")
        else:
            notes.append(f"{h['side']}: {h['reason']}")
    # No hand by the presets: the server's rules (FindHands: presets, then the structural rule)
    # decide, and say why not (`_graft` with every side, below).
    return maps, to_graft, "; ".join(notes)


def scene_take(context, s, progress=None):
    """Everything the request needs, from the scene (does not modify it but for the current frame,
    restored)."""
    scene = context.scene
    arm = s.armature
    if arm is None or arm.type != "ARMATURE":
        raise SynthError("choose an armature object in the panel")
    frames = _frames(scene, s)
    unit = scene.unit_settings.scale_length if scene.unit_settings.system != "NONE" else 1.0
    frame = ex.armature_frame(arm, s.y_up, unit)
    joints, rests = ex.skeleton_joints(arm, frame)
    if not joints:
        raise SynthError(f"armature {arm.name} has no bones")
    maps, to_graft, why = _hands(joints, s, gr.stored_hands(arm.data))
    objs, classes = [], []
    for i, c in enumerate(s.colliders):
        if c.object is None:
            raise SynthError(f"collider {i + 1}: no object chosen")
        if c.object.type != "MESH":
            raise SynthError(f"collider {c.object.name}: not a mesh")
        if not c.class_name.strip():
            raise SynthError(f"collider {c.object.name}: give it a class (cup, ball, table, ...)")
        if c.object in objs:
            raise SynthError(f"collider {c.object.name} is listed twice")
        objs.append(c.object)
        classes.append(c.class_name.strip())
    fps = scene.render.fps / scene.render.fps_base
    rows, mats = ex.sample_motion(scene, arm, frames, frame, joints, rests, objs, progress)
    depsgraph = context.evaluated_depsgraph_get()
    colliders = [ex.collider_spec(ob, cl, m, frame, depsgraph) for ob, cl, m in zip(objs, classes, mats)]
    return {"name": arm.name, "frames": frames, "frame_time": 1.0 / fps, "joints": joints,
            "rests": {j["name"]: r for j, r in zip(joints, rests)}, "rows": rows, "hands": maps,
            "colliders": colliders, "frame": frame, "to_graft": to_graft, "presets_why": why}


def _motion(pb, joints, frame_time, rows, motion_id):
    m = pb.Motion(id=motion_id, frame_time_s=frame_time, num_frames=len(rows))
    for j in joints:
        pj = m.skeleton.joints.add(name=j["name"], parent=j["parent"], channels=j["channels"])
        pj.offset.x, pj.offset.y, pj.offset.z = j["offset"]
        if j.get("end_site") is not None:
            pj.end_site.x, pj.end_site.y, pj.end_site.z = j["end_site"]
    for r in rows:
        m.channels.extend(r)
    return m


def build_request(take):
    from fingersynth.v1 import fingersynth_pb2 as pb

    req = pb.SynthesizeRequest(skip_channels=True)
    req.take.name = take["name"]
    req.take.motions.append(_motion(pb, take["joints"], take["frame_time"], take["rows"], MOTION_ID))
    for side, hm in take["hands"].items():
        h = req.take.hands.add(side=side, motion=MOTION_ID, wrist=hm["wrist"])
        for f in ex.FINGERS:
            getattr(h, f).extend(hm[f])
        if any(hm.get("tips") or []):
            h.tips.extend(hm["tips"])
    for c in take["colliders"]:
        pc = req.take.colliders.add(name=c["name"], class_name=c["class"])
        pc.mesh.vertices.extend(c["vertices"])
        pc.mesh.faces.extend(c["faces"])
        kind, data = c["pose"]
        if kind == "static":
            pc.pose.static_pose.m.extend([v for row in data for v in row])
        else:
            track = [{"name": c["name"], "parent": -1, "offset": [0.0, 0.0, 0.0],
                      "channels": ex.POS_CHANNELS + ex.ROT_CHANNELS, "end_site": None}]
            pc.pose.track.motion.CopyFrom(_motion(pb, track, take["frame_time"], data,
                                                  c["name"] + ".track"))
            pc.pose.track.offset.m.extend([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0])
    return req


# ------------------------------------------------------------------------------------------------
# Local mode: a take folder for the CLI.

def _quat_of(r):
    return mx.matrix_to_quat(r)


def write_take_files(take, folder):
    from fingersynth_client import write_bvh

    write_bvh(os.path.join(folder, MOTION_ID + ".bvh"), take["joints"], take["frame_time"],
              take["rows"])
    spec = {"name": take["name"], "unit_scale": 1.0,
            "motions": [{"id": MOTION_ID, "file": MOTION_ID + ".bvh"}], "hands": [], "colliders": []}
    for side, hm in take["hands"].items():
        m = {"side": side, "wrist": hm["wrist"], "fingers": {f: hm[f] for f in ex.FINGERS}}
        tips = {f: t for f, t in zip(ex.FINGERS, hm.get("tips") or []) if t}
        if tips:
            m["tips"] = tips
        spec["hands"].append({"side": side, "motion": MOTION_ID, "hand_map": m})
    for i, c in enumerate(take["colliders"]):
        mesh = f"collider{i}.obj"
        with open(os.path.join(folder, mesh), "w", encoding="utf-8") as f:
            v = c["vertices"]
            for k in range(0, len(v), 3):
                f.write(f"v {v[k]!r} {v[k + 1]!r} {v[k + 2]!r}\n")
            fc = c["faces"]
            for k in range(0, len(fc), 3):
                f.write(f"f {fc[k] + 1} {fc[k + 1] + 1} {fc[k + 2] + 1}\n")
        kind, data = c["pose"]
        if kind == "static":
            r = [row[:3] for row in data]
            pose = {"type": "static", "translation": [row[3] for row in data],
                    "rotation_wxyz": _quat_of(r)}
        else:
            track = f"collider{i}_track.bvh"
            write_bvh(os.path.join(folder, track),
                      [{"name": "object", "parent": -1, "offset": [0.0, 0.0, 0.0],
                        "channels": ex.POS_CHANNELS + ex.ROT_CHANNELS, "end_site": [0.0, 0.0, 0.0]}],
                      take["frame_time"], data)
            pose = {"type": "track", "file": track}
        spec["colliders"].append({"name": c["name"], "class": c["class"], "mesh": mesh,
                                  "unit_scale": 1.0, "pose": pose})
    path = os.path.join(folder, "take.take.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump(spec, f, indent=1)
    return path


def _run_local(s, take, progress):
    cli, db = _local_paths(s)
    folder = tempfile.mkdtemp(prefix="fingersynth_blender_")
    try:
        take_path = write_take_files(take, folder)
        out = os.path.join(folder, "out")
        progress("synthesize (local)", 0.1)
        try:
            p = subprocess.run([cli, "synthesize", "--db", db, "--take", take_path, "--out", out],
                               capture_output=True, text=True, timeout=s.timeout_s)
        except subprocess.TimeoutExpired as e:
            raise SynthError(f"the fingersynth CLI took more than {s.timeout_s} s") from e
        if p.returncode != 0:
            msg = (p.stderr.strip() or p.stdout.strip()).splitlines()
            raise SynthError("fingersynth CLI: " + (msg[-1] if msg else f"exit {p.returncode}"))
        return ex.tracks_from_bvh(os.path.join(out, MOTION_ID + ".bvh"), take["hands"],
                                  take["joints"])
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _run_server(s, take, progress):
    grpc, Client = _client()
    req = build_request(take)
    dump = os.environ.get("FINGERSYNTH_BLENDER_DUMP_REQUEST")
    if dump:
        with open(dump, "wb") as f:
            f.write(req.SerializeToString())
    c = Client(s.server)
    try:
        resp = c.synthesize(req, timeout=s.timeout_s, progress=progress)
    except grpc.RpcError as e:
        raise SynthError(f"server {s.server}: {e.code().name}: {e.details()}") from e
    except RuntimeError as e:
        raise SynthError(f"server {s.server}: {e}") from e
    finally:
        c.close()
    tracks = ex.tracks_from_response(resp)
    n = len(take["frames"])
    for side, names, rots in tracks:
        if len(rots) != n:
            raise SynthError(f"server {s.server}: the {side} track has {len(rots)} frames, "
                             f"{n} were sent")
    return tracks


def _graft(s, take):
    """The server's (or the local CLI's) FindHands for the take: the grafts of its finger-less
    wrists, or, when the presets found no hand at all, every hand the server's rules find."""
    single = None if s.one_hand_side == "NONE" else s.one_hand_side
    every = not take["hands"] and not take["to_graft"]
    try:
        if s.mode == "LOCAL":
            cli, db = _local_paths(s)
            resp = gr.find_hands_local(cli, db, take["joints"], single, s.timeout_s, s.graft)
        else:
            _client()
            resp = gr.find_hands_server(s.server, take["joints"], single, s.timeout_s, s.graft)
        return gr.plan(resp, take["joints"], None if every else take["to_graft"])
    except gr.GraftError as e:
        if every:
            raise SynthError("no hand found in the armature by the naming presets (Mixamo/"
                             "HumanIK, UE4/UE5, Unity, Rokoko, Biped, Daz, Rigify, SEG, ManipNet: "
                             f"{take['presets_why']}) nor by the server's rules: {e}") from e
        raise SynthError(f"grafting the {' and '.join(take['to_graft'])} hand: {e}") from e


def synthesize(context, s, progress):
    t0 = time.time()
    progress("export", 0.0)
    take = scene_take(context, s, lambda f: progress("export", 0.05 * f))
    graft = None
    if take["to_graft"] or not take["hands"]:
        progress("graft", 0.05)
        graft = _graft(s, take)
        take = gr.extend_take(take, graft)
    t1 = time.time()
    tracks = (_run_local if s.mode == "LOCAL" else _run_server)(s, take, progress)
    t2 = time.time()
    # Only now does the scene change: the grafted bones, then every key.
    rests = take["rests"]
    added = []
    if graft is not None:
        added = gr.add_bones(context, s.armature, take["frame"], graft)
        joints, rest_list = ex.skeleton_joints(s.armature, take["frame"])
        rests = {j["name"]: r for j, r in zip(joints, rest_list)}
        tracks = gr.frame_tracks(graft, len(take["frames"])) + tracks
    keyed = ex.key_tracks(s.armature, take["frame"], rests, tracks, take["frames"])
    t3 = time.time()
    frames = len(graft["frames"]) if graft else 0
    sides = ", ".join(t[0] for t in tracks if len(t[1]) > 1)
    grafted = (f"; grafted {len(added)} bones ({', '.join(graft['frames'])}), their hand "
               f"frames keyed" if added else "")
    return (f"keyed {keyed - frames} finger bones ({sides}) over frames {take['frames'][0]}–"
            f"{take['frames'][-1]}{grafted} (export {t1 - t0:.1f} s, synthesis {t2 - t1:.1f} s, "
            f"keys {t3 - t2:.1f} s)")
