#!/usr/bin/python3
"""Issue 18's "what was tried" probes, re-measured on the built tools (docs/reliability.md).

  /usr/bin/python3 scripts/probe_reliability.py [--only files|db|rpc] [--json-out FILE]
      [--bin-dir DIR] [--db DB] [--data-dir DIR] [--timeout S] [--seed N]

files  malformed BVH, mesh (OBJ, OFF, STL, PLY), glTF, take, hand-map and manifest files made from
       real seeds (the demo capture beside --db, a YCB mesh of --data-dir), each run through the
       command that reads it; a failed run must leave its output as it was;
db     copies of --db with seeded corruption, each opened by `fingersynth synthesize` and its output
       compared with the original database's;
rpc    hostile calls to one fingersynth-server on --db (ephemeral loopback port); after each the
       server must still be SERVING, and at the end exit 0 on SIGTERM.

Prints per family a summary line and a Markdown table; progress goes to stderr. Every run has a
timeout and an address-space limit (TOOL_MEMORY, SERVER_MEMORY); everything written lives in one
temporary folder, removed at the end.
"""
import argparse
import dataclasses
import errno
import json
import math
import os
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOOL_MEMORY = 4 << 30     # address space of every tool run: "read without bound" ends in bad_alloc
SERVER_MEMORY = 8 << 30
SENTINEL = b"previous contents\n"
SPARSE_BYTES = (1 << 30) + 1  # a "1 GB" file: one byte over the mesh loader's 1 GiB limit

# Expectations: a malformed input must be refused, a valid one accepted; "judge" marks inputs for
# which either answer can be right (a bit flip that may leave a valid file), "asked" a call that
# the client itself deadlines or cancels.
ERROR, ACCEPT, JUDGE, ASKED = "error", "accept", "judge", "asked"


@dataclasses.dataclass
class Result:
    case: str
    outcome: str
    code: str
    message: str
    note: str = ""
    seconds: float = 0.0


@dataclasses.dataclass
class Run:
    rc: int | None       # exit status; None when ended by a signal or the timeout
    sig: int | None      # the signal that ended it (not our timeout's SIGKILL)
    timed_out: bool
    stdout: str
    stderr: str
    seconds: float
    peak_kib: int        # VmHWM as last seen while it ran


def progress(msg):
    print(msg, file=sys.stderr, flush=True)


def proc_status(pid, key):
    """A field of /proc/PID/status in kB (VmHWM, VmRSS), None when it cannot be read."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return None


def limited(memory):
    """A preexec_fn: address space limited to memory bytes, no core files."""
    def limits():
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    return limits


def spawn(cmd, memory, **kwargs):
    """Popen in a new session under limited(memory), retried while the binary is being relinked
    by a build in the same checkout (briefly not executable)."""
    for attempt in range(20):
        try:
            return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True,
                                    preexec_fn=limited(memory), **kwargs)
        except OSError as e:
            if attempt == 19 or e.errno not in (errno.EACCES, errno.ETXTBSY):
                raise
            time.sleep(3)


def run(cmd, timeout, cwd=None):
    """Runs cmd in its own session with an address-space limit and no core files; SIGKILLs its
    process group at the timeout. The peak resident memory is polled from /proc (wait4's
    ru_maxrss would count this script's own memory, inherited until exec)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = spawn(cmd, TOOL_MEMORY, cwd=cwd, stdout=out, stderr=err)
        t0 = time.monotonic()
        timed_out, peak = False, 0
        while True:
            pid, status = os.waitpid(p.pid, os.WNOHANG)
            if pid:
                break
            peak = proc_status(p.pid, "VmHWM") or peak
            if time.monotonic() - t0 > timeout:
                os.killpg(p.pid, signal.SIGKILL)
                _, status = os.waitpid(p.pid, 0)
                timed_out = True
                break
            time.sleep(0.005)
        p.returncode = status  # reaped above: Popen must not wait for it again
        seconds = time.monotonic() - t0
        out.seek(0)
        err.seek(0)
        return Run(os.WEXITSTATUS(status) if os.WIFEXITED(status) else None,
                   os.WTERMSIG(status) if os.WIFSIGNALED(status) and not timed_out else None,
                   timed_out, out.read().decode("utf-8", "replace"),
                   err.read().decode("utf-8", "replace"), seconds, peak)


def first_line(text, limit=180):
    for line in text.splitlines():
        if line.strip():
            line = line.strip()
            return line if len(line) <= limit else line[:limit] + "…"
    return ""


def signal_name(sig):
    try:
        return signal.Signals(sig).name
    except ValueError:
        return f"signal {sig}"


def write(path, data):
    with open(path, "wb") as f:
        f.write(data)
    return path


# ------------------------------------------------------------------------------------------------
# Family 1: malformed input files.

@dataclasses.dataclass
class FileCase:
    kind: str            # bvh obj off stl ply glb glbdir gltf take synth handmap manifest
    name: str
    content: object      # bytes, or one of SPECIALS
    expect: str
    named: str = ""      # the file the message must name (default: the case's own file)


SPECIALS = ("a directory", "a FIFO", "a symlink loop", "a symlink to /dev/zero",
            "a symlink to /dev/urandom", "a missing file", "a 1 GiB sparse file")
EXTENSIONS = {"bvh": ".bvh", "obj": ".obj", "off": ".off", "stl": ".stl", "ply": ".ply",
              "glb": ".glb", "glbdir": ".glb", "gltf": ".gltf", "take": ".take.json", "synth": ".take.json",
              "handmap": ".json", "manifest": ".json"}


def materialize(case, path, seed):
    """Writes a case's input at path: its bytes, or the special node it names."""
    c = case.content
    if isinstance(c, bytes):
        write(path, c)
    elif c == "a directory":
        os.mkdir(path)
    elif c == "a FIFO":
        os.mkfifo(path)
    elif c == "a symlink loop":
        os.symlink(path + ".loop", path)
        os.symlink(path, path + ".loop")
    elif c == "a symlink to /dev/zero":
        os.symlink("/dev/zero", path)
    elif c == "a symlink to /dev/urandom":
        os.symlink("/dev/urandom", path)
    elif c == "a 1 GiB sparse file":
        with open(path, "wb") as f:
            f.write(seed)
            f.truncate(SPARSE_BYTES)
    elif c != "a missing file":
        raise ValueError(c)


def sub(text, old, new, count=1):
    """text with the first `count` occurrences of old replaced (old must occur)."""
    if old not in text:
        raise ValueError(f"seed has no {old!r}")
    return text.replace(old, new, count)


def bit_flips(data, rng, n, lo=0):
    """n single-bit flips at seeded offsets ≥ lo: (bytes, description, expectation). A flip of
    a digit into another digit leaves a valid file (ACCEPT); others may or may not (JUDGE)."""
    b = bytearray(data)
    where, digits = [], True
    for _ in range(n):
        i = rng.randrange(lo, len(b))
        bit = rng.randrange(8)
        old = b[i]
        b[i] ^= 1 << bit
        digits = digits and chr(old).isdigit() and chr(b[i]).isdigit()
        where.append(f"byte {i} bit {bit}: {bytes([old])!r} → {bytes([b[i]])!r}")
    return bytes(b), ", ".join(where), ACCEPT if digits else JUDGE


def digit_flip(text, start):
    """text with the first digit at or after start changed to another digit."""
    i = next(k for k in range(start, len(text)) if text[k].isdigit())
    return text[:i] + str((int(text[i]) + 3) % 10) + text[i + 1:]


def deep(n, open_="[", close="]"):
    """n nested arrays."""
    return open_ * n + close * n


def deep_object(n):
    """n nested objects."""
    return '{"a":' * n + "1" + "}" * n


# --- seeds ---

def obj_geometry(obj_text):
    """Vertices and fan-triangulated faces (0-based) of an OBJ text."""
    verts, faces = [], []
    for line in obj_text.splitlines():
        p = line.split()
        if p and p[0] == "v":
            verts.append(tuple(float(x) for x in p[1:4]))
        elif p and p[0] == "f":
            idx = [int(q.split("/")[0]) - 1 for q in p[1:]]
            faces += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    return verts, faces


def off_text(verts, faces):
    out = ["OFF", f"{len(verts)} {len(faces)} 0"]
    out += [f"{x!r} {y!r} {z!r}" for x, y, z in verts]
    out += [f"3 {a} {b} {c}" for a, b, c in faces]
    return "\n".join(out) + "\n"


def stl_ascii(verts, faces):
    out = ["solid ycb"]
    for f in faces:
        out += [" facet normal 0 0 0", "  outer loop"]
        out += [f"   vertex {verts[i][0]!r} {verts[i][1]!r} {verts[i][2]!r}" for i in f]
        out += ["  endloop", " endfacet"]
    return "\n".join(out + ["endsolid ycb"]) + "\n"


def stl_binary(verts, faces, header=b"binary STL from a YCB mesh"):
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *verts[a], *verts[b], *verts[c], 0)
                    for a, b, c in faces)
    return header.ljust(80, b" ") + struct.pack("<I", len(faces)) + body


def ply_header(fmt, nv, nf):
    return (f"ply\nformat {fmt} 1.0\ncomment from a YCB mesh\nelement vertex {nv}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {nf}\nproperty list uchar int vertex_indices\nend_header\n")


def ply_ascii(verts, faces):
    out = [ply_header("ascii", len(verts), len(faces)).rstrip("\n")]
    out += [f"{x!r} {y!r} {z!r}" for x, y, z in verts]
    out += [f"3 {a} {b} {c}" for a, b, c in faces]
    return "\n".join(out) + "\n"


def ply_binary(verts, faces):
    head = ply_header("binary_little_endian", len(verts), len(faces)).encode()
    return (head + b"".join(struct.pack("<3f", *v) for v in verts) +
            b"".join(struct.pack("<B3i", 3, *f) for f in faces))


def glb_parts(glb):
    """(json object, BIN chunk or b"" when it has none) of a GLB."""
    n = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + n])
    if len(glb) < 28 + n:
        return doc, b""
    bn = struct.unpack_from("<I", glb, 20 + n)[0]
    return doc, glb[28 + n:28 + n + bn]


def glb_pack(doc, binary, json_bytes=None):
    """A GLB of a JSON object (or given JSON bytes) and a BIN chunk."""
    j = json_bytes if json_bytes is not None else json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<I4s", len(j), b"JSON") + j + struct.pack("<I4s", len(binary), b"BIN\0")
    body += binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def hand_map_seed(fs, bvh, db, timeout):
    """The demo rig's right hand as a hand-map file (schemas/hand_map.schema.json), from the
    tools' own detection (`fingersynth hands --json`)."""
    r = run([fs, "hands", "--bvh", bvh, "--db", db, "--json"], timeout)
    if r.rc != 0:
        sys.exit(f"fingersynth hands on {bvh} failed: {first_line(r.stderr)}")
    hand = next(h["hand"] for h in json.loads(r.stdout)["hands"] if h["hand"]["side"] == "right")
    fingers = ("thumb", "index", "middle", "ring", "pinky")
    doc = {"side": "right", "wrist": hand["wrist"], "fingers": {f: hand[f] for f in fingers}}
    if hand.get("tips"):
        doc["tips"] = {f: t for f, t in zip(fingers, hand["tips"]) if t}
    return doc


def prepare_files_dir(work, demo, fs, db, timeout):
    """work/files: case inputs in takes/ beside links to the demo files they refer to."""
    root = os.path.join(work, "files")
    takes = os.path.join(root, "takes")
    os.makedirs(takes)
    os.symlink(os.path.join(demo, "meshes"), os.path.join(root, "meshes"))
    for name in ("000_grasp_cup.bvh", "000_grasp_cup_cup.bvh", "001_gesture.bvh",
                 "001_gesture.take.json", "003_grasp_ball_ball.bvh"):
        os.symlink(os.path.join(demo, "takes", name), os.path.join(takes, name))
    glb = os.path.join(work, "seed.glb")
    r = run([fs, "convert", os.path.join(takes, "001_gesture.bvh"), glb], timeout)
    if r.rc != 0:
        sys.exit(f"fingersynth convert (the glTF seed) failed: {first_line(r.stderr)}")
    with open(glb, "rb") as f:
        glb_bytes = f.read()
    return root, takes, glb_bytes, hand_map_seed(fs, os.path.join(takes, "001_gesture.bvh"), db,
                                                 timeout)


