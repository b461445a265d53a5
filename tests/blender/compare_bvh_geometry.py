"""Compares two BVH clips of one skeleton by geometry: the world positions of every joint at every
frame, after the one similarity transform (rotation, uniform scale, translation) that best maps the
first clip's frame 0 onto the second's (Umeyama). Conversions between formats may change the axis
convention, the unit and the Euler order, never the motion: the largest residual over all frames and
joints, relative to the skeleton's size, must stay within --tolerance.

    compare_bvh_geometry.py A.bvh B.bvh [--tolerance 1e-4] [--frame-offset K]
Exit 0 within tolerance, 1 otherwise (the worst joint and frame named), 2 on unreadable input.
"""
import argparse
import math
import sys

import numpy as np


def read_bvh(path):
    with open(path, encoding="utf-8", errors="replace") as f:
        tokens = f.read().split()
    i = 0
    joints, stack = [], []

    def take():
        nonlocal i
        i += 1
        return tokens[i - 1]

    if take() != "HIERARCHY":
        raise ValueError(f"{path}: no HIERARCHY")
    while True:
        t = take()
        if t in ("ROOT", "JOINT"):
            name = take()
            joints.append({"name": name, "parent": stack[-1] if stack else -1, "channels": []})
            stack.append(len(joints) - 1)
        elif t == "End":
            take()  # Site
            depth = 0
            while True:
                u = take()
                depth += u == "{"
                if u == "}":
                    depth -= 1
                    if depth == 0:
                        break
        elif t == "OFFSET":
            joints[stack[-1]]["offset"] = np.array([float(take()) for _ in range(3)])
        elif t == "CHANNELS":
            joints[stack[-1]]["channels"] = [take() for _ in range(int(take()))]
        elif t == "}":
            stack.pop()
        elif t == "{":
            pass
        elif t == "MOTION":
            break
    take()  # Frames:
    n = int(take())
    take(), take()  # Frame Time:
    take()
    width = sum(len(j["channels"]) for j in joints)
    values = np.array([float(x) for x in tokens[i:i + n * width]]).reshape(n, width)
    return joints, values


def axis_rotation(axis, deg):
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "X":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "Y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def positions(joints, values):
    """frames × joints × 3 world positions (the standard BVH reading)."""
    n = values.shape[0]
    out = np.zeros((n, len(joints), 3))
    for f in range(n):
        col = 0
        world = []
        for j, joint in enumerate(joints):
            t = joint["offset"].copy()
            r = np.eye(3)
            for ch in joint["channels"]:
                v = values[f, col]
                col += 1
                if ch.endswith("position"):
                    t["XYZ".index(ch[0])] = v
                else:
                    r = r @ axis_rotation(ch[0], v)
            if joint["parent"] < 0:
                R, T = r, t
            else:
                PR, PT = world[joint["parent"]]
                R, T = PR @ r, PT + PR @ t
            world.append((R, T))
            out[f, j] = T
    return out


def similarity(a, b):
    """s, R, t minimising |s R a + t - b| (Umeyama 1991)."""
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / (A ** 2).sum(1).mean()
    return s, R, mb - s * R @ ma


def main():
    p = argparse.ArgumentParser()
    p.add_argument("a")
    p.add_argument("b")
    p.add_argument("--tolerance", type=float, default=1e-4)
    p.add_argument("--frame-offset", type=int, default=0, help="frame f of A is frame f + K of B")
    args = p.parse_args()
    try:
        ja, va = read_bvh(args.a)
        jb, vb = read_bvh(args.b)
    except (OSError, ValueError, IndexError) as e:
        print(f"compare_bvh_geometry: {e}", file=sys.stderr)
        return 2
    names_a, names_b = [j["name"] for j in ja], [j["name"] for j in jb]
    common = [n for n in names_a if n in names_b]
    if len(common) != len(names_a):
        missing = [n for n in names_a if n not in names_b]
        print(f"compare_bvh_geometry: {args.b} lacks joints {missing[:5]}", file=sys.stderr)
        return 1
    pa = positions(ja, va)
    pb = positions(jb, vb)[:, [names_b.index(n) for n in names_a]]
    k = args.frame_offset
    n = min(len(pa), len(pb) - k)
    if n < len(pa):
        print(f"compare_bvh_geometry: {args.b} has {len(pb)} frames, {args.a} {len(pa)}", file=sys.stderr)
        return 1
    s, R, t = similarity(pa[0], pb[k])
    mapped = s * np.einsum("ij,fkj->fki", R, pa) + t
    err = np.linalg.norm(mapped[:n] - pb[k:k + n], axis=2)
    size = np.linalg.norm(pb[k].max(0) - pb[k].min(0))
    f, j = np.unravel_index(np.argmax(err), err.shape)
    worst = err[f, j] / size
    print(f"{args.b}: scale {s:.6g}, worst residual {worst:.2e} of the skeleton's size "
          f"({names_a[j]} at frame {f}), mean {err.mean() / size:.2e}")
    if worst > args.tolerance:
        print(f"compare_bvh_geometry: FAIL, more than {args.tolerance}", file=sys.stderr)
        return 1
    return 0


sys.exit(main())
