#!/usr/bin/python3
"""Writes a synthetic but realistic fingersynth-view scene (clients/viewer/README.md).

A standing body reaches for a mug with its right hand, wraps the fingers around it (a power
grasp) and lifts it. Skeleton 0 ("synthesized") over-curls its fingers for a while, so some
finger capsules penetrate the mug in those frames; skeleton 1 ("captured") is the clean grasp.
Capsule depths are computed against the mug's cylinder, so the red highlight in the viewer
matches the geometry. Standard library only.

usage: make_sample_scene.py OUT.json [--frames N] [--one-skeleton] [--info]
  --info prints the frames with and without penetration (used by viewer_test.sh).
"""
import argparse
import base64
import json
import math
import struct
import sys

FPS = 60
UP = (0.0, 1.0, 0.0)

# Mug, in its mesh frame: y along the axis, origin at the bottom centre, metres.
MUG_R = 0.040
MUG_H = 0.100
MUG_WALL = 0.004
MUG_BASE = 0.008
HANDLE_ANGLE = math.radians(-5.0)  # around the axis, in the gap between thumb and finger tips

# ---------------------------------------------------------------- small vector helpers

def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def mul(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a):
    return math.sqrt(dot(a, a))


def unit(a):
    n = norm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


def lerp(a, b, t):
    return add(a, mul(sub(b, a), t))


def quat_axis_angle(axis, angle):
    ax = unit(axis)
    s = math.sin(angle / 2)
    return (ax[0] * s, ax[1] * s, ax[2] * s, math.cos(angle / 2))


def quat_mul(p, q):
    px, py, pz, pw = p
    qx, qy, qz, qw = q
    return (pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
            pw * qw - px * qx - py * qy - pz * qz)


def quat_rotate(q, v):
    qv = (q[0], q[1], q[2])
    t = mul(cross(qv, v), 2.0)
    return add(add(v, mul(t, q[3])), cross(qv, t))


def smoothstep(e0, e1, x):
    t = min(1.0, max(0.0, (x - e0) / (e1 - e0)))
    return t * t * (3 - 2 * t)


# ---------------------------------------------------------------- the mug mesh

def mug_mesh(segments=40):
    verts = []
    faces = []

    def ring(radius, y, angle0=0.0):
        start = len(verts)
        for i in range(segments):
            a = angle0 + 2 * math.pi * i / segments
            verts.append((radius * math.cos(a), y, radius * math.sin(a)))
        return start

    def tri(a, b, c, hint):
        n = cross(sub(verts[b], verts[a]), sub(verts[c], verts[a]))
        faces.append((a, b, c) if dot(n, hint(verts[a], verts[b], verts[c])) >= 0 else (a, c, b))

    def radial(sign):
        def h(a, b, c):
            m = mul(add(add(a, b), c), 1 / 3)
            return (sign * m[0], 0.0, sign * m[2])
        return h

    def axial(sign):
        return lambda a, b, c: (0.0, sign, 0.0)

    def band(r0, r1, hint):
        for i in range(segments):
            j = (i + 1) % segments
            tri(r0 + i, r0 + j, r1 + j, hint)
            tri(r0 + i, r1 + j, r1 + i, hint)

    def disc(r0, y, hint):
        c = len(verts)
        verts.append((0.0, y, 0.0))
        for i in range(segments):
            tri(c, r0 + i, r0 + (i + 1) % segments, hint)

    r_in = MUG_R - MUG_WALL
    outer_bottom = ring(MUG_R, 0.0)
    outer_top = ring(MUG_R, MUG_H)
    inner_top = ring(r_in, MUG_H)
    inner_bottom = ring(r_in, MUG_BASE)
    band(outer_bottom, outer_top, radial(1))
    band(outer_top, inner_top, axial(1))
    band(inner_top, inner_bottom, radial(-1))
    disc(inner_bottom, MUG_BASE, axial(1))
    disc(outer_bottom, 0.0, axial(-1))

    # Handle: a half torus on the outside, ends sunk into the wall.
    u = (math.cos(HANDLE_ANGLE), 0.0, math.sin(HANDLE_ANGLE))
    side = cross(u, UP)
    steps, around, tube = 16, 10, 0.0065
    rings = []
    for k in range(steps + 1):
        t = -math.pi / 2 + math.pi * k / steps
        c = add(mul(u, MUG_R - 0.003 + 0.026 * math.cos(t)), (0.0, 0.055 + 0.03 * math.sin(t), 0.0))
        tangent = unit(add(mul(u, -0.026 * math.sin(t)), (0.0, 0.03 * math.cos(t), 0.0)))
        n1 = unit(cross(tangent, side))
        start = len(verts)
        for m in range(around):
            a = 2 * math.pi * m / around
            verts.append(add(c, add(mul(n1, tube * math.cos(a)), mul(side, tube * math.sin(a)))))
        rings.append((start, c))
    for k in range(steps):
        (r0, c0), (r1, c1) = rings[k], rings[k + 1]
        mid = mul(add(c0, c1), 0.5)
        hint = lambda a, b, c, mid=mid: sub(mul(add(add(a, b), c), 1 / 3), mid)
        for m in range(around):
            n = (m + 1) % around
            tri(r0 + m, r0 + n, r1 + n, hint)
            tri(r0 + m, r1 + n, r1 + m, hint)
    return verts, faces


