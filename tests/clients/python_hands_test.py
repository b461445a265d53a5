"""The Python hand detection (fingersynth_client.hands) equals the C++ one (core/hand_map.cc).

    PYTHONPATH=build/clients/python /usr/bin/python3 tests/clients/python_hands_test.py \
        FINGERSYNTH_CLI DEMO_DIR DATA_DIR

For every body BVH of the demo takes (DEMO_DIR/takes/*.take.json: the motion files their hands live
in) and every BVH under DATA_DIR (ManipNet's one-hand files with the side of their file name, the
object tracks, the edge cases), the C++ detection is what `fingersynth synthesize --bvh CLIP
--out DIR` writes into the take it infers (explicit hand maps; its console names the preset) before
it stops for the lack of --db / --server; the Python detection (detect_hands) must give the same
sides, wrists, finger chains, tips and preset. A clip where C++ finds no hand must give none in
Python either. The C++ structural rule (rigs no preset names) is not in the Python module: a hand
C++ finds by it is listed and fails the test, since none is expected in these files.
"""
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time

from fingersynth_client import read_bvh


def _hands_module():
    """The source tree's hands.py (next to this test) when there, else the installed package's:
    the build copy of the package (build/clients/python) is refreshed only when CMake runs."""
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python",
                       "fingersynth_client", "hands.py")
    if os.path.exists(src):
        import importlib.util
        spec = importlib.util.spec_from_file_location("fingersynth_hands_src", src)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod, os.path.normpath(src)
    from fingersynth_client import hands
    return hands, hands.__file__


hands, HANDS_FILE = _hands_module()
HandDetectionError, detect_hands = hands.HandDetectionError, hands.detect_hands

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def cpp_hands(cli, bvh, side, tmp):
    """{side: map} as the C++ inference finds it, or {} when it finds none."""
    out = tempfile.mkdtemp(dir=tmp)
    cmd = [cli, "synthesize", "--bvh", bvh, "--unit-scale", "0.01", "--out", out]
    if side:
        cmd += ["--hand-side", side]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    takes = glob.glob(os.path.join(out, "*.take.json"))
    if not takes:
        if "synthesize needs --db or --server" in p.stderr:
            raise RuntimeError(f"{bvh}: the CLI wrote no take but got past inference:\n{p.stdout}")
        return {}, (p.stdout + p.stderr).strip()
    presets = dict(re.findall(r"^\s+(left|right) hand: wrist .* by (\S+) \(", p.stdout, re.M))
    with open(takes[0], encoding="utf-8") as f:
        take = json.load(f)
    maps = {}
    for h in take["hands"]:
        hm = h["hand_map"]
        tips = hm.get("tips", {})
        maps[h["side"]] = {"wrist": hm["wrist"], **{n: hm["fingers"][n] for n in FINGERS},
                           "tips": [tips.get(n, "") for n in FINGERS],
                           "preset": presets.get(h["side"], "?")}
    return maps, p.stdout.strip()


def main():
    if len(sys.argv) != 4:
        print(__doc__)
        return 2
    cli, demo_dir, data_dir = sys.argv[1:]
    t0 = time.time()
    clips = []  # (path, single hand side or None)
    for tp in sorted(glob.glob(os.path.join(demo_dir, "takes", "*.take.json"))):
        with open(tp, encoding="utf-8") as f:
            spec = json.load(f)
        files = {m["id"]: m["file"] for m in spec["motions"]}
        for mid in sorted({h.get("motion", spec["motions"][0]["id"]) for h in spec.get("hands", [])}):
            clips.append((os.path.normpath(os.path.join(os.path.dirname(tp), files[mid])), None))
    n_demo = len(clips)
    if n_demo == 0:
        print(f"FAIL: no demo takes with hands under {demo_dir}/takes")
        return 1
    data = sorted(glob.glob(os.path.join(data_dir, "**", "*.bvh"), recursive=True))
    if not data:
        if os.environ.get("CI") == "true":
            print(f"FAIL: no BVH under {data_dir} (CI)")
            return 1
        print(f"note: no BVH under {data_dir}: only the demo clips are checked")
    for p in data:
        stem = os.path.basename(p).lower()
        with open(p, encoding="utf-8", errors="replace") as f:
            head = f.read(4096)
        manipnet = re.search(r"ROOT\s+WRIST\b", head) is not None
        side = ("left" if stem.startswith("left") else "right" if stem.startswith("right") else None)
        clips.append((p, side if manipnet else None))
    failures, found_hands, no_hands = [], 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for path, side in clips:
            cpp, log = cpp_hands(cli, path, side, tmp)
            joints = read_bvh(path)[0]
            try:
                py = detect_hands(joints, side)
            except HandDetectionError as e:
                py = {"error": str(e)}
            if cpp != py:
                for s in ("left", "right"):
                    if cpp.get(s) != py.get(s):
                        failures.append(f"{path} ({s}): C++ {json.dumps(cpp.get(s))}\n"
                                        f"    Python {json.dumps(py.get(s, py.get('error')))}")
                if "error" in py:
                    failures.append(f"{path}: Python: {py['error']}")
            found_hands += len(cpp)
            no_hands += 0 if cpp else 1
    dt = time.time() - t0
    print(f"hand detection of {HANDS_FILE}")
    print(f"{len(clips)} clips ({n_demo} demo bodies, {len(clips) - n_demo} from {data_dir}): "
          f"{found_hands} hands found by C++, {no_hands} clips without hands; {dt:.1f} s")
    if failures:
        print(f"FAIL: {len(failures)} differences:")
        for f in failures[:20]:
            print("  " + f)
        return 1
    print("PASS: the Python detection equals the C++ detection on every clip")
    return 0


if __name__ == "__main__":
    sys.exit(main())
