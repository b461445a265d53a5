"""A small client: BVH in, BVH out, over the fingersynth.v1 protocol.

Takes are described by the same JSON files as the C++ tools (schemas/take.schema.json). This client
understands takes whose motions are BVH files and whose colliders are OBJ meshes with static, joint
or track poses, which is what the demo capture and the ManipNet examples use; the C++ client
(`fingersynth synthesize --server`) reads every format the core library reads.
"""
import json
import math
import os

import grpc

from fingersynth.v1 import fingersynth_pb2 as pb
from fingersynth.v1 import fingersynth_pb2_grpc as pb_grpc

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")


class BvhError(ValueError):
    pass


def read_bvh(path, unit_scale=1.0):
    """Parses a BVH file → (joints, frame_time, frames, rows). Positions (offsets, position
    channels) are multiplied by unit_scale (metres per file unit). joints: list of dicts with name,
    parent, offset, channels, end_site."""
    with open(path, encoding="utf-8") as f:
        tokens = f.read().split()
    pos = 0

    def take(expected=None):
        nonlocal pos
        if pos >= len(tokens):
            raise BvhError(f"{path}: unexpected end of file")
        t = tokens[pos]
        pos += 1
        if expected is not None and t != expected:
            raise BvhError(f"{path}: expected {expected!r}, got {t!r}")
        return t

    joints = []
    take("HIERARCHY")
    stack = []
    while True:
        t = take()
        if t in ("ROOT", "JOINT"):
            name = take()
            take("{")
            joints.append({"name": name, "parent": stack[-1] if stack else -1, "offset": None,
                           "channels": [], "end_site": None})
            stack.append(len(joints) - 1)
        elif t == "End":
            take("Site")
            take("{")
            take("OFFSET")
            joints[stack[-1]]["end_site"] = [float(take()) * unit_scale for _ in range(3)]
            take("}")
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = [float(take()) * unit_scale for _ in range(3)]
        elif t == "CHANNELS":
            n = int(take())
            joints[stack[-1]]["channels"] = [take() for _ in range(n)]
        elif t == "}":
            stack.pop()
            if not stack and pos < len(tokens) and tokens[pos] == "MOTION":
                break
        else:
            raise BvhError(f"{path}: unexpected token {t!r}")
    take("MOTION")
    take("Frames:")
    frames = int(take())
    take("Frame")
    take("Time:")
    frame_time = float(take())
    cols = sum(len(j["channels"]) for j in joints)
    values = tokens[pos:pos + frames * cols]
    if len(values) != frames * cols:
        raise BvhError(f"{path}: {frames} frames × {cols} channels declared, {len(values)} values found")
    scale = []
    for j in joints:
        scale += [unit_scale if c.endswith("position") else 1.0 for c in j["channels"]]
    rows = [[float(values[r * cols + c]) * scale[c] for c in range(cols)] for r in range(frames)]
    return joints, frame_time, frames, rows


def write_bvh(path, joints, frame_time, rows):
    """Writes a BVH file (metres) atomically: a temporary file, then rename. A row holds the
    joints' channels in list order; the file lists joints depth first (the order a reader gives
    them back), so the values are written in that order: a joint appended after others (a grafted
    finger) keeps its values."""
    children = {i: [] for i in range(len(joints))}
    for i, j in enumerate(joints):
        if j["parent"] >= 0:
            children[j["parent"]].append(i)
    first, col = [], 0
    for j in joints:
        first.append(col)
        col += len(j["channels"])
    out = ["HIERARCHY"]
    order = []  # value columns of the rows, in the file's joint order

    def emit(i, depth):
        j = joints[i]
        order.extend(range(first[i], first[i] + len(j["channels"])))
        ind = "  " * depth
        out.append(f"{ind}{'ROOT' if j['parent'] < 0 else 'JOINT'} {j['name']}")
        out.append(ind + "{")
        out.append(f"{ind}  OFFSET {' '.join(repr(v) for v in j['offset'])}")
        if j["channels"]:
            out.append(f"{ind}  CHANNELS {len(j['channels'])} {' '.join(j['channels'])}")
        for c in children[i]:
            emit(c, depth + 1)
        if j.get("end_site") is not None:
            out.append(f"{ind}  End Site")
            out.append(ind + "  {")
            out.append(f"{ind}    OFFSET {' '.join(repr(v) for v in j['end_site'])}")
            out.append(ind + "  }")
        out.append(ind + "}")

    for i, j in enumerate(joints):
        if j["parent"] < 0:
            emit(i, 0)
    out += ["MOTION", f"Frames: {len(rows)}", f"Frame Time: {frame_time!r}"]
    out += [" ".join(repr(r[c]) for c in order) for r in rows]
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write("\n".join(out) + "\n")
    os.replace(tmp, path)


def _motion(joints, frame_time, frames, rows, motion_id):
    m = pb.Motion(id=motion_id, frame_time_s=frame_time, num_frames=frames)
    for j in joints:
        pj = m.skeleton.joints.add(name=j["name"], parent=j["parent"], channels=j["channels"])
        pj.offset.x, pj.offset.y, pj.offset.z = j["offset"]
        if j["end_site"] is not None:
            pj.end_site.x, pj.end_site.y, pj.end_site.z = j["end_site"]
    for r in rows:
        m.channels.extend(r)
    return m