def read_text(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


# --- cases per format ---

def specials(kind):
    """The special nodes (SPECIALS) as cases of one kind."""
    return [FileCase(kind, s, s, ERROR) for s in SPECIALS]


def bvh_cases(s, rng):
    """s: the demo BVH's text."""
    E, A, J = ERROR, ACCEPT, JUDGE
    motion = s.index("MOTION")
    frames_end = s.index("\n", s.index("Frames:")) + 1
    values_at = s.index("\n", s.index("Frame Time:")) + 1
    head, rows = s[:values_at], s[values_at:].rstrip("\n").split("\n")

    def with_value(row, col, text):
        r = list(rows)
        tokens = r[row].split()
        tokens[col] = text
        r[row] = " ".join(tokens)
        return head + "\n".join(r) + "\n"

    def frames(line):
        return sub(s, s[s.index("Frames:"):frames_end], line + "\n")

    def chain(n):
        out = ["HIERARCHY", "ROOT j0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
        for i in range(1, n):
            out += [f"JOINT j{i}", "{", "OFFSET 0 0.01 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
        out += ["End Site", "{", "OFFSET 0 0.01 0", "}"] + ["}"] * n
        out += ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (3 * n))]
        return "\n".join(out) + "\n"

    last = s.rstrip("\n").rfind("\n") + 1
    flip1, w1, e1 = bit_flips(s.encode(), rng, 1, values_at)
    flip2, w2, e2 = bit_flips(s.encode(), rng, 1, 0)
    flip3, w3, e3 = bit_flips(s[:motion].encode(), rng, 1, 0)
    flip4, w4, e4 = bit_flips(s.encode(), rng, 8, 0)
    hip = "OFFSET 0 95 0"
    cases = [
        ("empty file", "", E), ("a single empty line", "\n", E),
        ("100 000 empty lines", "\n" * 100000, E),
        ("truncated inside the hierarchy", s[:motion // 2], E),
        ("truncated just before MOTION", s[:motion], E),
        ("truncated after the Frames: line", s[:frames_end], E),
        ("truncated at half the file (inside a value)", s[:len(s) // 2], E),
        ("truncated inside the last frame", s[:last + (len(s) - last) // 2], E),
        ("final newline removed", s[:-1], A),
        ("keyword flipped: HIERARCHY → HIERARCHZ", sub(s, "HIERARCHY", "HIERARCHZ"), E),
        ("keyword flipped: OFFSET → OFFSEU", sub(s, "\tOFFSET 0 1e+01 0", "\tOFFSEU 0 1e+01 0"), E),
        ("a digit changed inside a frame value", digit_flip(s, values_at + 1000), A),
        (f"1 bit flipped in the values ({w1})", flip1, e1),
        (f"1 bit flipped anywhere ({w2})", flip2, e2),
        (f"1 bit flipped in the hierarchy ({w3}), values kept", flip3 + s[motion:].encode(), e3),
        (f"8 bits flipped ({w4})", flip4, e4),
        ("NaN channel value (frame 10)", with_value(10, 7, "nan"), E),
        ("inf channel value (frame 10)", with_value(10, 7, "inf"), E),
        ("-inf root position (frame 0)", with_value(0, 0, "-inf"), E),
        ("1e999 channel value (overflows)", with_value(5, 9, "1e999"), E),
        ("1e300 rotation value (finite, huge)", with_value(5, 9, "1e300"), J),
        ("NaN OFFSET", sub(s, hip, "OFFSET nan 95 0"), E),
        ("1e300 OFFSET (finite, huge)", sub(s, hip, "OFFSET 1e300 95 0"), J),
        ("hexadecimal float value 0x1p-2", with_value(3, 4, "0x1p-2"), A),
        ("Frames: 999999999", frames("Frames: 999999999"), E),
        ("Frames: 9999999 (under the limit, 527 rows given)", frames("Frames: 9999999"), E),
        ("Frames: -5", frames("Frames: -5"), E), ("Frames: 0", frames("Frames: 0"), E),
        ("Frames: 99999999999999999999", frames("Frames: 99999999999999999999"), E),
        ("Frames: 2 with 527 rows", frames("Frames: 2"), E),
        ("Frame Time: 0", sub(s, "Frame Time: 0.008333333333333333", "Frame Time: 0"), E),
        ("Frame Time: -1", sub(s, "Frame Time: 0.008333333333333333", "Frame Time: -1"), E),
        ("Frame Time: nan", sub(s, "Frame Time: 0.008333333333333333", "Frame Time: nan"), E),
        ("Frame Time: 1e999", sub(s, "Frame Time: 0.008333333333333333", "Frame Time: 1e999"), E),
        ("CHANNELS 1000000 on the root", sub(s, "CHANNELS 6", "CHANNELS 1000000"), E),
        ("CHANNELS -3", sub(s, "CHANNELS 3 Zrotation", "CHANNELS -3 Zrotation"), E),
        ("unknown channel name Wrotation", sub(s, "Zrotation Xrotation Yrotation",
                                               "Wrotation Xrotation Yrotation"), E),
        ("a channel repeated (Xrotation twice)", sub(s, "Zrotation Xrotation Yrotation",
                                                     "Xrotation Xrotation Yrotation"), E),
        ("duplicate joint names", sub(s, "JOINT mixamorig:Spine1", "JOINT mixamorig:Spine"), E),
        ("MOTION keyword removed", sub(s, "MOTION\n", "\n"), E),
        ("HIERARCHY section missing", s[motion:], E),
        ("a closing brace removed", s[:motion].rstrip()[:-1] + "\n" + s[motion:], E),
        ("an extra closing brace", s[:motion] + "}\n" + s[motion:], E),
        ("End Site without OFFSET", re.sub(r"(End Site\s*\{)\s*OFFSET[^\n]*", r"\1", s, count=1), E),
        ("JOINT without a name", sub(s, "JOINT mixamorig:Spine\n", "JOINT\n"), E),
        ("NUL byte in a joint name", sub(s, "mixamorig:Neck", "mixamorig:\0Neck"), J),
        ("invalid UTF-8 in a joint name", sub(s.encode(), b"mixamorig:Neck", b"mixamorig:\xff\xfeNeck"), J),
        ("invalid UTF-8 in the values", with_value(7, 3, "\udcff").encode("utf-8", "surrogateescape"), E),
        ("UTF-16 encoded", s.encode("utf-16"), E),
        ("UTF-8 byte order mark", b"\xef\xbb\xbf" + s.encode(), A),
        ("CRLF line endings", s.replace("\n", "\r\n"), A),
        ("binary garbage (64 KiB)", rng.randbytes(65536), E),
        ("a 10 MB joint name (not a hand joint)", sub(s, "mixamorig:Neck", "N" * 10_000_000), J),
        ("9 000-deep joint chain (under the joint limit)", chain(9000), J),
        ("100 000-deep joint chain (over the joint limit)", chain(100000), E),
        ("1 MB of spaces between two values", with_value(2, 5, rows[2].split()[5] + " " * 1_000_000), A),
    ]
    out = [FileCase("bvh", n, c.encode() if isinstance(c, str) else c, e) for n, c, e in cases]
    return out + specials("bvh")


def obj_cases(s, rng):
    """s: a YCB mesh.obj's text."""
    E, A, J = ERROR, ACCEPT, JUDGE
    first_f = s.index("\nf ") + 1
    lines = s.split("\n")
    last_v = max(i for i, l in enumerate(lines) if l.startswith("v "))
    flips = [bit_flips(s.encode(), rng, 1) for _ in range(3)]
    cut_face = s.index("\n", first_f + (len(s) - first_f) // 2) + 1
    face_line = s[cut_face:s.index("\n", cut_face)]
    vline = "v -0.036053 -0.011439 0.029922"
    cases = [
        ("the seed itself (control)", s, A),
        ("empty file", "", E), ("a single empty line", "\n", E),
        ("truncated inside the vertices (no faces left)", s[:first_f // 2], E),
        ("truncated at a line boundary inside the faces", s[:cut_face], A),
        ("truncated inside a face line (2 indices left)",
         s[:cut_face] + " ".join(face_line.split()[:3]) + "\n", E),
        ("NaN vertex", sub(s, vline, "v nan -0.011439 0.029922"), E),
        ("inf vertex", sub(s, vline, "v inf -0.011439 0.029922"), E),
        ("1e999 vertex (overflows)", sub(s, vline, "v 1e999 -0.011439 0.029922"), E),
        ("1e300 vertex (finite, huge)", sub(s, vline, "v 1e300 -0.011439 0.029922"), J),
        ("face index 0", sub(s, "f 1/1/1 2/2/2 3/3/3", "f 0 2 3"), E),
        ("face index out of range", sub(s, "f 1/1/1 2/2/2 3/3/3", "f 1 2 999999999"), E),
        ("relative face index before the first vertex", sub(s, "f 1/1/1 2/2/2 3/3/3", "f -999999 2 3"), E),
        ("face index 99999999999999999999", sub(s, "f 1/1/1 2/2/2 3/3/3", "f 1 2 99999999999999999999"), E),
        ("vertex with 2 coordinates", sub(s, vline, "v -0.036053 -0.011439"), E),
        ("junk inside a vertex", sub(s, vline, "v -0.036053 abc 0.029922"), E),
        ("a digit changed inside a vertex", digit_flip(s, s.index("\nv ", 2000) + 3), A),
        *((f"1 bit flipped ({w})", b, e) for b, w, e in flips),
        ("invalid UTF-8 in a comment", b"# \xff\xfe\xfd\n" + s.encode(), A),
        ("binary garbage (64 KiB)", rng.randbytes(65536), E),
        ("comments only", "# nothing here\n" * 100, E),
        ("a 100 000-vertex polygon",
         s + "f " + " ".join(str(1 + i % (last_v + 1)) for i in range(100000)) + "\n", J),
        ("vt index out of range in a face", sub(s, "f 1/1/1 2/2/2 3/3/3", "f 1/999999/1 2/2/2 3/3/3"), J),
    ]
    out = [FileCase("obj", n, c.encode() if isinstance(c, str) else c, e) for n, c, e in cases]
    return out + specials("obj")


def mesh_format_cases(verts, faces):
    """OFF, STL and PLY files made from the YCB mesh's geometry."""
    E, A, J = ERROR, ACCEPT, JUDGE
    off = off_text(verts, faces)
    nv, nf = len(verts), len(faces)
    stl = stl_binary(verts, faces)
    stla = stl_ascii(verts, faces)
    plya = ply_ascii(verts, faces)
    plyb = ply_binary(verts, faces)
    nan_stl = bytearray(stl)
    struct.pack_into("<f", nan_stl, 84 + 12, float("nan"))
    head_end = plyb.index(b"end_header\n") + len(b"end_header\n")
    v3 = repr(verts[0][0])
    out = [FileCase("off", n, c.encode(), e) for n, c, e in [
        ("OFF from the YCB mesh (control)", off, A),
        ("counts 999999999 999999999 0", sub(off, f"{nv} {nf} 0", "999999999 999999999 0"), E),
        ("counts -1 -1 0", sub(off, f"{nv} {nf} 0", "-1 -1 0"), E),
        ("4 999 999 vertices declared (under the limit), file short",
         sub(off, f"{nv} {nf} 0", f"4999999 {nf} 0"), E),
        ("truncated at half", off[:len(off) // 2], E),
        ("a face with 1 000 000 vertices", sub(off, "\n3 ", "\n1000000 "), E),
        ("face index out of range", sub(off, "\n3 0 ", "\n3 99999999 "), E),
        ("no OFF header line", off[4:], J),
        ("NaN vertex", sub(off, v3, "nan"), E),
    ]]
    out += [FileCase("stl", n, c, e) for n, c, e in [
        ("binary STL from the YCB mesh (control)", stl, A),
        ("ASCII STL from the YCB mesh (control)", stla.encode(), A),
        ("binary STL whose header starts with 'solid'", stl_binary(verts, faces, b"solid but binary"), A),
        ("binary STL claiming 4 294 967 295 triangles",
         stl[:80] + struct.pack("<I", 0xFFFFFFFF) + stl[84:], E),
        ("binary STL truncated inside a triangle", stl[:84 + 50 * 100 + 17], E),
        ("binary STL with a NaN coordinate", bytes(nan_stl), E),
        ("ASCII STL without endsolid (truncated)", stla[:len(stla) // 2].encode(), E),
        ("ASCII STL vertex with 2 numbers",
         re.sub(r"vertex (\S+) (\S+) (\S+)", r"vertex \1 \2", stla, count=1).encode(), E),
        ("empty file", b"", E),
    ]]
    out += [FileCase("ply", n, c, e) for n, c, e in [
        ("ASCII PLY from the YCB mesh (control)", plya.encode(), A),
        ("binary PLY from the YCB mesh (control)", plyb, A),
        ("element vertex 999999999 (binary, file short)",
         sub(plyb, f"element vertex {nv}".encode(), b"element vertex 999999999"), E),
        ("element face -1", sub(plya, f"element face {nf}", "element face -1").encode(), E),
        ("binary face list count 255, truncated", plyb[:head_end + 12 * nv] + b"\xff" + b"\x01" * 40, E),
        ("no end_header", sub(plya, "end_header\n", "").encode(), E),
        ("format binary_middle_endian", sub(plyb, b"binary_little_endian", b"binary_middle_endian"), E),
        ("face index out of range (ASCII)", re.sub(r"\n3 \d+ ", "\n3 99999999 ", plya, count=1).encode(), E),
        ("NaN vertex (ASCII)", sub(plya, v3, "nan").encode(), E),
    ]]
    for kind, seed in (("off", off.encode()), ("stl", stl), ("ply", plyb)):
        out += [FileCase(kind, s, s, ERROR) for s in ("a directory", "a FIFO", "a symlink to /dev/zero")]
    return out


def gltf_cases(glb, rng):
    """glb: a GLB written by `fingersynth convert` from the demo BVH."""
    E, A, J = ERROR, ACCEPT, JUDGE
    doc, binary = glb_parts(glb)
    n = struct.unpack_from("<I", glb, 12)[0]

    def edit(fn):
        d = json.loads(json.dumps(doc))
        fn(d)
        return glb_pack(d, binary)

    def nodes_with_extras(d, key):
        return next(x for x in d["nodes"] if key in x.get("extras", {}))

    def add_child(d, child):
        node = nodes_with_extras(d, "fingersynth_motion")
        node.setdefault("children", []).append(d["nodes"].index(node) if child is None else child)

    nan_bin = bytearray(binary)
    struct.pack_into("<f", nan_bin, 2108 + 4, float("nan"))  # a rotation of bufferView 1
    flips = [bit_flips(binary, rng, 1) for _ in range(2)]
    root_node = nodes_with_extras(doc, "fingersynth_motion")
    cases = [
        ("the seed itself (control)", glb, A),
        ("truncated at half", glb[:len(glb) // 2], E),
        ("truncated inside the JSON chunk", glb[:20 + n // 2], E),
        ("bad magic", b"glTX" + glb[4:], E),
        ("header length larger than the file", glb[:8] + struct.pack("<I", len(glb) * 4) + glb[12:], E),
        ("JSON chunk length 0xFFFFFFF0", glb[:12] + struct.pack("<I", 0xFFFFFFF0) + glb[16:], E),
        ("accessor count 999999999", edit(lambda d: d["accessors"][1].update(count=999999999)), E),
        ("bufferView byteOffset 2^62", edit(lambda d: d["bufferViews"][1].update(byteOffset=1 << 62)), E),
        ("bufferView byteLength 2^40 (longer than its buffer)",
         edit(lambda d: d["bufferViews"][1].update(byteLength=1 << 40)), J),
        ("bufferView byteOffset 2^64 − 8000 (wraps: 8 KB before the buffer)",
         edit(lambda d: d["bufferViews"][1].update(byteOffset=(1 << 64) - 8000)), E),
        ("accessor byteOffset 2^64 − 16 (wraps)",
         edit(lambda d: d["accessors"][1].update(byteOffset=(1 << 64) - 16)), E),
        ("accessor count 2^60 + 1 (count × stride wraps)",
         edit(lambda d: d["accessors"][1].update(count=(1 << 60) + 1)), E),
        ("accessor componentType 5123 (unsigned short)",
         edit(lambda d: d["accessors"][1].update(componentType=5123)), E),
        ("a node that is its own child (cycle)", edit(lambda d: add_child(d, None)), E),
        ("a child index 99999", edit(lambda d: add_child(d, 99999)), E),
        ("frame_time extras 1e-7 s (43 M frames)",
         edit(lambda d: nodes_with_extras(d, "fingersynth_motion")["extras"]
                                                       .update(frame_time=1e-7)), E),
        ("frame_time extras 4.5e-7 s (9.7 M frames, under the frame limit)",
         edit(lambda d: nodes_with_extras(d, "fingersynth_motion")["extras"].update(frame_time=4.5e-7)), E),
        ("NaN rotation in the BIN chunk", glb_pack(doc, bytes(nan_bin)), E),
        *((f"1 bit flipped in the BIN chunk ({w})", glb_pack(doc, b), J) for b, w, _ in flips),
        ("invalid UTF-8 in the JSON chunk", glb_pack(doc, binary, sub(json.dumps(doc).encode(),
                                                                      root_node["name"].encode(), b"\xff\xfe")), E),
        ("100 000-deep nesting in the JSON's extras",
         glb_pack(doc, binary, sub(json.dumps(doc).encode(), b'"asset": {', b'"asset": {"extras": ' +
                                   deep(100000).encode() + b', ')), J),
    ]
    out = [FileCase("glb", nm, c, e) for nm, c, e in cases]
    def escape_motion(d):
        node = nodes_with_extras(d, "fingersynth_motion")
        node["name"] = node["extras"]["fingersynth_motion"] = "../escaped"

    out.append(FileCase("glbdir", "motion named '../escaped' (convert IN.glb OUT_DIR/)",
                        edit(escape_motion), JUDGE))
    text = dict(doc)
    out += [FileCase("gltf", nm, json.dumps(dict(text, buffers=[dict(doc["buffers"][0], uri=uri)])).encode(), e)
            for nm, uri, e in [
                ("buffer URI → a symlink to /dev/zero", "zero.bin", E),
                ("buffer URI ../../../../../../etc/passwd", "../../../../../../etc/passwd", E),
                ("buffer data URI with invalid base64", "data:application/octet-stream;base64,@@@@", E),
                ("buffer URI of a missing file", "no_such_buffer.bin", E)]]
    return out + specials("glb")


def take_cases(s, rng):
    """s: a demo take's JSON text (000_grasp_cup)."""
    E, A, J = ERROR, ACCEPT, JUDGE
    t = json.loads(s)

    def edit(fn):
        d = json.loads(s)
        fn(d)
        return json.dumps(d, indent=2)

    def pose(i):
        return lambda d: d["colliders"][i]["pose"]

    flips = [bit_flips(s.encode(), rng, 1) for _ in range(3)]
    cases = [
        ("empty file", "", E), ("a single empty line", "\n", E),
        ("truncated at 25%", s[:len(s) // 4], E), ("truncated at 50%", s[:len(s) // 2], E),
        ("truncated at 90%", s[:len(s) * 9 // 10], E),
        ("key flipped: colliders → colliderz", sub(s, '"colliders"', '"colliderz"'), E),
        ("a digit changed in a translation", sub(s, "0.58", "0.59"), A),
        *((f"1 bit flipped ({w})", b, e) for b, w, e in flips),
        ("motions is an object", edit(lambda d: d.update(motions={"body": "000_grasp_cup.bvh"})), E),
        ("motions is empty", edit(lambda d: d.update(motions=[])), E),
        ("unit_scale is a string", edit(lambda d: d.update(unit_scale="0.01")), E),
        ("unit_scale -1", edit(lambda d: d.update(unit_scale=-1)), E),
        ("unit_scale 0", edit(lambda d: d.update(unit_scale=0)), E),
        ("unit_scale 1e999 (overflows)", sub(s, '"unit_scale": 0.01', '"unit_scale": 1e999'), E),
        ("unit_scale NaN (not JSON)", sub(s, '"unit_scale": 0.01', '"unit_scale": NaN'), E),
        ("unit_scale 1e300", edit(lambda d: d.update(unit_scale=1e300)), J),
        ("hands is a string", edit(lambda d: d.update(hands="left")), E),
        ("hand side 'middle'", edit(lambda d: d["hands"][0].update(side="middle")), E),
        ("hand names a missing motion", edit(lambda d: d["hands"][0].update(motion="nope")), E),
        ("two hands of the same side", edit(lambda d: d["hands"][1].update(side="left")), E),
        ("translation is a string", edit(lambda d: pose(0)(d).update(translation="0 0 0.58")), E),
        ("rotation_wxyz all zero", edit(lambda d: pose(0)(d).update(rotation_wxyz=[0, 0, 0, 0])), E),
        ("rotation_wxyz of norm 2 (normalized by the loader)",
         edit(lambda d: pose(0)(d).update(rotation_wxyz=[2, 0, 0, 0])), A),
        ("rotation_wxyz with 3 numbers", edit(lambda d: pose(0)(d).update(rotation_wxyz=[1, 0, 0])), E),
        ("collider joint missing", edit(lambda d: pose(1)(d).update(joint="NoSuchJoint")), E),
        ("collider track file missing", edit(lambda d: pose(4)(d).update(file="missing_track.bvh")), E),
        ("collider track of another frame count",
         edit(lambda d: pose(4)(d).update(file="003_grasp_ball_ball.bvh")), E),
        ("collider mesh file missing",
         edit(lambda d: d["colliders"][0].update(mesh="../meshes/missing.obj")), E),
        ("two colliders with one name", edit(lambda d: d["colliders"][1].update(name="table")), E),
        ("motion file missing", edit(lambda d: d["motions"][0].update(file="missing_motion.bvh")), E),
        ("motion file is a directory", edit(lambda d: d["motions"][0].update(file=".")), E),
        ("pose type 'teleport'", edit(lambda d: pose(0)(d).update(type="teleport")), E),
        ("unknown key", edit(lambda d: d.update(colour="red")), E),
        ("duplicate key (unit_scale 100, then 0.01)", sub(s, "{", '{\n  "unit_scale": 100,'), E),
        ("100 000-deep nesting (the whole file)", deep(100000), E),
        ("100 000-deep nesting in annotations",
         edit(lambda d: d.update(annotations="DEEP")).replace('"DEEP"', deep(100000)), J),
        ("100 000-deep nesting as an inline hand_map",
         edit(lambda d: d["hands"][0].update(hand_map="DEEP")).replace('"DEEP"', deep_object(100000)), E),
        ("invalid UTF-8 in the description", sub(s.encode(), b"procedural", b"proc\xff\xfedural"), E),
        ("UTF-8 byte order mark", b"\xef\xbb\xbf" + s.encode(), A),
        ("UTF-16 encoded", s.encode("utf-16"), E),
        ("binary garbage (64 KiB)", rng.randbytes(65536), E),
        ("a 5 MB take name", edit(lambda d: d.update(name="n" * 5_000_000)), J),
        ("a newline in the take name", edit(lambda d: d.update(name="cup\nstatus=OK")), J),
    ]
    out = [FileCase("take", n, c.encode() if isinstance(c, str) else c, e) for n, c, e in cases]
    named = {"collider track file missing": "missing_track.bvh",
             "collider mesh file missing": "missing.obj", "motion file missing": "missing_motion.bvh"}
    for c in out:
        c.named = named.get(c.name, "")
    out += [FileCase("synth", "take name '../escaped' (synthesize --out DIR)",
                     edit(lambda d: d.update(name="../escaped")).encode(), JUDGE),
            FileCase("synth", "motion id '../escaped_motion' (synthesize --out DIR)",
                     edit(lambda d: (d["motions"][0].update(id="../escaped_motion"),
                                     [h.update(motion="../escaped_motion") for h in d["hands"]],
                                     [c["pose"].update(motion="../escaped_motion") for c in d["colliders"]
                                      if c["pose"]["type"] == "joint"])).encode(), JUDGE)]
    return out + specials("take")


def hand_map_cases(m, rng):
    """m: the demo rig's right hand map (dict)."""
    E, A = ERROR, ACCEPT
    s = json.dumps(m, indent=2)
    f = m["fingers"]

    def edit(fn):
        d = json.loads(s)
        fn(d)
        return json.dumps(d, indent=2)

    def finger(name, value):
        return edit(lambda d: d["fingers"].update({name: value}))

    cases = [
        ("the seed itself (control)", s, A),
        ("empty file", "", E), ("truncated at 50%", s[:len(s) // 2], E),
        ("wrist names a missing joint", edit(lambda d: d.update(wrist="NoSuchWrist")), E),
        ("wrist is an empty string", edit(lambda d: d.update(wrist="")), E),
        ("wrist is a finger joint", edit(lambda d: d.update(wrist=f["index"][0])), E),
        ("broken chain (a middle joint inside index)",
         finger("index", [f["index"][0], f["middle"][1], f["index"][2]]), E),
        ("a one-joint chain", finger("thumb", f["thumb"][:1]), E),
        ("a six-joint chain", finger("thumb", f["thumb"] + ["x1", "x2", "x3"]), E),
        ("one chain in two fingers", finger("ring", f["middle"]), E),
        ("side left in a right hand", edit(lambda d: d.update(side="left")), E),
        ("side 'middle'", edit(lambda d: d.update(side="middle")), E),
        ("pinky missing", edit(lambda d: d["fingers"].pop("pinky")), E),
        ("thumb is a string", finger("thumb", f["thumb"][0]), E),
        ("unknown key", edit(lambda d: d.update(palm=["x"])), E),
        ("a tip names a missing joint",
         edit(lambda d: d.setdefault("tips", {}).update(index="NoSuchTip")), E),
        ("mirrored is a string", edit(lambda d: d.update(mirrored="yes")), E),
        ("a joint name's digit changed", sub(s, f["index"][1], f["index"][1][:-1] + "9"), E),
        ("100 000-deep nesting", deep(100000), E),
        ("duplicate key (a bad wrist, then the right one)", sub(s, "{", '{\n  "wrist": "NoSuchWrist",'), E),
        ("invalid UTF-8 in the wrist", sub(s.encode(), m["wrist"].encode(), b"\xff\xfe"), E),
        ("binary garbage (4 KiB)", rng.randbytes(4096), E),
    ]
    out = [FileCase("handmap", n, c.encode() if isinstance(c, str) else c, e) for n, c, e in cases]
    return out + specials("handmap")


def manifest_cases(s, rng):
    """s: the demo manifest cut to one take and its colliders' classes."""
    E, A, J = ERROR, ACCEPT, JUDGE

    def edit(fn):
        d = json.loads(s)
        fn(d)
        return json.dumps(d, indent=2)

    take0 = lambda d: d["takes"][0]  # noqa: E731
    build = lambda key, value: edit(lambda d: d.setdefault("build", {}).update({key: value}))  # noqa: E731
    flips = [bit_flips(s.encode(), rng, 1) for _ in range(2)]
    cases = [
        ("the seed itself (control)", s, A),
        ("empty file", "", E), ("a single empty line", "\n", E),
        ("truncated at 30%", s[:len(s) * 3 // 10], E), ("truncated at 70%", s[:len(s) * 7 // 10], E),
        *((f"1 bit flipped ({w})", b, e) for b, w, e in flips),
        ("takes is an object", edit(lambda d: d.update(takes={"file": "takes/001_gesture.take.json"})), E),
        ("takes is empty", edit(lambda d: d.update(takes=[])), E),
        ("a take file missing", edit(lambda d: take0(d).update(file="takes/missing.take.json")), E),
        ("a take entry is empty", edit(lambda d: d.update(takes=[{}])), E),
        ("a take with both file and take", edit(lambda d: take0(d).update(take={"motions": []})), E),
        ("split 'bogus'", edit(lambda d: take0(d).update(split="bogus")), E),
        ("the same take twice", edit(lambda d: d["takes"].append(dict(d["takes"][0]))), E),
        ("a class mesh missing", edit(lambda d: d["classes"]["table"].update(mesh="meshes/missing.obj")), E),
        ("a class unit_scale -1", edit(lambda d: d["classes"]["table"].update(unit_scale=-1)), E),
        ("a class mesh is a FIFO", edit(lambda d: d["classes"]["table"].update(mesh="takes/fifo.obj")), E),
        ("a class mesh is /dev/zero", edit(lambda d: d["classes"]["table"].update(mesh="/dev/zero")), E),
        ("classes is a list", edit(lambda d: d.update(classes=["table"])), E),
        ("a class name with a slash", edit(lambda d: d["classes"].update({"a/b": d["classes"]["table"]})), E),
        ("unknown key 'bulid'", edit(lambda d: d.update(bulid={})), E),
        ("unknown segmentation option", build("segmentation", {"bogus": 1}), E),
        ("variant_stride 0", build("variant_stride", 0), E),
        ("variant_stride 1e9", build("variant_stride", 1000000000), E),
        ("splits ['nope'] (no take selected)", build("splits", ["nope"]), E),
        ("distance grid of 2^28 points at 10 µm (allowed maximum)",
         build("distance_grid", {"cell_m": 1e-5, "max_points": 1 << 28}), J),
        ("100 000-deep nesting (the whole file)", deep(100000), E),
        ("100 000-deep nesting in generator",
         edit(lambda d: d.update(generator="DEEP")).replace('"DEEP"', deep_object(100000)), J),
        ("100 000-deep nesting as an inline take",
         edit(lambda d: d.update(takes=[{"take": "DEEP"}])).replace('"DEEP"', deep_object(100000)), E),
        ("an inline take with motions: 5", edit(lambda d: d.update(takes=[{"take": {"motions": 5}}])), E),
        ("duplicate key (name twice)", sub(s, "{", '{\n  "name": "first",'), E),
        ("invalid UTF-8 in the description", sub(s.encode(), b"procedural", b"proc\xff\xfedural"), E),
        ("binary garbage (64 KiB)", rng.randbytes(65536), E),
    ]
    named = {"a take file missing": "missing.take.json", "a class mesh missing": "missing.obj",
             "a class mesh is a FIFO": "fifo.obj", "a class mesh is /dev/zero": "/dev/zero"}
    out = [FileCase("manifest", n, c.encode() if isinstance(c, str) else c, e, named.get(n, ""))
           for n, c, e in cases]
    return out + specials("manifest")


# --- driving the cases ---

def mesh_wrapper(mesh_path):
    """A take (the demo gesture) with one static collider whose mesh is mesh_path."""
    return {"name": "mesh_probe", "unit_scale": 0.01,
            "motions": [{"id": "body", "file": "001_gesture.bvh"}],
            "colliders": [{"name": "probe", "class": "box", "mesh": mesh_path, "unit_scale": 1.0,
                           "pose": {"type": "static", "translation": [0, 0.8, 0.3]}}]}


def hand_map_wrapper(map_path):
    """The demo gesture take whose right hand uses the hand map at map_path."""
    return {"name": "map_probe", "unit_scale": 0.01,
            "motions": [{"id": "body", "file": "001_gesture.bvh"}],
            "hands": [{"side": "right", "motion": "body", "hand_map": map_path}]}


def file_command(case, path, out, tools, db):
    """The command that reads the case's file (through a wrapper take for meshes and hand maps)."""
    kind = case.kind
    if kind in ("bvh", "take", "glb", "gltf"):
        return [tools["fingersynth"], "convert", path, out]
    if kind == "glbdir":
        return [tools["fingersynth"], "convert", path, out + "/"]
    if kind == "synth":
        return [tools["fingersynth"], "synthesize", "--db", db, "--take", path, "--out", out]
    if kind == "manifest":
        return [tools["fingersynth-ingest"], "build", "--manifest", path, "--out", out,
                "--jobs", "1", "--quiet"]
    wrap = path + ".wrap.take.json"
    doc = mesh_wrapper(path) if kind in ("obj", "off", "stl", "ply") else hand_map_wrapper(path)
    write(wrap, json.dumps(doc).encode())
    return [tools["fingersynth"], "convert", wrap, out]


def output_state(case_dir, out, failed):
    """What a run left at its output: 'kept' (the previous file, nothing else), 'removed',
    'written', or DAMAGED / STRAY findings."""
    extra = sorted(set(os.listdir(case_dir)) - {os.path.basename(out)})
    if os.path.isdir(out):  # an output folder: its previous file must survive a failed run
        with open(os.path.join(out, "previous"), "rb") as f:
            same = f.read() == SENTINEL
        fresh = sorted(set(os.listdir(out)) - {"previous"})
        state = ("written" if not failed else "DAMAGED (previous file changed)" if not same else
                 "kept" if not fresh else "PARTIAL " + ", ".join(fresh))
    elif not os.path.exists(out):
        state = "removed" if failed else "NOT WRITTEN"
    else:
        with open(out, "rb") as f:
            same = f.read() == SENTINEL
        state = ("kept" if same else "DAMAGED (changed although the run failed)") if failed else "written"
    if extra:
        state = (state + "; " if state else "") + "STRAY " + ", ".join(extra)
    return state


def glb_problems(folder):
    """Non-finite float32 values in the GLB files a run wrote under folder (a glTF must hold
    finite numbers; the BIN chunk's 32-bit indices are small integers, finite as floats)."""
    bad = 0
    for root, _, files in os.walk(folder):
        for name in files:
            if name.endswith(".glb"):
                with open(os.path.join(root, name), "rb") as f:
                    data = f.read()
                try:
                    doc, binary = glb_parts(data)
                except (ValueError, struct.error):
                    return f"{name} is not a readable GLB"
                floats = struct.unpack(f"<{len(binary) // 4}f", binary[:len(binary) // 4 * 4])
                bad += sum(1 for x in floats if not math.isfinite(x))
                bad += json.dumps(doc).count("null")
    return f"the GLB holds {bad} non-finite numbers" if bad else ""


def classify_file_run(r, named, expect):
    """The outcome of a run that should read the file `named`."""
    if r.timed_out:
        return "hang"
    if r.sig is not None:
        return "crash"
    if r.rc == 0:
        return {ACCEPT: "accepted (right)", ERROR: "accepted (wrongly)"}.get(expect, "accepted (to judge)")
    return "clear error" if named in r.stderr else "error without the file named"


def files_family(args, tools, work, rng):
    """Family 1: every malformed file through the command that reads it."""
    demo = os.path.splitext(args.db)[0]
    root, takes, glb, hand_map = prepare_files_dir(work, demo, tools["fingersynth"], args.db, args.timeout)
    bvh_seed = read_text(os.path.join(demo, "takes", "001_gesture.bvh"))
    take_seed = read_text(os.path.join(demo, "takes", "000_grasp_cup.take.json"))
    obj_seed = read_text(os.path.join(args.data_dir, "ycb", "YcbGelatinBox", "mesh.obj"))
    manifest = json.loads(read_text(os.path.join(demo, "manifest.json")))
    manifest["takes"] = [t for t in manifest["takes"] if t["file"] == "takes/001_gesture.take.json"]
    manifest["classes"] = {k: v for k, v in manifest["classes"].items() if k in ("table", "head", "hand")}
    manifest_seed = json.dumps(manifest, indent=2)
    os.mkfifo(os.path.join(takes, "fifo.obj"))
    os.symlink("/dev/zero", os.path.join(takes, "zero.bin"))

    cases = (bvh_cases(bvh_seed, rng) + obj_cases(obj_seed, rng) +
             mesh_format_cases(*obj_geometry(obj_seed)) + gltf_cases(glb, rng) +
             take_cases(take_seed, rng) + hand_map_cases(hand_map, rng) +
             manifest_cases(manifest_seed, rng))
    seeds = {"bvh": bvh_seed.encode(), "obj": obj_seed.encode(), "glb": glb, "take": take_seed.encode(),
             "handmap": json.dumps(hand_map).encode(), "manifest": manifest_seed.encode()}
    results = []
    for i, case in enumerate(cases):
        folder = root if case.kind == "manifest" else takes
        path = os.path.join(folder, f"case{i:03d}{EXTENSIONS[case.kind]}")
        materialize(case, path, seeds.get(case.kind, b""))
        case_dir = os.path.join(work, "out", f"{i:03d}")
        os.makedirs(case_dir)
        if case.kind in ("synth", "glbdir"):
            out = os.path.join(case_dir, "res")
            os.mkdir(out)
            write(os.path.join(out, "previous"), SENTINEL)
        else:
            out = write(os.path.join(case_dir, {"glb": "out.bvh", "gltf": "out.bvh",
                                                "manifest": "out.h5"}.get(case.kind, "out.glb")),
                        SENTINEL)
        r = run(file_command(case, path, out, tools, args.db), args.timeout, cwd=work)
        named = case.named or os.path.basename(path)
        outcome = classify_file_run(r, named, case.expect)
        state = output_state(case_dir, out, failed=r.rc != 0)
        problems = glb_problems(case_dir) if r.rc == 0 else ""
        if problems:
            state += "; " + problems
        if r.rc == 0 and ("STRAY" in state or problems):
            outcome = "accepted (wrongly)"
        code = ("timeout" if r.timed_out else signal_name(r.sig) if r.sig is not None else
                f"exit {r.rc}")
        note = f"output {state}; {r.seconds:.2f} s, peak {r.peak_kib // 1024} MiB"
        if r.rc == 2:
            note += "; exit 2 means usage (docs/cli.md: a malformed file is 1)"
        results.append(Result(f"{case.kind}: {case.name}", outcome, code,
                               first_line(r.stderr if r.rc != 0 else r.stdout or r.stderr), note, r.seconds))
        progress(f"[files {i + 1}/{len(cases)}] {case.kind}: {case.name} → {outcome} ({code}, {r.seconds:.2f} s)")
        shutil.rmtree(case_dir)
        remove(path)
    usage = sum(1 for r in results if r.code == "exit 2")
    lost = sum(1 for r in results if re.search(r"DAMAGED|PARTIAL|STRAY", r.note) and not r.outcome.startswith("accepted"))
    return results, {"refusals with exit 2 (usage) instead of 1": usage,
                     "failed runs that left their output changed or a stray file": lost}


def remove(path):
    """Removes a case's input and what came with it."""
    for p in (path, path + ".loop", path + ".wrap.take.json"):
        if os.path.isdir(p) and not os.path.islink(p):
            os.rmdir(p)
        elif os.path.lexists(p):
            os.remove(p)


# ------------------------------------------------------------------------------------------------
# Family 2: corrupted database copies.

HDF5_SIGNATURES = (b"\x89HDF\r\n\x1a\n", b"OHDR", b"OCHK", b"BTHD", b"BTIN", b"BTLF", b"EAHD",
                   b"EAIB", b"EASB", b"EADB", b"FAHD", b"FADB", b"FRHP", b"FHDB", b"FHIB", b"FSHD",
                   b"FSSE", b"SMTB", b"SMLI", b"GCOL", b"TREE", b"HEAP", b"SNOD")


def metadata_offsets(path):
    """Offsets of HDF5 metadata block signatures in the file."""
    with open(path, "rb") as f:
        data = f.read()
    found = []
    for sig in HDF5_SIGNATURES:
        at = data.find(sig)
        while at >= 0:
            found.append(at)
            at = data.find(sig, at + 1)
    return sorted(found)


def corruption_plan(size, meta, rng):
    """100 seeded corruptions: (description, [(offset, bytes)] overwrites, truncate length)."""
    plan = []

    def spots(n, lo, hi, width=16):
        out = []
        for _ in range(n):
            at = rng.randrange(lo, hi)
            out.append((at, rng.randbytes(min(rng.randint(1, width), size - at))))
        return out

    for _ in range(25):
        w = spots(rng.randint(1, 8), 0, size)
        plan.append((f"{len(w)} random overwrites anywhere", w, None))
    for _ in range(10):
        w = spots(rng.randint(1, 4), 0, min(size, 65536))
        plan.append((f"{len(w)} random overwrites in the first 64 KiB", w, None))
    for _ in range(15):
        at = rng.choice(meta) + rng.randint(4, 48)
        n = rng.randint(1, 4)
        plan.append((f"{n} bytes overwritten in an HDF5 metadata block (at {at})",
                     [(at, rng.randbytes(n))], None))
    for _ in range(10):
        w = spots(rng.randint(1, 4), max(0, size - (1 << 20)), size)
        plan.append((f"{len(w)} random overwrites in the last 1 MiB", w, None))
    for length in [0, 8, 512, 4096] + [rng.randrange(4097, size) for _ in range(11)]:
        plan.append((f"truncated to {length} bytes", [], length))
    for _ in range(10):
        n = rng.choice([4096, 65536, 1 << 20])
        at = rng.randrange(0, size - n)
        plan.append((f"{n // 1024} KiB zeroed at {at}", [(at, bytes(n))], None))
    for _ in range(15):
        at = rng.randrange(size)
        bit = rng.randrange(8)
        plan.append((f"1 bit flipped (byte {at} bit {bit})", [(at, None, bit)], None))
    return plan


def apply_corruption(copy_fd, orig_fd, overwrites, length):
    """Corrupts the working copy in place; returns what restores it."""
    undo = []
    for w in overwrites:
        at = w[0]
        old = os.pread(orig_fd, len(w[1]) if w[1] is not None else 1, at)
        new = w[1] if w[1] is not None else bytes([old[0] ^ (1 << w[2])])
        os.pwrite(copy_fd, new, at)
        undo.append((at, old))
    if length is not None:
        os.ftruncate(copy_fd, length)
        undo.append(("tail", length))
    return undo


def restore(copy_fd, orig_fd, undo, size):
    """Undoes apply_corruption from the original file."""
    for at, old in undo:
        if at == "tail":
            pos = old
            while pos < size:
                chunk = os.pread(orig_fd, min(64 << 20, size - pos), pos)
                os.pwrite(copy_fd, chunk, pos)
                pos += len(chunk)
        else:
            os.pwrite(copy_fd, old, at)
    os.fsync(copy_fd)


def short_take(demo, folder):
    """000_grasp_cup with only its cup (a tracked interaction): the DB family's take."""
    t = json.loads(read_text(os.path.join(demo, "takes", "000_grasp_cup.take.json")))
    base = os.path.join(demo, "takes")
    t.pop("annotations", None)
    t.pop("$schema", None)
    t["colliders"] = [c for c in t["colliders"] if c["class"] == "cup"]
    for m in t["motions"]:
        m["file"] = os.path.join(base, m["file"])
    for c in t["colliders"]:
        c["mesh"] = os.path.normpath(os.path.join(base, c["mesh"]))
        c["pose"]["file"] = os.path.join(base, c["pose"]["file"])
    return write(os.path.join(folder, "000_grasp_cup.take.json"), json.dumps(t).encode())


def synth_outputs(out):
    """The synthesis output's bytes that must not depend on the database file's name: the BVH
    and GLB files (report.json holds timings and the path)."""
    found = {}
    for name in sorted(os.listdir(out)):
        if name.endswith((".bvh", ".glb")):
            with open(os.path.join(out, name), "rb") as f:
                found[name] = f.read()
    return found


def names_dataset(stderr, copy):
    """Does the refusal name a place inside the file ("COPY: /hands/left/rotations: …")?"""
    return re.search(re.escape(copy) + r":\s*/\w", stderr) is not None


def server_on(server, fs, db, folder, timeout):
    """What fingersynth-server does with db: 'exit N' (refused), 'SERVING' (then SIGTERM: its exit
    status), a signal name or 'hang' (neither within the timeout)."""
    port_file = os.path.join(folder, "port")
    if os.path.exists(port_file):
        os.remove(port_file)
    with open(os.path.join(folder, "server.log"), "wb") as log:
        p = spawn([server, "--db", db, "--listen", "127.0.0.1:0", "--port-file", port_file,
                   "--grace-s", "1"], SERVER_MEMORY, stdout=log, stderr=log)
    t0 = time.monotonic()
    while p.poll() is None and time.monotonic() - t0 < timeout:
        port = read_text(port_file).strip() if os.path.exists(port_file) else ""
        if port and run([fs, "health", "--server", f"127.0.0.1:{port}"], 5).rc == 0:
            return f"SERVING, exit {stop_server(p, 10)} on SIGTERM"
        time.sleep(0.1)
    if p.poll() is None:
        stop_server(p, 5)
        return "hang"
    return f"exit {p.returncode}" if p.returncode >= 0 else signal_name(-p.returncode)


def db_family(args, tools, work, rng):
    """Family 2: the corrupted copies through `fingersynth synthesize` (every 10th also through the
    server), outputs compared with the original database's. One working copy, corrupted and
    restored in place, checked against the original at the end."""
    fs = tools["fingersynth"]
    folder = os.path.join(work, "db")
    os.makedirs(folder)
    take = short_take(os.path.splitext(args.db)[0], folder)
    copy = os.path.join(folder, "copy.h5")
    progress(f"[db] copying {args.db}")
    shutil.copyfile(args.db, copy)
    size = os.path.getsize(copy)

    def synth(db_path):
        out = os.path.join(folder, "out")
        shutil.rmtree(out, ignore_errors=True)
        r = run([fs, "synthesize", "--db", db_path, "--take", take, "--out", out], args.timeout)
        outputs = synth_outputs(out) if r.rc == 0 else {}
        shutil.rmtree(out, ignore_errors=True)
        return r, outputs

    r0, base = synth(args.db)
    r1, again = synth(copy)
    if r0.rc != 0 or r1.rc != 0 or not base:
        sys.exit(f"[db] the original database does not synthesize: {first_line(r0.stderr + r1.stderr)}")
    if again != base:
        sys.exit("[db] two runs on identical databases gave different outputs: cannot compare")
    meta = metadata_offsets(copy)
    plan = corruption_plan(size, meta, rng)
    results = []
    with open(args.db, "rb") as orig, open(copy, "r+b") as cp:
        for i, (what, overwrites, length) in enumerate(plan):
            undo = apply_corruption(cp.fileno(), orig.fileno(), overwrites, length)
            os.fsync(cp.fileno())
            r, outputs = synth(copy)
            served = (server_on(tools["fingersynth-server"], fs, copy, folder, args.timeout)
                      if i % 10 == 0 else "")
            restore(cp.fileno(), orig.fileno(), undo, size)
            if r.timed_out:
                outcome = "hang"
            elif r.sig is not None:
                outcome = "crash"
            elif r.rc == 0:
                differ = sorted(n for n in set(base) | set(outputs) if base.get(n) != outputs.get(n))
                outcome = "loads but output differs" if differ else "identical output"
            elif os.path.basename(copy) not in r.stderr:
                outcome = "refused naming nothing"
            else:
                outcome = ("refused naming the dataset/field" if names_dataset(r.stderr, copy)
                           else "refused naming the file only")
            code = "timeout" if r.timed_out else signal_name(r.sig) if r.sig is not None else f"exit {r.rc}"
            note = f"{r.seconds:.2f} s" + (f"; differs: {', '.join(differ)}" if outcome == "loads but output differs" else "")
            if served:
                note += f"; fingersynth-server on it: {served}"
                if served == "hang" or not served.startswith(("exit", "SERVING")):
                    outcome = f"server {served}"
                elif served.startswith("SERVING") and r.rc != 0:
                    outcome = "the server serves what the tools refuse"
            results.append(Result(what, outcome, code, first_line(r.stderr.replace(copy, "COPY")), note, r.seconds))
            progress(f"[db {i + 1}/{len(plan)}] {what} → {outcome} ({code}, {r.seconds:.2f} s)")
    check = run(["cmp", "-s", args.db, copy], args.timeout)
    if check.rc != 0:
        sys.exit("[db] the working copy was not restored to the original: results are unreliable")
    return results, {"metadata_blocks": len(meta), "database_bytes": size}


# ------------------------------------------------------------------------------------------------
# Family 3: hostile RPCs.

FORGED = "FORGED-LOG-LINE status=OK"


def start_server(server, db, work, timeout):
    """fingersynth-server on db at an ephemeral loopback port: (process, port)."""
    port_file = os.path.join(work, "port")
    with open(os.path.join(work, "server.log"), "wb") as log:
        p = spawn([server, "--db", db, "--listen", "127.0.0.1:0", "--port-file", port_file,
                   "--grace-s", "5"], SERVER_MEMORY, stdout=log, stderr=log)
    t0 = time.monotonic()
    while not (os.path.exists(port_file) and read_text(port_file).strip()):
        if p.poll() is not None or time.monotonic() - t0 > timeout:
            stop_server(p, 1)
            sys.exit(f"[rpc] the server did not start: {read_text(os.path.join(work, 'server.log'))[-500:]}")
        time.sleep(0.05)
    return p, int(read_text(port_file).strip())


def stop_server(p, grace):
    """SIGTERM, then SIGKILL after grace seconds; the exit status (None if it had to be killed)."""
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
    try:
        return p.wait(grace)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        return None


def varint(n):
    """Protocol-buffer varint encoding of n ≥ 0."""
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def trim_motion(m, begin, end):
    """Keeps frames [begin, end) of a Motion message."""
    cols = sum(len(j.channels) for j in m.skeleton.joints)
    values = list(m.channels[begin * cols:end * cols])
    del m.channels[:]
    m.channels.extend(values)
    m.num_frames = end - begin


def rpc_requests(pb, client_mod, hands_mod, demo):
    """The baseline requests: a 120-frame cut of the demo's cup grasp (body, hands found by the
    client's presets, its colliders) and a 60-frame free wrist query."""
    take_path = os.path.join(demo, "takes", "000_grasp_cup.take.json")
    joints = client_mod.read_bvh(os.path.join(demo, "takes", "000_grasp_cup.bvh"), 0.01)[0]
    req, _ = client_mod.bvh_take_request(take_path, hands_mod.detect_hands(joints))
    for m in req.take.motions:
        trim_motion(m, 150, 270)
    for c in req.take.colliders:
        if c.pose.HasField("track"):
            trim_motion(c.pose.track.motion, 150, 270)
    query = pb.QueryNearestSegmentsRequest(side="right", kind="free", k=5)
    q = query.queries.add()
    for i in range(60):
        q.positions.extend([0.3, 1.0 + 0.002 * i, 0.1])
        q.rotations.extend([1, 0, 0, 0])
    find = pb.FindHandsRequest()
    find.skeleton.CopyFrom(req.take.motions[0].skeleton)
    return req, query, find


def rpc_cases(pb, base, query, find, rng):
    """(name, method, request builder or raw bytes, expect, the fields one of which the message
    should name (None: raw bytes, nothing to name), options)."""
    E, A, J, D = ERROR, ACCEPT, JUDGE, ASKED
    body = base.take.motions[0]
    names = [j.name for j in body.skeleton.joints]
    spine = names.index("mixamorig:Spine1")
    rhand = base.take.hands[1] if base.take.hands[1].side == "right" else base.take.hands[0]
    hand_i = [i for i, h in enumerate(base.take.hands) if h.side == rhand.side][0]
    table = [i for i, c in enumerate(base.take.colliders) if c.class_name == "table"][0]
    head = [i for i, c in enumerate(base.take.colliders) if c.class_name == "head"][0]
    cup = [i for i, c in enumerate(base.take.colliders) if c.pose.HasField("track")][0]

    def variant_of(message):
        """fn(copy) applied to a copy of `message`, built when the case runs."""
        def variant(fn):
            def build():
                r = type(message)()
                r.CopyFrom(message)
                fn(r)
                return r
            return build
        return variant

    syn = variant_of(base)

    def value(frame, col, v):
        def fn(r):
            m = r.take.motions[0]
            m.channels[frame * len(m.channels) // m.num_frames + col] = v
        return fn

    def motion(fn):
        return syn(lambda r: fn(r.take.motions[0]))

    def joint(i, fn):
        return motion(lambda m: fn(m.skeleton.joints[i]))

    def hand(fn):
        return syn(lambda r: fn(r.take.hands[hand_i]))

    def mesh_blob(n_vertices, n_faces):
        verts = struct.pack("<9d", 0, 0, 0, 0.01, 0, 0, 0, 0.01, 0)
        if n_vertices > 3:
            verts += bytes(24 * (n_vertices - 3))
        faces = bytes([0, 1, 2]) * n_faces
        return b"\x0a" + varint(len(verts)) + verts + b"\x12" + varint(len(faces)) + faces

    def mesh(fn):
        return syn(lambda r: fn(r.take.colliders[table].mesh))

    def with_mesh_blob(nv, nf):
        def fn(r):
            r.take.colliders[table].mesh.Clear()
            r.take.colliders[table].mesh.MergeFromString(mesh_blob(nv, nf))
        return syn(fn)

    def static(fn):
        return syn(lambda r: fn(r.take.colliders[table].pose.static_pose))

    def opt(**kw):
        return syn(lambda r: [setattr(r.options, k, v) for k, v in kw.items()])

    def set_list(field, values):
        def fn(h):
            del getattr(h, field)[:]
            getattr(h, field).extend(values)
        return fn

    qry = variant_of(query)
    fh = variant_of(find)

    def many_queries(n, frames=2):
        def fn(r):
            del r.queries[:]
            for _ in range(n):
                q = r.queries.add()
                q.positions.extend([0.3, 1.0, 0.1] * frames)
                q.rotations.extend([1, 0, 0, 0] * frames)
        return fn

    def chain_skeleton(n, flat=False):
        def fn(r):
            del r.skeleton.joints[:]
            for i in range(n):
                j = r.skeleton.joints.add(name=f"j{i}", parent=(0 if flat else i - 1) if i else -1,
                                          channels=["Zrotation", "Xrotation", "Yrotation"])
                j.offset.y = 0.01
        return fn

    def fingerless(r):
        """The demo skeleton without the joints below its wrists (a body clip to graft onto)."""
        joints = list(r.skeleton.joints)
        wrists = {i for i, j in enumerate(joints) if j.name.endswith(("LeftHand", "RightHand"))}
        keep, index = [], {}
        for i, j in enumerate(joints):
            p = j.parent
            if p in wrists or (p >= 0 and p not in index):
                continue
            index[i] = len(keep)
            k = pb.Joint()
            k.CopyFrom(j)
            k.parent = index[p] if p >= 0 else -1
            keep.append(k)
        del r.skeleton.joints[:]
        r.skeleton.joints.extend(keep)
        r.graft = True

    def quadruped(r):
        del r.skeleton.joints[:]
        r.skeleton.joints.add(name="body", parent=-1).offset.y = 0.5
        for paw in range(4):
            w = len(r.skeleton.joints)
            j = r.skeleton.joints.add(name=f"paw{paw}", parent=0)
            j.offset.x, j.offset.z = (0.3 if paw % 2 else -0.3), (0.4 if paw < 2 else -0.4)
            for toe in range(5):
                parent = w
                for k in range(3):
                    t = r.skeleton.joints.add(name=f"paw{paw}_toe{toe}_{k}", parent=parent,
                                              channels=["Zrotation", "Xrotation", "Yrotation"])
                    t.offset.x, t.offset.y = 0.01 * (toe - 2) if k == 0 else 0, -0.02
                    parent = len(r.skeleton.joints) - 1

    fresh_count = iter(range(1, 1 << 30))

    def fresh(r):
        """New mesh contents (not in the server's mesh cache): the call prepares its meshes."""
        k = next(fresh_count)
        for c in r.take.colliders:
            if c.HasField("mesh"):
                c.mesh.vertices[0] += 1e-7 * k

    def two_motions(r):
        m = r.take.motions.add()
        m.CopyFrom(r.take.motions[0])
        m.id = "second"
        trim_motion(m, 0, 60)

    def cycle(m):
        m.skeleton.joints[spine].parent = spine + 2

    big = "n" * 5_000_000
    inf, nan = float("inf"), float("nan")
    return [
        ("Synthesize: the baseline request (control)", "Synthesize", syn(lambda r: None), A, ()),
        ("Synthesize: NaN channel value", "Synthesize", syn(value(3, 10, nan)), E, ("channel", "frame")),
        ("Synthesize: +inf channel value", "Synthesize", syn(value(3, 10, inf)), E, ("channel", "frame")),
        ("Synthesize: -inf root position", "Synthesize", syn(value(0, 0, -inf)), E, ("channel", "frame")),
        ("Synthesize: 1e300 rotation value", "Synthesize", syn(value(3, 10, 1e300)), J, ("channel", "frame")),
        ("Synthesize: num_frames 1e9, 3 channels", "Synthesize",
         motion(lambda m: (m.skeleton.ClearField("joints"), m.skeleton.joints.add(name="root", parent=-1,
                           channels=["Xrotation", "Yrotation", "Zrotation"]), m.ClearField("channels"),
                           m.channels.extend([0.0] * 30), setattr(m, "num_frames", 1_000_000_000))),
         E, ("frames", "num_frames")),
        ("Synthesize: num_frames 0", "Synthesize",
         motion(lambda m: (m.ClearField("channels"), setattr(m, "num_frames", 0))), E, ("frames",)),
        ("Synthesize: num_frames -1", "Synthesize",
         motion(lambda m: setattr(m, "num_frames", -1)), E, ("frames",)),
        ("Synthesize: one channel value missing", "Synthesize",
         motion(lambda m: m.channels.pop()), E, ("channel",)),
        ("Synthesize: one channel value extra", "Synthesize",
         motion(lambda m: m.channels.append(0.0)), E, ("channel",)),
        ("Synthesize: empty take", "Synthesize", syn(lambda r: r.ClearField("take")), E, ("motion", "take")),
        ("Synthesize: a take without hands", "Synthesize",
         syn(lambda r: r.take.ClearField("hands")), J, ("hand",)),
        ("Synthesize: wrist names a missing joint", "Synthesize",
         hand(lambda h: setattr(h, "wrist", "NoSuchWrist")), E, ("wrist", "NoSuchWrist")),
        ("Synthesize: a finger joint missing", "Synthesize",
         hand(lambda h: h.index.__setitem__(1, "NoSuchJoint")), E, ("NoSuchJoint", "index")),
        ("Synthesize: hand names a missing motion", "Synthesize",
         hand(lambda h: setattr(h, "motion", "nope")), E, ("motion",)),
        ("Synthesize: hand side 'middle'", "Synthesize",
         hand(lambda h: setattr(h, "side", "middle")), E, ("side",)),
        ("Synthesize: two hands of one side", "Synthesize",
         syn(lambda r: [setattr(h, "side", "right") for h in r.take.hands]), E, ("side", "hand")),
        ("Synthesize: duplicate joint names", "Synthesize",
         joint(spine, lambda j: setattr(j, "name", names[spine - 1])), E, ("joint", "name", names[spine - 1])),
        ("Synthesize: parent cycle", "Synthesize", motion(cycle), E, ("parent",)),
        ("Synthesize: a joint its own parent", "Synthesize",
         joint(spine, lambda j: setattr(j, "parent", spine)), E, ("parent",)),
        ("Synthesize: parent index 999", "Synthesize",
         joint(spine, lambda j: setattr(j, "parent", 999)), E, ("parent",)),
        ("Synthesize: parent index -5", "Synthesize",
         joint(spine, lambda j: setattr(j, "parent", -5)), E, ("parent",)),
        ("Synthesize: unknown channel name", "Synthesize",
         joint(spine, lambda j: j.channels.__setitem__(0, "Wrotation")), E, ("channel", "Wrotation")),
        ("Synthesize: a channel repeated", "Synthesize",
         joint(spine, lambda j: j.channels.__setitem__(0, j.channels[1])), E, ("channel",)),
        ("Synthesize: NaN joint offset", "Synthesize",
         joint(spine, lambda j: setattr(j.offset, "y", nan)), E, ("offset",)),
        ("Synthesize: inf end site", "Synthesize",
         joint(names.index("mixamorig:Head"), lambda j: setattr(j.end_site, "y", inf)), E, ("end_site", "end site")),
        ("Synthesize: frame_time 0", "Synthesize",
         motion(lambda m: setattr(m, "frame_time_s", 0)), E, ("frame_time",)),
        ("Synthesize: frame_time NaN", "Synthesize",
         motion(lambda m: setattr(m, "frame_time_s", nan)), E, ("frame_time",)),
        ("Synthesize: frame_time -1", "Synthesize",
         motion(lambda m: setattr(m, "frame_time_s", -1)), E, ("frame_time",)),
        ("Synthesize: two motions of different frame counts", "Synthesize", syn(two_motions), E, ("frame",)),
        ("Synthesize: duplicate motion ids", "Synthesize",
         syn(lambda r: (two_motions(r), setattr(r.take.motions[1], "id", r.take.motions[0].id))), E, ("id", "motion")),
        ("Synthesize: a 5 M-triangle mesh (over the limit)", "Synthesize",
         with_mesh_blob(3, 5_000_000), E, ("face", "triangle", "mesh")),
        ("Synthesize: a 1 000 001-vertex mesh (over the limit)", "Synthesize",
         with_mesh_blob(1_000_001, 1), E, ("vert", "mesh")),
        ("Synthesize: a face index out of range", "Synthesize",
         mesh(lambda m: m.faces.__setitem__(4, 999999)), E, ("face", "index", "mesh")),
        ("Synthesize: a negative face index", "Synthesize",
         mesh(lambda m: m.faces.__setitem__(4, -1)), E, ("face", "index", "mesh")),
        ("Synthesize: faces not a multiple of 3", "Synthesize",
         mesh(lambda m: m.faces.pop()), E, ("face", "mesh")),
        ("Synthesize: vertices not a multiple of 3", "Synthesize",
         mesh(lambda m: m.vertices.pop()), E, ("vert", "mesh")),
        ("Synthesize: NaN vertex", "Synthesize",
         mesh(lambda m: m.vertices.__setitem__(0, nan)), E, ("vert", "mesh")),
        ("Synthesize: a mesh without faces", "Synthesize",
         mesh(lambda m: m.ClearField("faces")), E, ("face", "mesh")),
        ("Synthesize: a collider without geometry", "Synthesize",
         syn(lambda r: r.take.colliders[table].ClearField("mesh")), E, ("mesh", "geometry", "collider")),
        ("Synthesize: unknown collider class (query-time correction)", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[cup], "class_name", "spaceship")), A, ()),
        ("Synthesize: unknown catalog_class", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[table], "catalog_class", "spaceship")), E, ("catalog",)),
        ("Synthesize: static pose of 11 values", "Synthesize",
         static(lambda t: t.m.pop()), E, ("pose", "transform")),
        ("Synthesize: static pose scaled ×2 (not a rotation)", "Synthesize",
         static(lambda t: [t.m.__setitem__(k, t.m[k] * 2) for k in (0, 1, 2, 4, 5, 6, 8, 9, 10)]), E, ("pose", "rotation", "transform")),
        ("Synthesize: NaN static pose", "Synthesize",
         static(lambda t: t.m.__setitem__(3, nan)), E, ("pose", "transform")),
        ("Synthesize: joint pose names a missing joint", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[head].pose.joint, "joint", "NoSuchJoint")), E, ("joint", "NoSuchJoint")),
        ("Synthesize: joint pose names a missing motion", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[head].pose.joint, "motion", "nope")), E, ("motion",)),
        ("Synthesize: track of another frame count", "Synthesize",
         syn(lambda r: trim_motion(r.take.colliders[cup].pose.track.motion, 0, 60)), E, ("track", "frame")),
        ("Synthesize: a collider without pose", "Synthesize",
         syn(lambda r: r.take.colliders[table].ClearField("pose")), E, ("pose",)),
        ("Synthesize: two colliders with one name", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[head], "name", r.take.colliders[table].name)), E, ("name", "collider")),
        ("Synthesize: an empty collider name", "Synthesize",
         syn(lambda r: setattr(r.take.colliders[table], "name", "")), J, ("name", "collider")),
        ("Synthesize: method 'bogus'", "Synthesize", opt(method="bogus"), E, ("method",)),
        ("Synthesize: search_k 0", "Synthesize", opt(search_k=0), E, ("search_k",)),
        ("Synthesize: search_k -1", "Synthesize", opt(search_k=-1), E, ("search_k",)),
        ("Synthesize: search_k 10^6", "Synthesize", opt(search_k=1_000_000), E, ("search_k",)),
        ("Synthesize: keep_k above search_k", "Synthesize", opt(search_k=8, keep_k=64), E, ("keep_k",)),
        ("Synthesize: w_position NaN", "Synthesize", opt(w_position=nan), E, ("w_position",)),
        ("Synthesize: w_position -1", "Synthesize", opt(w_position=-1), E, ("w_position",)),
        ("Synthesize: final_solver 'bogus'", "Synthesize", opt(final_solver="bogus"), E, ("final_solver",)),
        ("Synthesize: contact_evidence 'bogus'", "Synthesize",
         opt(contact_evidence="bogus"), E, ("contact_evidence",)),
        ("Synthesize: retarget 'maybe'", "Synthesize", opt(retarget="maybe"), E, ("retarget",)),
        ("Synthesize: blend_s 1e300", "Synthesize", opt(blend_s=1e300), J, ("blend_s",)),
        ("Synthesize: a 5 MB take name", "Synthesize",
         syn(lambda r: setattr(r.take, "name", big)), J, ("name",)),
        ("Synthesize: a 5 MB joint name", "Synthesize",
         joint(spine, lambda j: setattr(j, "name", big)), J, ("name", "joint")),
        ("Synthesize: a newline in the take name", "Synthesize",
         syn(lambda r: setattr(r.take, "name", "cup\n" + FORGED)), J, ("name",)),
        ("Synthesize: a newline in a joint name", "Synthesize",
         syn(lambda r: (setattr(r.take.motions[0].skeleton.joints[spine], "name", "x\n" + FORGED),)), J, ("name", "joint")),
        ("Synthesize: invalid UTF-8 in the take name (raw bytes)", "Synthesize",
         syn(lambda r: setattr(r.take, "name", "UTF8PLACEHOLDER!")), E, None),
        ("Synthesize: 3 tips", "Synthesize", hand(set_list("tips", ["", "", ""])), E, ("tips",)),
        ("Synthesize: a tip names a missing joint", "Synthesize",
         hand(lambda h: (set_list("tips", ["NoSuchTip", "", "", "", ""])(h))), E, ("tip", "NoSuchTip")),
        ("Synthesize: a one-joint finger chain", "Synthesize",
         hand(lambda h: set_list("thumb", h.thumb[:1])(h)), E, ("thumb", "chain")),
        ("Synthesize: a finger chain in reverse", "Synthesize",
         hand(lambda h: set_list("index", list(h.index)[::-1])(h)), E, ("index", "chain", "parent")),
        ("Synthesize: one chain in two fingers", "Synthesize",
         hand(lambda h: set_list("ring", list(h.middle))(h)), E, ("ring", "middle", "twice")),
        ("Synthesize: the wrist listed as a finger joint", "Synthesize",
         hand(lambda h: h.index.__setitem__(0, h.wrist)), E, ("wrist", "index")),
        ("Synthesize: mirrored=true on an unmirrored rig", "Synthesize",
         hand(lambda h: setattr(h, "mirrored", True)), J, ("mirror",)),
        ("Synthesize: garbage bytes as the request", "Synthesize", rng.randbytes(4096), E, None),
        ("Synthesize: a request cut in half (raw bytes)", "Synthesize", "HALF", E, None),
        ("Synthesize: 1 ms deadline", "Synthesize", syn(lambda r: None), D, (), {"timeout": 0.001}),
        ("Synthesize: new meshes, cancelled after 100 ms", "Synthesize", syn(fresh), D, (), {"cancel": 0.1}),
        ("Synthesize: new meshes, 200 ms deadline", "Synthesize", syn(fresh), D, (), {"timeout": 0.2}),
        ("Synthesize: 12 calls on new meshes abandoned at 200 ms, then the baseline", "abandon",
         syn(fresh), A, ()),
        ("SynthesizeStream: NaN channel value", "SynthesizeStream",
         syn(value(3, 10, nan)), E, ("channel", "frame")),
        ("SynthesizeStream: cancelled after the first message", "SynthesizeStream",
         syn(lambda r: None), D, (), {"cancel": 0}),
        ("Synthesize: 24 concurrent calls, 2 s deadlines", "burst", syn(lambda r: None), J, ()),
        ("QueryNearestSegments: the baseline query (control)", "QueryNearestSegments",
         qry(lambda r: None), A, ()),
        ("QueryNearestSegments: k 0", "QueryNearestSegments", qry(lambda r: setattr(r, "k", 0)), E, ("k",)),
        ("QueryNearestSegments: k -1", "QueryNearestSegments", qry(lambda r: setattr(r, "k", -1)), E, ("k",)),
        ("QueryNearestSegments: k 10^6", "QueryNearestSegments",
         qry(lambda r: setattr(r, "k", 1_000_000)), E, ("k",)),
        ("QueryNearestSegments: 0 trajectories", "QueryNearestSegments",
         qry(lambda r: r.ClearField("queries")), E, ("quer",)),
        ("QueryNearestSegments: 10^5 trajectories", "QueryNearestSegments",
         qry(many_queries(100_000)), E, ("quer",)),
        ("QueryNearestSegments: 257 × k 1024 (over the match budget)", "QueryNearestSegments",
         qry(lambda r: (many_queries(257)(r), setattr(r, "k", 1024))), E, ("match",)),
        ("QueryNearestSegments: a trajectory of 0 frames", "QueryNearestSegments",
         qry(lambda r: (r.queries[0].ClearField("positions"), r.queries[0].ClearField("rotations"))), E, ("frame", "position", "quer")),
        ("QueryNearestSegments: 100 001 frames", "QueryNearestSegments",
         qry(many_queries(1, 100_001)), E, ("frame",)),
        ("QueryNearestSegments: positions and rotations disagree", "QueryNearestSegments",
         qry(lambda r: r.queries[0].positions.extend([0, 0, 0])), E, ("position", "rotation")),
        ("QueryNearestSegments: positions not a multiple of 3", "QueryNearestSegments",
         qry(lambda r: r.queries[0].positions.pop()), E, ("position",)),
        ("QueryNearestSegments: NaN position", "QueryNearestSegments",
         qry(lambda r: r.queries[0].positions.__setitem__(4, nan)), E, ("position",)),
        ("QueryNearestSegments: inf rotation", "QueryNearestSegments",
         qry(lambda r: r.queries[0].rotations.__setitem__(5, inf)), E, ("rotation",)),
        ("QueryNearestSegments: zero-norm quaternion", "QueryNearestSegments",
         qry(lambda r: [r.queries[0].rotations.__setitem__(k, 0) for k in range(8, 12)]), E, ("rotation", "quaternion")),
        ("QueryNearestSegments: quaternion of norm 2", "QueryNearestSegments",
         qry(lambda r: r.queries[0].rotations.__setitem__(8, 2)), J, ("rotation", "quaternion")),
        ("QueryNearestSegments: side 'middle'", "QueryNearestSegments",
         qry(lambda r: setattr(r, "side", "middle")), E, ("side",)),
        ("QueryNearestSegments: side empty", "QueryNearestSegments",
         qry(lambda r: setattr(r, "side", "")), E, ("side",)),
        ("QueryNearestSegments: kind 'spaceship'", "QueryNearestSegments",
         qry(lambda r: setattr(r, "kind", "spaceship")), J, ("kind",)),
        ("QueryNearestSegments: kind empty", "QueryNearestSegments",
         qry(lambda r: setattr(r, "kind", "")), E, ("kind",)),
        ("QueryNearestSegments: a 5 MB kind", "QueryNearestSegments",
         qry(lambda r: setattr(r, "kind", big)), J, ("kind",)),
        ("QueryNearestSegments: 4096 × 30 frames, k 64, 1 ms deadline", "QueryNearestSegments",
         qry(lambda r: (many_queries(4096, 30)(r), setattr(r, "k", 64))), D, (), {"timeout": 0.001}),
        ("QueryNearestSegments: garbage bytes", "QueryNearestSegments", rng.randbytes(4096), E, None),
        ("FindHands: the demo skeleton (control)", "FindHands", fh(lambda r: None), A, ()),
        ("FindHands: empty skeleton", "FindHands",
         fh(lambda r: r.ClearField("skeleton")), J, ("skeleton", "joint")),
        ("FindHands: parent cycle", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine], "parent", spine + 2)), E, ("parent",)),
        ("FindHands: parent index 999", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine], "parent", 999)), E, ("parent",)),
        ("FindHands: duplicate joint names", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine], "name", names[spine - 1])), E, ("joint", "name", names[spine - 1])),
        ("FindHands: a 100 000-joint chain", "FindHands", fh(chain_skeleton(100_000)), J, ("joint",)),
        ("FindHands: 100 000 joints under one parent", "FindHands",
         fh(chain_skeleton(100_000, flat=True)), J, ("joint",)),
        ("FindHands: a 5 MB joint name", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine], "name", big)), J, ("name", "joint")),
        ("FindHands: a newline in a joint name", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine], "name", "x\n" + FORGED)), J, ("name",)),
        ("FindHands: NaN offset", "FindHands",
         fh(lambda r: setattr(r.skeleton.joints[spine].offset, "y", nan)), E, ("offset",)),
        ("FindHands: unknown channel names", "FindHands",
         fh(lambda r: r.skeleton.joints[spine].channels.__setitem__(0, "Wrotation")), E, ("channel",)),
        ("FindHands: hand_side 'middle'", "FindHands",
         fh(lambda r: setattr(r, "hand_side", "middle")), E, ("hand_side", "side")),
        ("FindHands: graft onto the finger-less demo body (control)", "FindHands", fh(fingerless), A, ()),
        ("FindHands: graft with hand_length_m NaN", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r, "hand_length_m", nan))), E, ("hand_length",)),
        ("FindHands: graft with hand_length_m -1", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r, "hand_length_m", -1))), E, ("hand_length",)),
        ("FindHands: graft with hand_length_m 1e300", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r, "hand_length_m", 1e300))), E, ("hand_length",)),
        ("FindHands: graft with hand_length_m 1e-300", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r, "hand_length_m", 1e-300))), E, ("hand_length",)),
        ("FindHands: graft with a NaN palm normal", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r.left_palm_normal, "x", nan))), E, ("palm",)),
        ("FindHands: graft with a zero palm normal", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r.left_palm_normal, "x", 0))), J, ("palm",)),
        ("FindHands: graft with a 1e300 palm normal", "FindHands",
         fh(lambda r: (fingerless(r), setattr(r.left_palm_normal, "x", 1e300))), J, ("palm",)),
        ("FindHands: graft onto a 3-joint spine without wrists", "FindHands",
         fh(lambda r: (chain_skeleton(3)(r), setattr(r, "graft", True))), J, ("wrist", "hand")),
        ("FindHands: four five-toed paws (quadruped)", "FindHands", fh(quadruped), J, ("hand", "wrist")),
        ("FindHands: garbage bytes", "FindHands", rng.randbytes(4096), E, None),
        ("GetDatabaseInfo: the request (control)", "GetDatabaseInfo",
         lambda: pb.GetDatabaseInfoRequest(), A, ()),
        ("GetDatabaseInfo: garbage bytes", "GetDatabaseInfo", rng.randbytes(4096), J, None),
        ("an unknown method", "Nonexistent", b"", D, ()),
    ]