def mug_signed_distance(p):
    """Signed distance from p (mug frame) to the mug's solid cylinder (negative inside)."""
    dr = math.hypot(p[0], p[2]) - MUG_R
    dy = max(-p[1], p[1] - MUG_H)
    if dr < 0 and dy < 0:
        return max(dr, dy)
    return math.hypot(max(dr, 0.0), max(dy, 0.0))


def capsule_depth(a, b, radius):
    best = min(mug_signed_distance(lerp(a, b, k / 24)) for k in range(25))
    return max(0.0, radius - best)


# ---------------------------------------------------------------- the grasp, in the mug frame
# The palm lies against the mug's -x side; fingers point +z and wrap around the +z side
# (turning towards +x); the thumb wraps the other way around the -z side.

WRIST = (-(MUG_R + 0.022), 0.050, -0.075)
# name, MCP (or thumb CMC) position, open heading in the xz plane, turn sign, lengths, radii
FINGERS = [
# (joint 1 is the knuckle, joint 2 the middle joint, joint 3 the finger tip)
    ("Thumb", (-(MUG_R + 0.017), 0.080, -0.050), math.radians(-75), +1, (0.040, 0.036), (0.0110, 0.0105, 0.0092)),
    ("Index", (-(MUG_R + 0.011), 0.082, 0.012), math.radians(90), -1, (0.045, 0.046), (0.0100, 0.0095, 0.0085)),
    ("Middle", (-(MUG_R + 0.011), 0.062, 0.010), math.radians(90), -1, (0.050, 0.050), (0.0100, 0.0095, 0.0085)),
    ("Ring", (-(MUG_R + 0.011), 0.044, 0.006), math.radians(90), -1, (0.046, 0.046), (0.0095, 0.0090, 0.0080)),
    ("Pinky", (-(MUG_R + 0.011), 0.028, 0.000), math.radians(90), -1, (0.036, 0.037), (0.0085, 0.0080, 0.0072)),
]


def chain(base, heading, sign, lengths, angles):
    """Joint positions of a finger in the horizontal plane through its base."""
    pts = [base]
    h = heading
    p = base
    for l, a in zip(lengths, angles):
        h += sign * a
        p = (p[0] + l * math.cos(h), p[1], p[2] + l * math.sin(h))
        pts.append(p)
    return pts


def full_grasp_angles(finger, clearance=0.0002):
    """Turn angles at which each segment just touches the mug (a clean grasp, curl 1)."""
    _, base, heading, sign, lengths, radii = finger
    angles = []
    for i in range(len(lengths)):
        lo, hi = math.radians(-50), math.radians(110)

        def gap(a):
            pts = chain(base, heading, sign, lengths[: i + 1], angles + [a])
            return -capsule_depth(pts[-2], pts[-1], radii[i + 1] + clearance)

        if gap(lo) < 0 or gap(hi) >= 0:
            angles.append(math.radians(40) if gap(hi) >= 0 else lo)
            continue
        for _ in range(40):
            mid = (lo + hi) / 2
            if gap(mid) < 0:
                hi = mid
            else:
                lo = mid
        angles.append(lo)
    return angles


GRASP_ANGLES = [full_grasp_angles(f) for f in FINGERS]


def hand_points(curls):
    """Wrist then, per finger, its 3 joints (mug frame), for per-finger curl factors."""
    pts = [WRIST]
    for finger, angles, s in zip(FINGERS, GRASP_ANGLES, curls):
        _, base, heading, sign, lengths, _ = finger
        pts += chain(base, heading, sign, lengths, [a * s for a in angles])
    return pts


# ---------------------------------------------------------------- the body

