#!/usr/bin/env python3
"""Pictures of demo-capture frames: a grasp, a head scratch and a clap, each from two views.

Draws the skeleton, every finger capsule (as a thick segment of its diameter) and the colliders, at the
middle of each take's first annotated contact phase, so that a person can see that the hands really hold
the mug, touch the head and meet. Uses `fingersynth frames` for the geometry (Debian's matplotlib).

  /usr/bin/python3 scripts/plot_demo_frames.py --session out/democap --out docs/images/democap_frames.png
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

COLOURS = {"table": "#c8b89a", "head": "#e0b4a0", "hand": "#d9a0a0"}


def pick(session, activity):
    for path in sorted(glob.glob(os.path.join(session, "takes", f"*_{activity}.take.json"))):
        with open(path) as f:
            take = json.load(f)
        contacts = take.get("annotations", {}).get("contacts", [])
        if contacts:
            c = contacts[len(contacts) // 2] if activity == "clap" else contacts[0]
            return path, c
    sys.exit(f"no {activity} take with contacts in {session}")


def export(binary, take_path, frame):
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "frames.json")
        subprocess.run([binary, "frames", take_path, "--frames", str(frame), "--out", out], check=True)
        with open(out) as f:
            return json.load(f)["frames"][0]


def draw(ax, frame, focus, elev, azim, title):
    # World is y-up; matplotlib's 3-D axes are z-up: plot (x, z, y).
    for c in frame["colliders"]:
        v = c["vertices"]
        tris = [[(v[i][0], v[i][2], v[i][1]) for i in f] for f in c["faces"]]
        colour = COLOURS.get(c["class"], "#7da7d9")
        ax.add_collection3d(Poly3DCollection(tris, facecolor=colour, edgecolor="none", alpha=0.35))
    joints = frame["joints"]
    for j in joints:
        if j["parent"] >= 0 and "Hand" not in j["name"].split(":")[-1][4:]:
            p, q = j["p"], joints[j["parent"]]["p"]
            ax.plot([p[0], q[0]], [p[2], q[2]], [p[1], q[1]], color="#333333", lw=1.2)
    for c in frame.get("capsules", []):
        a, b = c["a"], c["b"]
        # Line width in points for the capsule's diameter at this zoom (approximate).
        ax.plot([a[0], b[0]], [a[2], b[2]], [a[1], b[1]], color="#b03030" if c["hand"] == "right" else "#3050b0",
                lw=max(1.5, c["r"] * 2 / 0.25 * 72 * 0.9), solid_capstyle="round", alpha=0.85)
    half = 0.14
    ax.set_xlim(focus[0] - half, focus[0] + half)
    ax.set_ylim(focus[2] - half, focus[2] + half)
    ax.set_zlim(focus[1] - half, focus[1] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=elev, azim=azim)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", default="out/democap")
    ap.add_argument("--binary", default="build/tools/fingersynth")
    ap.add_argument("--out", default="docs/images/democap_frames.png")
    args = ap.parse_args()
    rows = [("grasp_mug", "grasping a mug"), ("scratch_head", "scratching the head"), ("clap", "clapping")]
    fig = plt.figure(figsize=(8, 12))
    for r, (activity, label) in enumerate(rows):
        path, contact = pick(args.session, activity)
        with open(path) as f:
            fps = 120.0
        frame_index = int(round(0.5 * (contact["begin_s"] + contact["end_s"]) * fps))
        frame = export(args.binary, path, frame_index)
        hand = "Left" if contact["hand"] == "left" else "Right"
        wrist = next(j["p"] for j in frame["joints"] if j["name"].endswith(hand + "Hand"))
        name = os.path.basename(path).replace(".take.json", "")
        for c, (elev, azim, view) in enumerate([(15, -90, "front"), (20, 0, "side")]):
            ax = fig.add_subplot(3, 2, 2 * r + c + 1, projection="3d")
            draw(ax, frame, wrist, elev, azim, f"{label} — {name}, frame {frame_index} ({view})")
    fig.suptitle("fingersynth demo capture: finger capsules (blue left, red right) and colliders", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
