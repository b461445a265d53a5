#!/usr/bin/env python3
"""Keeps schemas/ and the shipped example files in agreement.

Every examples/**/*.take.json must validate against schemas/take.schema.json (which refers to
hand_map.schema.json), and documents that break the rules must be rejected, so the schemas are not vacuous.
Exit status 0 when all checks pass; prints 'N passed, M failed'.
"""
import copy
import json
import pathlib
import subprocess
import sys
import tempfile

import jsonschema

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCHEMAS = ROOT / "schemas"


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def validator(name):
    store = {}
    for p in SCHEMAS.glob("*.schema.json"):
        s = load(p)
        store[s["$id"]] = s
        store[p.name] = s
    schema = store[name]
    resolver = jsonschema.RefResolver(base_uri=schema["$id"], referrer=schema, store=store)
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema, resolver=resolver)


def main():
    passed = failed = 0

    def check(ok, what):
        nonlocal passed, failed
        if ok:
            passed += 1
        else:
            failed += 1
            print("FAIL:", what)

    take = validator("take.schema.json")
    hand_map = validator("hand_map.schema.json")
    examples = sorted(ROOT.glob("examples/**/*.take.json"))
    check(len(examples) >= 4, "expected the four ManipNet example takes")
    for p in examples:
        errors = list(take.iter_errors(load(p)))
        check(not errors, f"{p.relative_to(ROOT)}: {[e.message for e in errors]}")
    for p in sorted(ROOT.glob("examples/**/*.hand_map.json")):
        errors = list(hand_map.iter_errors(load(p)))
        check(not errors, f"{p.relative_to(ROOT)}: {[e.message for e in errors]}")

    # Negative cases: each must be rejected.
    base = load(examples[0]) if examples else {"motions": [{"id": "a", "file": "a.bvh"}]}
    bad = []
    d = copy.deepcopy(base); d.pop("motions"); bad.append(("no motions", d))
    d = copy.deepcopy(base); d["unit_scale"] = 0; bad.append(("zero unit_scale", d))
    d = copy.deepcopy(base); d["bogus"] = 1; bad.append(("unknown field", d))
    d = copy.deepcopy(base); d.setdefault("hands", [{}])[0] = {"side": "middle"}; bad.append(("bad side", d))
    d = copy.deepcopy(base)
    d["colliders"] = [{"class": "cup", "mesh": "m.obj", "pose": {"type": "joint"}}]
    bad.append(("joint pose without joint", d))
    d = copy.deepcopy(base)
    d["hands"] = [{"side": "left", "hand_map": {"side": "left", "wrist": "W", "fingers": {"thumb": ["a", "b"]}}}]
    bad.append(("inline hand map missing fingers", d))
    for what, doc in bad:
        check(not take.is_valid(doc), f"schema accepted a take with {what}")
    good_map = {"side": "left", "wrist": "W",
                "fingers": {f: [f + "1", f + "2", f + "3"] for f in ["thumb", "index", "middle", "ring", "pinky"]}}
    check(hand_map.is_valid(good_map), "a complete hand map must validate")
    short = copy.deepcopy(good_map); short["fingers"]["ring"] = ["r1"]
    check(not hand_map.is_valid(short), "a one-joint chain must be rejected")

    # A generated demo session (when the generator binary is given): its manifest and every take.
    manifest = validator("manifest.schema.json")
    if len(sys.argv) > 1:
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([sys.argv[1], "--out", d, "--takes", "6", "--seed", "3"], check=True,
                           stdout=subprocess.DEVNULL)
            m = load(pathlib.Path(d) / "manifest.json")
            errors = list(manifest.iter_errors(m))
            check(not errors, f"democap manifest: {[e.message for e in errors]}")
            for t in m["takes"]:
                errors = list(take.iter_errors(load(pathlib.Path(d) / t["file"])))
                check(not errors, f"democap {t['file']}: {[e.message for e in errors]}")
    d = {"takes": [], "classes": {}}
    check(not manifest.is_valid(d), "an empty manifest must be rejected")
    manifests = sorted(ROOT.glob("examples/**/manifest.json"))
    check(len(manifests) >= 1, "expected the ManipNet example manifest")
    for p in manifests:
        errors = list(manifest.iter_errors(load(p)))
        check(not errors, f"{p.relative_to(ROOT)}: {[e.message for e in errors]}")
    good = {"takes": [{"file": "a.take.json"}], "classes": {"cup": {"mesh": "c.obj"}},
            "build": {"features": {"samples": 6}, "index": {"backend": "kmeans"}}}
    check(manifest.is_valid(good), "a manifest with build parameters must validate")
    for what, change in [("unknown build member", {"bogus": 1}),
                         ("misspelt option", {"features": {"sample": 6}}),
                         ("bad backend", {"index": {"backend": "annoy"}}),
                         ("bad split", {"splits": ["test"]})]:
        d = copy.deepcopy(good); d["build"] = change
        check(not manifest.is_valid(d), f"schema accepted a manifest with {what}")
    d = copy.deepcopy(good); d["takes"] = [{"file": "a", "take": {"motions": []}}]
    check(not manifest.is_valid(d), "a take with both file and take must be rejected")
    d = copy.deepcopy(good); d["classes"] = {"cup/x": {"mesh": "c.obj"}}
    check(not manifest.is_valid(d), "a class name with a slash must be rejected")

    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