def classify_call(health, code, message, expect, fields):
    """The outcome of one call from its status, the health after it and what was expected."""
    if health != "SERVING":
        return "server unhealthy"
    if expect == ASKED:
        return "ended as asked" if code in ("DEADLINE_EXCEEDED", "CANCELLED", "UNIMPLEMENTED") else "not ended as asked"
    if code == "OK":
        return {ACCEPT: "accepted (right)", ERROR: "accepted (wrongly)"}.get(expect, "accepted (to judge)")
    if expect == ACCEPT:
        return "refused (wrongly)"
    if fields is None:  # bytes the server cannot parse: no field to name
        return "refused (unparsable request)"
    if code in ("INTERNAL", "UNKNOWN"):
        return "internal error"
    if code == "DEADLINE_EXCEEDED":
        return "no answer in time"
    named = any(f.lower() in message.lower() for f in fields)
    return "refused naming the field" if named else "refused without naming the field"


def rpc_family(args, tools, work, rng):
    """Family 3: hostile calls to one server on the database, its health checked after each."""
    import grpc  # here: the other families need neither grpc nor the generated modules
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(tools["fingersynth"])),
                                    "clients", "python"))
    from fingersynth.v1 import fingersynth_pb2 as pb
    from fingersynth_client import client as client_mod, hands as hands_mod

    demo = os.path.splitext(args.db)[0]
    base, query, find = rpc_requests(pb, client_mod, hands_mod, demo)
    folder = os.path.join(work, "rpc")
    os.makedirs(folder)
    proc, port = start_server(tools["fingersynth-server"], args.db, folder, 60)
    try:
        return probe_server(args, grpc, pb, client_mod, proc, port, folder, base, query, find, rng)
    finally:
        if proc.poll() is None:  # the probes broke off: do not leave the server behind
            stop_server(proc, 15)