BODY = [  # name, parent, rest position (world; the right arm's elbow and wrist are solved)
    ("Hips", None, (0.0, 0.95, 0.0)),
    ("Spine", "Hips", (0.0, 1.05, 0.0)),
    ("Spine1", "Spine", (0.0, 1.22, 0.0)),
    ("Neck", "Spine1", (0.0, 1.45, 0.0)),
    ("Head", "Neck", (0.0, 1.60, 0.03)),
    ("LeftShoulder", "Spine1", (0.05, 1.40, 0.0)),
    ("LeftArm", "LeftShoulder", (0.18, 1.40, 0.0)),
    ("LeftForeArm", "LeftArm", (0.22, 1.12, -0.01)),
    ("LeftHand", "LeftForeArm", (0.23, 0.87, 0.02)),
    ("RightShoulder", "Spine1", (-0.05, 1.40, 0.0)),
    ("RightArm", "RightShoulder", (-0.18, 1.40, 0.0)),
    ("RightForeArm", "RightArm", None),
    ("RightHand", "RightForeArm", None),
]
LEGS = [
    ("LeftUpLeg", "Hips", (0.09, 0.92, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.10, 0.50, 0.01)),
    ("LeftFoot", "LeftLeg", (0.10, 0.08, -0.01)),
    ("LeftToeBase", "LeftFoot", (0.10, 0.02, 0.12)),
    ("RightUpLeg", "Hips", (-0.09, 0.92, 0.0)),
    ("RightLeg", "RightUpLeg", (-0.10, 0.50, 0.01)),
    ("RightFoot", "RightLeg", (-0.10, 0.08, -0.01)),
    ("RightToeBase", "RightFoot", (-0.10, 0.02, 0.12)),
]
UPPER_ARM, FOREARM = 0.29, 0.27


def elbow(shoulder, wrist):
    d_vec = sub(wrist, shoulder)
    d = min(max(norm(d_vec), abs(UPPER_ARM - FOREARM) + 1e-4), UPPER_ARM + FOREARM - 1e-4)
    e = unit(d_vec)
    pole = (-0.5, -1.0, -0.4)
    p = unit(sub(pole, mul(e, dot(pole, e))))
    u = (UPPER_ARM ** 2 - FOREARM ** 2 + d * d) / (2 * d)
    h = math.sqrt(max(0.0, UPPER_ARM ** 2 - u * u))
    return add(add(shoulder, mul(e, u)), mul(p, h))


def skeleton_layout():
    names = [b[0] for b in BODY]
    for f in FINGERS:
        names += [f"RightHand{f[0]}{k}" for k in (1, 2, 3)]
    names += [b[0] for b in LEGS]
    parent_of = {b[0]: b[1] for b in BODY + LEGS}
    for f in FINGERS:
        parent_of[f"RightHand{f[0]}1"] = "RightHand"
        parent_of[f"RightHand{f[0]}2"] = f"RightHand{f[0]}1"
        parent_of[f"RightHand{f[0]}3"] = f"RightHand{f[0]}2"
    parents = [names.index(parent_of[n]) if parent_of[n] else -1 for n in names]
    return names, parents


# ---------------------------------------------------------------- the take

MUG_REST = (-0.165, 0.95, 0.34)  # world position of the mug frame's origin before the lift


def mug_pose(f):
    t = smoothstep(62, 108, f)
    pos = add(MUG_REST, (0.0, 0.12 * t, -0.04 * t))
    q = quat_axis_angle((1.0, 0.0, 0.0), math.radians(-9.0) * t)
    return pos, q


def hand_offset(f):
    """Rigid offset of the hand in the mug frame during the reach (identity once grasping)."""
    t = 1.0 - smoothstep(0, 44, f)
    return quat_axis_angle(UP, math.radians(-30.0) * t), (-0.05 * t, -0.035 * t, -0.15 * t)


def curls(f, synthesized):
    if not synthesized:
        s = 0.15 + 0.85 * smoothstep(36, 56, f)
        return [s] * len(FINGERS)
    out = []
    for k in range(len(FINGERS)):
        over = 0.07 + 0.025 * k  # the pinky over-curls most
        s = 0.12 + 0.88 * smoothstep(32, 54, f)
        s += over * smoothstep(46, 60, f) * (1 - smoothstep(70, 90, f))
        s += 0.012 * math.sin(0.21 * f + k)
        out.append(s)
    return out


def pose_frame(f, synthesized, names):
    mug_t, mug_q = mug_pose(f)
    off_q, off_t = hand_offset(f)
    local = hand_points(curls(f, synthesized))
    world_hand = []
    for p in local:
        p = add(add(WRIST, quat_rotate(off_q, sub(p, WRIST))), off_t)
        world_hand.append(add(mug_t, quat_rotate(mug_q, p)))
    sway = 0.012 * math.sin(2 * math.pi * f / 120)
    pos = {}
    for name, _, rest in BODY + LEGS:
        if rest is not None:
            arm = 1.0 if name.startswith(("Left", "Right")) and not name.endswith(("Leg", "Foot", "ToeBase")) else 0.0
            pos[name] = add(rest, (sway * (0.5 + 0.5 * arm), 0.0, 0.005 * math.sin(2 * math.pi * f / 90)))
    pos["RightHand"] = world_hand[0]
    k = 1
    for fg in FINGERS:
        for j in (1, 2, 3):
            pos[f"RightHand{fg[0]}{j}"] = world_hand[k]
            k += 1
    pos["RightForeArm"] = elbow(pos["RightArm"], pos["RightHand"])
    return [pos[n] for n in names], local


