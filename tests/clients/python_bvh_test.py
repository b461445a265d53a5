"""The Python client's BVH writer and reader round trip, whatever the order of the joint list.

    PYTHONPATH=build/clients/python /usr/bin/python3 tests/clients/python_bvh_test.py

A joint list need not be depth first: the Blender add-on appends grafted fingers after the body,
so their parent comes long before them. The file lists joints depth first, so each joint's
channel values must follow it there (a writer that kept the list order scrambled the columns).
The truth is the values by joint name, and the hierarchy by parent name.
"""
import importlib.util
import math
import os
import random
import sys
import tempfile


def _client_module():
    """The source tree's client.py (the build copy is refreshed only when CMake runs)."""
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python",
                       "fingersynth_client", "client.py")
    spec = importlib.util.spec_from_file_location("fingersynth_client_source", src)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    c = _client_module()
    rng = random.Random(7)
    rot = ["Zrotation", "Xrotation", "Yrotation"]
    # Hips → Spine → LeftHand, Hips → RightHand, then children of LeftHand and of Hips appended.
    joints = [
        {"name": "Hips", "parent": -1, "channels": ["Xposition", "Yposition", "Zposition"] + rot},
        {"name": "Spine", "parent": 0, "channels": rot},
        {"name": "LeftHand", "parent": 1, "channels": rot},
        {"name": "RightHand", "parent": 0, "channels": ["Xrotation", "Yrotation", "Zrotation"]},
        {"name": "LeftHandFrame", "parent": 2, "channels": rot},
        {"name": "LeftHandIndex1", "parent": 4, "channels": rot},
        {"name": "Head", "parent": 1, "channels": []},
        {"name": "LeftHandThumb1", "parent": 4, "channels": ["Yrotation", "Xrotation", "Zrotation"]},
    ]
    for j in joints:
        j["offset"] = [rng.uniform(-1, 1) for _ in range(3)]
    leaves = {i for i in range(len(joints))} - {j["parent"] for j in joints}
    for i in leaves:
        joints[i]["end_site"] = [rng.uniform(-1, 1) for _ in range(3)]
    width = sum(len(j["channels"]) for j in joints)
    rows = [[rng.uniform(-180, 180) for _ in range(width)] for _ in range(5)]
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "x.bvh")
        c.write_bvh(path, joints, 1 / 120, rows)
        rj, ft, frames, rrows = c.read_bvh(path)
    assert frames == len(rows) and math.isclose(ft, 1 / 120), (frames, ft)
    assert sorted(j["name"] for j in rj) == sorted(j["name"] for j in joints)

    def values(js, rs):
        out, col = {}, 0
        for j in js:
            n = len(j["channels"])
            out[j["name"]] = (j["channels"], [r[col:col + n] for r in rs])
            col += n
        return out

    want, got = values(joints, rows), values(rj, rrows)
    by_name = {j["name"]: j for j in joints}
    for j in rj:
        w = by_name[j["name"]]
        parent = rj[j["parent"]]["name"] if j["parent"] >= 0 else None
        want_parent = joints[w["parent"]]["name"] if w["parent"] >= 0 else None
        assert parent == want_parent, (j["name"], parent, want_parent)
        assert j["offset"] == w["offset"], j["name"]
        assert got[j["name"]] == want[j["name"]], f"{j['name']}: channel values moved"
    print(f"write_bvh/read_bvh: {len(joints)} joints (list order not depth first), {len(rows)} "
          "frames: every value back with its joint")


if __name__ == "__main__":
    main()
