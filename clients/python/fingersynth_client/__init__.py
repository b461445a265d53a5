"""Python client of fingersynth-server (Debian's python3-grpcio and python3-protobuf).

The gRPC stubs are generated at build time (clients/CMakeLists.txt) next to a copy of this package in
build/clients/python; run with PYTHONPATH=build/clients/python /usr/bin/python3 -m fingersynth_client.
"""
from .client import Client, bvh_take_request, read_bvh, write_bvh  # noqa: F401
