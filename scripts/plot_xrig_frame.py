#!/usr/bin/env python3
"""Pictures of one cross-rig contact frame: the capture, the retrieved grasp, the output, the mean pose.

Synthesizes a ManipNet take from a database of another rig (the demo capture's) three ways with
`fingersynth synthesize --method M` (no_correction: the retrieved and averaged grasp, full: after step 7
and contact transfer, mean_pose: the database's mean pose), and draws the chosen frame of one hand next to
the capture with `fingersynth frames` (finger capsules and the object), from two views. It shows where the
cross-rig evaluation loses to the mean pose (docs/retargeting.md).

  /usr/bin/python3 scripts/plot_xrig_frame.py --db build/test_out/democap.h5 \
      --take examples/manipnet/mug1.take.json --side right --frame 2590 --out docs/images/xrig_contact.png
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_demo_frames import draw, export  # noqa: E402

METHODS = [("no_correction", "retrieved grasp (before step 7)"), ("full", "output (full)"),
           ("mean_pose", "the database's mean pose")]


def with_motions(take_path, folder, out_path):
    """The take with each motion file replaced by the synthesized one in `folder` (same id)."""
    with open(take_path) as f:
        take = json.load(f)
    base = os.path.dirname(os.path.abspath(take_path))
    for m in take["motions"]:
        m["file"] = os.path.join(folder, m["id"] + ".bvh")
    for c in take.get("colliders", []):  # relative paths were the take's (join keeps absolute ones)
        if "mesh" in c:
            c["mesh"] = os.path.normpath(os.path.join(base, c["mesh"]))
        pose = c.get("pose", {})
        if "file" in pose:
            pose["file"] = os.path.normpath(os.path.join(base, pose["file"]))
    take.pop("$schema", None)
    with open(out_path, "w") as f:
        json.dump(take, f)


def only_hand(frame, side):
    """The frame's geometry of one hand: its finger capsules and every collider (no skeleton lines)."""
    frame = dict(frame)
    frame["capsules"] = [c for c in frame.get("capsules", []) if c["hand"] == side]
    frame["joints"] = []
    return frame


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", default="build/test_out/democap.h5")
    ap.add_argument("--take", default="examples/manipnet/mug1.take.json")
    ap.add_argument("--side", default="right", choices=["left", "right"])
    ap.add_argument("--frame", type=int, default=2590)
    ap.add_argument("--binary", default="build/tools/fingersynth")
    ap.add_argument("--out", default="docs/images/xrig_contact.png")
    args = ap.parse_args()
    panels = [("capture", export(args.binary, args.take, args.frame))]
    with tempfile.TemporaryDirectory() as d:
        for method, label in METHODS:
            out = os.path.join(d, method)
            print(f"synthesize --method {method} …", flush=True)
            subprocess.run([args.binary, "synthesize", "--db", args.db, "--take", args.take, "--method", method,
                            "--out", out], check=True, stdout=subprocess.DEVNULL)
            take = os.path.join(d, method + ".take.json")
            with_motions(args.take, out, take)
            panels.append((label, export(args.binary, take, args.frame)))
    fig = plt.figure(figsize=(4 * len(panels), 8))
    for k, (label, frame) in enumerate(panels):
        frame = only_hand(frame, args.side)
        caps = frame["capsules"]
        focus = [sum(c["a"][i] + c["b"][i] for c in caps) / (2 * len(caps)) for i in range(3)]
        for r, (elev, azim, view) in enumerate([(15, -90, "front"), (75, -90, "top")]):
            ax = fig.add_subplot(2, len(panels), r * len(panels) + k + 1, projection="3d")
            draw(ax, frame, focus, elev, azim, f"{label} ({view})")
    name = os.path.basename(args.take).replace(".take.json", "")
    fig.suptitle(f"{name}, {args.side} hand, frame {args.frame}: ManipNet's rig synthesized from {os.path.basename(args.db)}",
                 fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
