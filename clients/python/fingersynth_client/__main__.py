"""python3 -m fingersynth_client {health,info,synthesize} --server HOST:PORT ...  (or --version)

  health --server ADDR [--json]   SERVING? exit 0, 1 when it answers otherwise, 3 when nothing does
  info --server ADDR [--json]     what the server serves

  synthesize --server ADDR --take TAKE.json [--hand-map SIDE=MAP.json ...] --out DIR
      BVH in, BVH out: one BVH per motion that carries a hand, plus report.json. A hand without
      --hand-map is detected from its motion's joint names (hands.py, the C++ naming presets).
"""
import argparse
import json
import os
import sys

import grpc

from . import __version__, source_id
from .client import Client, bvh_take_request, read_bvh, write_bvh
from .hands import HandDetectionError, detect_hands

# The exit codes of every fingersynth binary (docs/cli.md).
EXIT_FAILURE, EXIT_USAGE, EXIT_UNREACHABLE = 1, 2, 3


def main(argv=None):
    ap = argparse.ArgumentParser(prog="fingersynth_client")
    ap.add_argument("--version", action="version",
                    version=f"fingersynth_client {__version__} (source {source_id})")
    sub = ap.add_subparsers(dest="command", required=True)
    health = sub.add_parser("health", help="is the server SERVING")
    health.add_argument("--server", required=True)
    health.add_argument("--json", action="store_true")
    info = sub.add_parser("info", help="what the server serves")
    info.add_argument("--server", required=True)
    info.add_argument("--json", action="store_true")
    syn = sub.add_parser("synthesize", help="finger motion for a take (BVH in, BVH out)")
    syn.add_argument("--server", required=True)
    syn.add_argument("--take", required=True)
    syn.add_argument("--hand-map", action="append", default=[],
                     help="SIDE=FILE.json: hand map JSON (wrist, thumb, index, middle, ring, pinky, tips)")
    syn.add_argument("--out", required=True)
    syn.add_argument("--timeout", type=float, default=600)
    a = ap.parse_args(argv)  # exits 2 on a usage error
    client = Client(a.server)
    try:
        if a.command == "health":
            try:
                status = client.health()
            except grpc.RpcError as e:
                status, error = "UNREACHABLE", e.details() or e.code().name
            else:
                error = ""
            if a.json:
                print(json.dumps({"server": a.server, "status": status,
                                  "serving": status == "SERVING", "error": error}))
            else:
                print(f"{a.server}: {error or status}")
            return 0 if status == "SERVING" else (EXIT_UNREACHABLE if error else EXIT_FAILURE)
        if a.command == "info":
            msg = client.info()
            if a.json:
                from google.protobuf import json_format
                print(json_format.MessageToJson(msg, preserving_proto_field_name=True))
            else:
                print(msg)
            return 0
        maps = {}
        for spec in a.hand_map:
            side, path = spec.split("=", 1)
            with open(path, encoding="utf-8") as f:
                maps[side] = json.load(f)
        try:
            _detect_missing_maps(a.take, maps)
        except (HandDetectionError, KeyError, OSError, ValueError) as e:
            print(f"fingersynth_client: {e}", file=sys.stderr)
            return EXIT_FAILURE
        req, bvh = bvh_take_request(a.take, maps)
        resp = client.synthesize(req, timeout=a.timeout,
                                 progress=lambda s, f: print(f"\r{s} {f * 100:5.1f} %", end="", file=sys.stderr))
        print(file=sys.stderr)
        os.makedirs(a.out, exist_ok=True)
        hand_motions = {h.motion for h in req.take.hands}
        for om in resp.motions:
            if om.id not in hand_motions:
                continue
            joints, frame_time, frames, _ = bvh[om.id]
            cols = sum(len(j["channels"]) for j in joints)
            rows = [list(om.channels[r * cols:(r + 1) * cols]) for r in range(frames)]
            if not om.id or om.id in (".", "..") or "/" in om.id or "\0" in om.id:
                sys.exit(f"fingersynth_client: motion id {om.id!r} cannot name an output file: "
                         "it must be one path component (no '/', not '.' or '..')")
            path = os.path.join(a.out, om.id + ".bvh")
            write_bvh(path, joints, frame_time, rows)
            print("wrote", path)
        report = os.path.join(a.out, "report.json")
        with open(report + ".tmp", "w", encoding="utf-8") as f:
            f.write(resp.report_json)
        os.replace(report + ".tmp", report)
        print("wrote", report)
        return 0
    except grpc.RpcError as e:
        print(f"fingersynth_client: {e.code().name}: {e.details()}", file=sys.stderr)
        unreachable = e.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)
        return EXIT_UNREACHABLE if unreachable else EXIT_FAILURE
    finally:
        client.close()


def _detect_missing_maps(take_path, maps):
    """Fills maps[side] for the take's hands that have no --hand-map, by detection."""
    with open(take_path, encoding="utf-8") as f:
        spec = json.load(f)
    base = os.path.dirname(os.path.abspath(take_path))
    motions = {m["id"]: m for m in spec["motions"]}
    for h in spec.get("hands", []):
        side = h["side"]
        if side in maps:
            continue
        if "hand_map" in h:
            hm = h["hand_map"]
            if isinstance(hm, str):
                with open(os.path.join(base, hm), encoding="utf-8") as f:
                    hm = json.load(f)
            fingers = hm.get("fingers", hm)
            tips = hm.get("tips", {})
            if isinstance(tips, dict):
                tips = [tips.get(n, "") for n in ("thumb", "index", "middle", "ring", "pinky")]
            maps[side] = {"wrist": hm["wrist"], **{n: fingers[n] for n in
                          ("thumb", "index", "middle", "ring", "pinky")}, "tips": tips}
            continue
        m = motions[h.get("motion", spec["motions"][0]["id"])]
        joints = read_bvh(os.path.join(base, m["file"]))[0]
        single = side if any(j["name"] == "WRIST" for j in joints) else None
        found = detect_hands(joints, single)
        if side not in found:
            raise HandDetectionError(f"{take_path}: no {side} hand found in {m['file']} by the "
                                     f"naming presets; give --hand-map {side}=MAP.json")
        maps[side] = found[side]


if __name__ == "__main__":
    sys.exit(main())
