"""Packs the Blender add-on into an installable, self-contained zip.

    /usr/bin/python3 clients/blender/make_zip.py --build-python build/clients/python --out OUT.zip

The zip holds fingersynth_blender/ (this folder's package) with, under fingersynth_blender/_vendor/,
the Python client package (fingersynth_client/, including its generated _version.py) and the
generated protocol stubs (fingersynth/__init__.py, fingersynth/v1/*_pb2*.py) taken from the build's
clients/python folder. The add-on puts _vendor on sys.path; grpc and protobuf themselves come from
Debian's python3-grpcio / python3-protobuf, which Blender's system Python sees.

The client's modules are taken from the source tree (clients/python/fingersynth_client) where it has
them, else from the build copy (the generated _version.py), so that a zip made before CMake
refreshed the copy still has hands.py.
"""
import argparse
import os
import sys
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE_CLIENT = os.path.join(HERE, "..", "python", "fingersynth_client")


def _add_tree(z, src, arc, keep):
    for root, dirs, files in os.walk(src):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for f in sorted(files):
            if not keep(f):
                continue
            path = os.path.join(root, f)
            z.write(path, os.path.join(arc, os.path.relpath(path, src)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build-python", required=True,
                    help="build/clients/python (fingersynth_client/ and the fingersynth/v1 stubs)")
    ap.add_argument("--out", required=True, help="the zip to write")
    a = ap.parse_args(argv)
    client = os.path.join(a.build_python, "fingersynth_client")
    stubs = os.path.join(a.build_python, "fingersynth")
    for need in (client, os.path.join(stubs, "v1", "fingersynth_pb2.py")):
        if not os.path.exists(need):
            print(f"make_zip.py: {need} is missing (build the python client first)", file=sys.stderr)
            return 1
    tmp = a.out + ".tmp"
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        _add_tree(z, os.path.join(HERE, "fingersynth_blender"), "fingersynth_blender",
                  lambda f: f.endswith(".py"))
        vendor = "fingersynth_blender/_vendor"
        names = {f for f in os.listdir(client) if f.endswith((".py", ".typed"))}
        if os.path.isdir(SOURCE_CLIENT):
            names |= {f for f in os.listdir(SOURCE_CLIENT) if f.endswith(".py")}
        if "hands.py" not in names:
            print("make_zip.py: hands.py not found", file=sys.stderr)
            return 1
        for f in sorted(names):
            src = os.path.join(SOURCE_CLIENT, f)  # the source's over a stale build copy's
            z.write(src if os.path.exists(src) else os.path.join(client, f),
                    f"{vendor}/fingersynth_client/{f}")
        _add_tree(z, stubs, f"{vendor}/fingersynth",
                  lambda f: f == "__init__.py" or (f.endswith(".py") and "_pb2" in f))
    os.replace(tmp, a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
