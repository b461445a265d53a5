#!/usr/bin/env python3
"""Pictures of a grafted hand: a demo body with its fingers stripped, the rig grafted at rest, and
the synthesized fingers at a contact frame (docs/retargeting.md).

Strips the finger joints of a demo take's body BVH (every joint named like a Mixamo finger), runs
`fingersynth synthesize --db DB --bvh STRIPPED --object ... --out DIR` (which grafts the database's hand
rig, core/graft.h), and draws the frame of the take's first annotated contact three ways with
`fingersynth frames`: the stripped body, the grafted clip (the rig's flat rest pose), the result.

  /usr/bin/python3 scripts/plot_graft.py --session out/democap --db out/democap.h5 \
      --out docs/images/graft_grasp.png
"""
import argparse
import glob
import json
import os
import re
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_demo_frames import draw, export  # noqa: E402

FINGER = re.compile(r"Hand(Thumb|Index|Middle|Ring|Pinky)\d")


def strip_fingers(text):
    """The BVH text without its finger joints (and their channel columns)."""
    head, motion = text.split("MOTION", 1)
    out, skip_depth, depth, column, drop = [], None, 0, 0, set()
    lines = head.split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        tok = line.split()
        if tok and tok[0] in ("JOINT", "ROOT") and FINGER.search(tok[1]) and skip_depth is None:
            skip_depth = depth
        if tok and tok[0] == "CHANNELS":
            n = int(tok[1])
            if skip_depth is not None:
                drop.update(range(column, column + n))
            column += n
        if tok and tok[0] == "{":
            depth += 1
        if skip_depth is None:
            out.append(line)
        if tok and tok[0] == "}":
            depth -= 1
            if skip_depth is not None and depth == skip_depth:
                skip_depth = None
        i += 1
    mlines = motion.strip("\n").split("\n")
    frames = [" ".join(v for k, v in enumerate(l.split()) if k not in drop) for l in mlines[2:]]
    return "\n".join(out) + "MOTION\n" + "\n".join(mlines[:2]) + "\n" + "\n".join(frames) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--session", default="out/democap")
    ap.add_argument("--db", default="out/democap.h5")
    ap.add_argument("--binary", default="build/tools/fingersynth")
    ap.add_argument("--activity", default="grasp_mug")
    ap.add_argument("--out", default="docs/images/graft_grasp.png")
    args = ap.parse_args()
    path = sorted(glob.glob(os.path.join(args.session, "takes", f"*_{args.activity}.take.json")))[0]
    with open(path) as f:
        take = json.load(f)
    base = os.path.dirname(path)
    contact = take["annotations"]["contacts"][0]
    frame = int(round(0.5 * (contact["begin_s"] + contact["end_s"]) * 120))
    work = tempfile.mkdtemp(prefix="fs_graft_plot_")
    name = take["name"]
    body = os.path.join(base, take["motions"][0]["file"])
    stripped = os.path.join(work, name + ".bvh")
    with open(body) as f, open(stripped, "w") as g:
        g.write(strip_fingers(f.read()))
    cmd = [args.binary, "synthesize", "--db", args.db, "--bvh", stripped, "--out", os.path.join(work, "out")]
    for c in take["colliders"]:
        if c["pose"]["type"] == "track":
            cmd += ["--object", os.path.join(base, c["mesh"]), "--object-track",
                    os.path.join(base, c["pose"]["file"]), "--object-class", c["class"],
                    "--object-unit-scale", str(c.get("unit_scale", take.get("unit_scale", 1)))]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    inferred_path = os.path.join(work, "out", name + ".take.json")
    with open(inferred_path) as f:
        inferred = json.load(f)
    # The same take three ways: stripped (no hands: colliders only), grafted rest, synthesized.
    views = []
    plain = dict(inferred, hands=[])
    plain["motions"] = [dict(inferred["motions"][0], file=stripped)]
    for label, t in [("fingers stripped", plain), ("grafted rig, rest pose", inferred),
                     ("synthesized", dict(inferred, motions=[dict(inferred["motions"][0],
                                          file=os.path.join(work, "out", name + ".bvh"))]))]:
        p = os.path.join(work, label.split()[0] + ".take.json")
        with open(p, "w") as f:
            json.dump(t, f)
        views.append((label, export(args.binary, p, frame)))
    hand = "Left" if contact["hand"] == "left" else "Right"
    fig = plt.figure(figsize=(12, 4.4))
    for k, (label, fr) in enumerate(views):
        wrist = next(j["p"] for j in fr["joints"] if j["name"].endswith(hand + "Hand"))
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        draw(ax, fr, wrist, 15, -90, f"{label} — {name}, frame {frame}")
    fig.suptitle("fingersynth: a hand grafted onto a finger-less body (core/graft.h) and its synthesized "
                 "fingers at a contact", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