def probe_server(args, grpc, pb, client_mod, proc, port, folder, base, query, find, rng):
    """rpc_cases against the running server; its peak memory and SIGTERM exit at the end."""
    log_path = os.path.join(folder, "server.log")
    client = client_mod.Client(f"127.0.0.1:{port}")
    raw = {}

    def method(name, stream=False):
        key = (name, stream)
        if key not in raw:
            path = f"/fingersynth.v1.FingerSynthesis/{name}"
            raw[key] = (client.channel.unary_stream(path) if stream else client.channel.unary_unary(path))
        return raw[key]

    def health():
        try:
            return client.health(timeout=5)
        except grpc.RpcError as e:
            return f"UNREACHABLE ({e.code().name})"

    t0 = time.monotonic()
    while health() != "SERVING":
        if time.monotonic() - t0 > 60 or proc.poll() is not None:
            stop_server(proc, 1)
            sys.exit("[rpc] the server never became SERVING")
        time.sleep(0.2)

    def serialized(request):
        data = request() if callable(request) else request
        if data == "HALF":
            data = base.SerializeToString()[: base.ByteSize() // 2]
        elif not isinstance(data, bytes):
            data = data.SerializeToString()
        return data.replace(b"UTF8PLACEHOLDER!", b"\xff\xfe" + b"x" * 14)

    def call(meth, request, extra):
        """(status code name, message, what the answer holds) of one call."""
        timeout = extra.get("timeout", args.timeout)
        data = serialized(request)
        try:
            if meth == "SynthesizeStream":
                it = method(meth, stream=True)(data, timeout=timeout)
                for _ in it:
                    if "cancel" in extra:
                        it.cancel()
                return "OK", "", ""
            if "cancel" in extra:
                fut = method(meth).future(data, timeout=timeout)
                time.sleep(extra["cancel"])
                fut.cancel()
                return "OK", "", answer(meth, fut.result())
            return "OK", "", answer(meth, method(meth)(data, timeout=timeout))
        except grpc.RpcError as e:
            return e.code().name, e.details() or "", ""
        except grpc.FutureCancelledError:
            return "CANCELLED", "cancelled by the client", ""

    def answer(meth, raw_response):
        """The numbers of an answer that must be finite and sane, summarized."""
        if meth == "Synthesize":
            r = pb.SynthesizeResponse.FromString(raw_response)
            values = [v for m in r.motions for v in m.channels] + [v for t in r.tracks for v in t.rotations]
        elif meth == "FindHands":
            r = pb.FindHandsResponse.FromString(raw_response)
            values = [c for j in r.skeleton.joints for c in (j.offset.x, j.offset.y, j.offset.z)]
            values += [v for h in r.hands for v in h.frame_rotation]
            big = max((abs(v) for v in values if math.isfinite(v)), default=0)
            if big > 100:
                return f"answer: joint offsets up to {big:.3g} m"
        elif meth == "QueryNearestSegments":
            r = pb.QueryNearestSegmentsResponse.FromString(raw_response)
            values = [m.distance for q in r.results for m in q.matches]
        else:
            return ""
        bad = sum(1 for v in values if not math.isfinite(v))
        return f"answer: {bad} non-finite numbers" if bad else ""

    def burst(request):
        data = serialized(request)
        futures = [method("Synthesize").future(data, timeout=2) for _ in range(24)]
        codes = {}
        for f in futures:
            try:
                f.result()
                c = "OK"
            except grpc.RpcError as e:
                c = e.code().name
            codes[c] = codes.get(c, 0) + 1
        bad = set(codes) - {"OK", "RESOURCE_EXHAUSTED", "DEADLINE_EXCEEDED"}
        return ("OK" if not bad else sorted(bad)[0]), ", ".join(f"{k} ×{v}" for k, v in sorted(codes.items())), ""

    def abandon(request):
        """12 calls given up at 200 ms, then the baseline with the full timeout: its status."""
        futures = [method("Synthesize").future(serialized(request), timeout=0.2) for _ in range(12)]
        codes = {}
        for f in futures:
            try:
                f.result()
                c = "OK"
            except grpc.RpcError as e:
                c = e.code().name
            codes[c] = codes.get(c, 0) + 1
        code, message, _ = call("Synthesize", base, {})
        return code, message or "abandoned: " + ", ".join(f"{k} ×{v}" for k, v in sorted(codes.items())), ""

    cases = rpc_cases(pb, base, query, find, rng)
    results = []
    for i, (name, meth, request, expect, fields, *extra) in enumerate(cases):
        extra = extra[0] if extra else {}
        log_before = os.path.getsize(log_path)
        t = time.monotonic()
        code, message, held = ({"burst": burst, "abandon": abandon}[meth](request)
                               if meth in ("burst", "abandon") else call(meth, request, extra))
        seconds = time.monotonic() - t
        state = health() if proc.poll() is None else f"exited ({proc.returncode})"
        outcome = classify_call(state, code, message, expect, fields)
        with open(log_path, "rb") as f:
            f.seek(log_before)
            lines = f.read().split(b"\n")
        note = f"health {state}; {seconds:.2f} s" + (f"; {held}" if held else "")
        if any(line.startswith(FORGED.encode()) for line in lines):
            note += "; FORGED LOG LINE"
        if max(map(len, lines)) > 1024:
            note += f"; a log line of {max(map(len, lines))} bytes"
        results.append(Result(name, outcome, code, first_line(message), note, seconds))
        progress(f"[rpc {i + 1}/{len(cases)}] {name} → {outcome} ({code}, {seconds:.2f} s)")
        if proc.poll() is not None:
            break
    hwm, rss = proc_status(proc.pid, "VmHWM"), proc_status(proc.pid, "VmRSS")
    client.close()
    t = time.monotonic()
    status = stop_server(proc, 15)
    extra = {"server_vmhwm_kib": hwm, "server_vmrss_kib_at_end": rss,
             "server_exit_on_sigterm": status, "server_stop_seconds": round(time.monotonic() - t, 2)}
    return results, extra


# ------------------------------------------------------------------------------------------------

def find_tools(bin_dir):
    """The three binaries under bin_dir (or its tools/, ingest/, service/)."""
    tools = {}
    for name in ("fingersynth", "fingersynth-ingest", "fingersynth-server"):
        for sub_dir in ("", "tools", "ingest", "service"):
            p = os.path.join(bin_dir, sub_dir, name)
            if os.path.isfile(p) and os.access(p, os.X_OK):
                tools[name] = p
                break
        else:
            sys.exit(f"{name} not found under {bin_dir}")
    return tools


def escape(s):
    return s.replace("|", "\\|").replace("\n", " ")


def report(family, results, extra):
    """(Markdown summary and table, JSON document) of a family."""
    counts = {}
    for r in results:
        counts[r.outcome] = counts.get(r.outcome, 0) + 1
    summary = f"**{family}**: {len(results)} cases — " + ", ".join(
        f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
    if extra:
        summary += "; " + ", ".join(f"{k} {v}" for k, v in extra.items())
    lines = [summary, "", "| # | case | what happened | exit / status | message (first line) | note |",
             "|---:|---|---|---|---|---|"]
    lines += [f"| {i + 1} | {escape(r.case)} | {r.outcome} | {r.code} | {escape(r.message)} | {escape(r.note)} |"
              for i, r in enumerate(results)]
    return "\n".join(lines) + "\n", {"summary": counts, **extra, "cases": [dataclasses.asdict(r) for r in results]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin-dir", default=os.path.join(REPO, "build"),
                    help="folder of the built binaries (or of tools/, ingest/, service/)")
    ap.add_argument("--db", default=os.path.join(REPO, "build", "test_out", "democap.h5"),
                    help="the demo database; its capture folder (DB without .h5) gives the seeds")
    ap.add_argument("--data-dir", default=os.path.join(REPO, "..", "shared", "data"))
    ap.add_argument("--only", choices=("files", "db", "rpc"))
    ap.add_argument("--timeout", type=float, default=30, help="seconds per run or call")
    ap.add_argument("--seed", type=int, default=18)
    ap.add_argument("--json-out", help="also write the results as JSON here (atomically)")
    args = ap.parse_args()
    args.db = os.path.abspath(args.db)
    args.data_dir = os.path.abspath(args.data_dir)
    tools = find_tools(args.bin_dir)
    versions = {name: first_line(run([path, "--version"], args.timeout).stdout) for name, path in tools.items()}
    families = [("files", files_family), ("db", db_family), ("rpc", rpc_family)]
    out = ["Binaries: " + "; ".join(versions.values()) + f". Seed {args.seed}, timeout {args.timeout:g} s.\n"]
    doc = {"seed": args.seed, "timeout_s": args.timeout, "versions": versions}
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="probe_reliability.") as work:
        for name, fn in families:
            if args.only and args.only != name:
                continue
            t = time.monotonic()
            results, extra = fn(args, tools, work, random.Random(f"{args.seed}/{name}"))
            extra = dict(extra, seconds=round(time.monotonic() - t, 1))
            text, doc[name] = report(name, results, extra)
            out.append(text)
    doc["seconds"] = round(time.monotonic() - t0, 1)
    print("\n".join(out))
    if args.json_out:
        tmp = f"{args.json_out}.tmp{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp, args.json_out)


if __name__ == "__main__":
    main()