def _transform(pose):
    """3 × 4 row-major matrix of a take pose's translation and rotation_wxyz."""
    t = pose.get("translation", [0, 0, 0])
    w, x, y, z = pose.get("rotation_wxyz", [1, 0, 0, 0])
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    r = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return pb.Transform(m=[r[0][0], r[0][1], r[0][2], t[0], r[1][0], r[1][1], r[1][2], t[1],
                           r[2][0], r[2][1], r[2][2], t[2]])


def _obj(path, unit_scale):
    verts, faces = [], []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            p = line.split()
            if not p:
                continue
            if p[0] == "v":
                verts += [float(v) * unit_scale for v in p[1:4]]
            elif p[0] == "f":
                idx = [int(q.split("/")[0]) for q in p[1:]]
                idx = [i - 1 if i > 0 else len(verts) // 3 + i for i in idx]
                for k in range(1, len(idx) - 1):  # fan triangulation
                    faces += [idx[0], idx[k], idx[k + 1]]
    return pb.Mesh(vertices=verts, faces=faces)


def bvh_take_request(take_path, hand_maps):
    """A SynthesizeRequest for a take JSON file. hand_maps: {side: {"wrist": name, "thumb": [...],
    ...}} as returned by Client.hand_maps_of(...) or written by hand; the server checks them."""
    with open(take_path, encoding="utf-8") as f:
        spec = json.load(f)
    base = os.path.dirname(os.path.abspath(take_path))
    scale = spec.get("unit_scale", 1.0)
    req = pb.SynthesizeRequest(skip_tracks=True)
    req.take.name = spec.get("name", os.path.splitext(os.path.basename(take_path))[0])
    bvh = {}
    for m in spec["motions"]:
        parsed = read_bvh(os.path.join(base, m["file"]), m.get("unit_scale", scale))
        bvh[m["id"]] = parsed
        req.take.motions.append(_motion(*parsed, m["id"]))
    for h in spec.get("hands", []):
        side = h["side"]
        hm = hand_maps[side]
        ph = req.take.hands.add(side=side, motion=h.get("motion", spec["motions"][0]["id"]), wrist=hm["wrist"])
        for finger in ("thumb", "index", "middle", "ring", "pinky"):
            getattr(ph, finger).extend(hm[finger])
        if hm.get("tips"):
            ph.tips.extend(hm["tips"])
    for c in spec.get("colliders", []):
        pc = req.take.colliders.add(name=c.get("name", c["class"]), class_name=c["class"])
        pc.mesh.CopyFrom(_obj(os.path.join(base, c["mesh"]), c.get("unit_scale", scale)))
        pose = c["pose"]
        if pose["type"] == "static":
            pc.pose.static_pose.CopyFrom(_transform(pose))
        elif pose["type"] == "joint":
            pc.pose.joint.motion = pose.get("motion", spec["motions"][0]["id"])
            pc.pose.joint.joint = pose["joint"]
            pc.pose.joint.offset.CopyFrom(_transform(pose))
        elif pose["type"] == "track":
            parsed = read_bvh(os.path.join(base, pose["file"]), pose.get("unit_scale", scale))
            pc.pose.track.motion.CopyFrom(_motion(*parsed, pc.name + ".track"))
            pc.pose.track.offset.CopyFrom(_transform(pose))
        else:
            raise ValueError(f"{take_path}: collider {pc.name}: pose type {pose['type']!r}")
    return req, bvh


# grpc.health.v1.HealthCheckResponse.ServingStatus
_HEALTH = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


def _health_status(raw: bytes) -> int:
    """Field 1 (an enum, varint) of a serialized HealthCheckResponse; 0 when absent."""
    pos, status = 0, 0
    while pos < len(raw):
        key, pos = _varint(raw, pos)
        if key & 7 != 0:
            raise ValueError("HealthCheckResponse: unexpected wire type")
        value, pos = _varint(raw, pos)
        if key >> 3 == 1:
            status = value
    return status


def _varint(raw: bytes, pos: int):
    value, shift = 0, 0
    while True:
        if pos >= len(raw) or shift > 63:
            raise ValueError("HealthCheckResponse: truncated varint")
        b = raw[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, pos


def _read_small(variable, path):
    try:
        if os.path.getsize(path) > (1 << 20):
            raise ValueError(f"{variable}={path}: larger than 1 MiB")
        with open(path, "rb") as f:
            return f.read()
    except OSError as e:
        raise ValueError(f"{variable}={path}: {e.strerror}") from e


class Client:
    """One channel to a server, or to several replicas ("host:a,host:b" → round_robin).

    TLS and the bearer token (docs/deployment.md): `tls_ca` (the CA file that signed the server's
    certificate; giving any tls_* argument turns TLS on), `tls_cert` and `tls_key` (the client's
    certificate and key: mutual TLS), `tls_server_name` (the name checked in the server's
    certificate), `token` (sent as "authorization: Bearer <token>" with every call). Each defaults
    to the environment variable the C++ tools read: FINGERSYNTH_TLS_CA, FINGERSYNTH_TLS_CERT,
    FINGERSYNTH_TLS_KEY, FINGERSYNTH_TLS_SERVER_NAME, FINGERSYNTH_TOKEN (or FINGERSYNTH_TOKEN_FILE).
    """

    def __init__(self, target: str, max_message_bytes: int = 1 << 30, tls_ca: str = None,
                 tls_cert: str = None, tls_key: str = None, tls_server_name: str = None,
                 token: str = None) -> None:
        env = os.environ.get
        tls_ca = tls_ca or env("FINGERSYNTH_TLS_CA") or None
        tls_cert = tls_cert or env("FINGERSYNTH_TLS_CERT") or None
        tls_key = tls_key or env("FINGERSYNTH_TLS_KEY") or None
        tls_server_name = tls_server_name or env("FINGERSYNTH_TLS_SERVER_NAME") or None
        if token is None:
            token = env("FINGERSYNTH_TOKEN") or None
            if token is None and env("FINGERSYNTH_TOKEN_FILE"):
                token = _read_small("FINGERSYNTH_TOKEN_FILE",
                                    env("FINGERSYNTH_TOKEN_FILE")).decode("ascii").strip()
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("tls_cert and tls_key go together (mutual TLS)")
        self._metadata = (("authorization", f"Bearer {token}"),) if token else None
        if "," in target and not target.startswith(("ipv4:", "ipv6:")):
            target = "ipv4:" + target
        options = [("grpc.max_receive_message_length", max_message_bytes),
                   ("grpc.max_send_message_length", max_message_bytes),
                   ("grpc.service_config", json.dumps({"loadBalancingConfig": [{"round_robin": {}}]}))]
        if tls_ca or tls_cert or tls_server_name:
            if tls_server_name:
                options.append(("grpc.ssl_target_name_override", tls_server_name))
            creds = grpc.ssl_channel_credentials(
                root_certificates=_read_small("FINGERSYNTH_TLS_CA", tls_ca) if tls_ca else None,
                private_key=_read_small("FINGERSYNTH_TLS_KEY", tls_key) if tls_key else None,
                certificate_chain=_read_small("FINGERSYNTH_TLS_CERT", tls_cert) if tls_cert else None)
            self.channel = grpc.secure_channel(target, creds, options=options)
        else:
            self.channel = grpc.insecure_channel(target, options=options)
        self.stub = pb_grpc.FingerSynthesisStub(self.channel)

    def health(self, timeout: float = 10) -> str:
        """The standard grpc.health.v1 check of the whole server: "SERVING", "NOT_SERVING" (loading
        its database, draining) …; raises grpc.RpcError when nothing answers."""
        check = self.channel.unary_unary("/grpc.health.v1.Health/Check",
                                         request_serializer=lambda b: b,
                                         response_deserializer=lambda b: b)
        status = _health_status(check(b"", timeout=timeout, metadata=self._metadata))
        return _HEALTH.get(status, f"UNKNOWN({status})")

    def info(self, timeout: float = 30) -> pb.DatabaseInfo:
        return self.stub.GetDatabaseInfo(pb.GetDatabaseInfoRequest(), timeout=timeout,
                                         metadata=self._metadata)

    def query(self, request: pb.QueryNearestSegmentsRequest,
              timeout: float = 30) -> pb.QueryNearestSegmentsResponse:
        """QueryNearestSegments: the k nearest database segments of each wrist trajectory."""
        return self.stub.QueryNearestSegments(request, timeout=timeout, metadata=self._metadata)

    def find_hands(self, request: pb.FindHandsRequest,
                   timeout: float = 60) -> pb.FindHandsResponse:
        """FindHands: a skeleton's hands by the server's rules (presets, then the structural rule),
        and with request.graft the database's hand grafted onto wrists without fingers."""
        return self.stub.FindHands(request, timeout=timeout, metadata=self._metadata)

    def synthesize_unary(self, request: pb.SynthesizeRequest,
                         timeout: float = 600) -> pb.SynthesizeResponse:
        """Synthesize in one response (no progress; limited by the message size)."""
        return self.stub.Synthesize(request, timeout=timeout, metadata=self._metadata)

    def synthesize(self, request: pb.SynthesizeRequest, timeout: float = 600,
                   progress=None) -> pb.SynthesizeResponse:
        """SynthesizeStream; returns the SynthesizeResponse (chunks reassembled)."""
        data, count = [], None
        for msg in self.stub.SynthesizeStream(request, timeout=timeout, metadata=self._metadata):
            if msg.HasField("progress"):
                if progress:
                    progress(msg.progress.stage, msg.progress.fraction)
            else:
                if msg.chunk.index != len(data):
                    raise RuntimeError(f"chunk {msg.chunk.index} arrived, expected {len(data)}")
                data.append(msg.chunk.data)
                count = msg.chunk.count
        if count is None or len(data) != count:
            raise RuntimeError(f"received {len(data)} of {count} chunks")
        out = pb.SynthesizeResponse()
        out.ParseFromString(b"".join(data))
        return out

    def close(self) -> None:
        self.channel.close()