def capsule_list(names, skeleton):
    caps = []
    for fg, radii in ((f, f[5]) for f in FINGERS):
        n = fg[0]
        chain_joints = ["RightHand", f"RightHand{n}1", f"RightHand{n}2", f"RightHand{n}3"]
        labels = [f"RightHand{n}Meta", f"RightHand{n}1", f"RightHand{n}2"]
        for i in range(3):
            caps.append({"skeleton": skeleton, "joint_a": names.index(chain_joints[i]),
                         "joint_b": names.index(chain_joints[i + 1]), "radius": radii[i], "name": labels[i]})
    return caps


def b64f(values):
    return base64.b64encode(struct.pack(f"<{len(values)}f", *values)).decode("ascii")


def b64u(values):
    return base64.b64encode(struct.pack(f"<{len(values)}I", *values)).decode("ascii")


def build(num_frames=120, two=True):
    names, parents = skeleton_layout()
    hand_joints = [names.index("RightHand")] + [i for i, n in enumerate(names) if n.startswith("RightHand") and n[-1] in "123"]
    skeletons = []
    capsules = []
    kinds = [True, False] if two else [True]
    frames = {}
    for s, synthesized in enumerate(kinds):
        flat = []
        for f in range(num_frames):
            pts, _ = pose_frame(f, synthesized, names)
            frames[(s, f)] = pts
            for p in pts:
                flat += p
        skeletons.append({"name": "synthesized" if synthesized else "captured", "joint_names": names,
                          "parents": parents, "positions": b64f(flat), "hand_joints": hand_joints})
        capsules += capsule_list(names, s)

    # Depths against the mug's cylinder, in the mug frame.
    depth = []
    max_pen = []
    for f in range(num_frames):
        mug_t, mug_q = mug_pose(f)
        inv = (-mug_q[0], -mug_q[1], -mug_q[2], mug_q[3])
        worst = 0.0
        for c in capsules:
            a = frames[(c["skeleton"], f)][c["joint_a"]]
            b = frames[(c["skeleton"], f)][c["joint_b"]]
            a = quat_rotate(inv, sub(a, mug_t))
            b = quat_rotate(inv, sub(b, mug_t))
            d = capsule_depth(a, b, c["radius"])
            depth.append(d)
            if c["skeleton"] == 0:
                worst = max(worst, d)
        max_pen.append(worst * 1000.0)

    angle_err = []
    for f in range(num_frames):
        if f < 8 or not two:
            angle_err.append(float("nan"))
            continue
        cs, cg = curls(f, True), curls(f, False)
        errs = [abs(a * (s1 - s0)) for fa, s1, s0 in zip(GRASP_ANGLES, cs, cg) for a in fa]
        angle_err.append(math.degrees(sum(errs) / len(errs)))

    verts, faces = mug_mesh()
    poses = []
    for f in range(num_frames):
        t, q = mug_pose(f)
        poses += list(t) + list(q)
    scene = {
        "format": "fingersynth-view", "version": 1,
        "title": "cup1 — synthesized fingers (sample scene)",
        "fps": FPS, "num_frames": num_frames, "up": list(UP),
        "skeletons": skeletons,
        "capsules": capsules,
        "capsule_depth": b64f(depth),
        "colliders": [{"name": "mug", "class": "mug",
                       "vertices": b64f([x for v in verts for x in v]),
                       "faces": b64u([i for fc in faces for i in fc]),
                       "poses": b64f(poses)}],
        "curves": [{"name": "max penetration", "unit": "mm", "values": b64f(max_pen)}]
                  + ([{"name": "angle error", "unit": "deg", "values": b64f(angle_err)}] if two else []),
    }
    return scene, depth, len(capsules)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--one-skeleton", action="store_true", help="only the synthesized skeleton")
    ap.add_argument("--info", action="store_true", help="print which frames penetrate")
    args = ap.parse_args()
    scene, depth, C = build(args.frames, not args.one_skeleton)
    with open(args.out, "w", encoding="utf-8") as fh:
        json.dump(scene, fh, ensure_ascii=False, allow_nan=False)
    if args.info:
        caps = scene["capsules"]
        pen = [f for f in range(args.frames)
               if any(depth[f * C + c] > 0.0005 for c in range(C) if caps[c]["skeleton"] == 0)]
        clean = [f for f in range(args.frames) if f not in pen]
        gt_pen = [f for f in range(args.frames)
                  if any(depth[f * C + c] > 0.0005 for c in range(C) if caps[c]["skeleton"] == 1)]
        print(json.dumps({"penetrating_frames": pen, "clean_frames": clean, "captured_penetrating_frames": gt_pen}))


if __name__ == "__main__":
    sys.exit(main())
