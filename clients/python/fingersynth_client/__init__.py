"""Python client of fingersynth-server (Debian's python3-grpcio and python3-protobuf).

The gRPC stubs (with typing stubs, .pyi) are generated at build time (clients/CMakeLists.txt) next to
a copy of this package in build/clients/python, and packed into a wheel (build/dist/*.whl):
    /usr/bin/python3 -m pip install --target DIR build/dist/fingersynth_client-*.whl   (or a venv)
    PYTHONPATH=DIR /usr/bin/python3 -m fingersynth_client health --server HOST:PORT
or, without installing, PYTHONPATH=build/clients/python /usr/bin/python3 -m fingersynth_client.
Every RPC of fingersynth.v1 and the standard health check: Client.health, info, query,
synthesize (streamed, with progress) and synthesize_unary; detect_hands finds a skeleton's hands by
the naming presets of the C++ tools (hands.py).
"""
from ._version import __version__, source_id  # noqa: F401
from .client import Client, bvh_take_request, read_bvh, write_bvh  # noqa: F401
from .hands import HandDetectionError, detect_hands, find_hands  # noqa: F401
