#!/usr/bin/env python3
"""Writes the Protobuf schemas the recordings' pose channels carry:
record/schemas/foxglove.<Name>.fds, each a FileDescriptorSet (the form MCAP
wants for a `protobuf` schema) of Foxglove's published definition and
every file it imports, from the `foxglove-schemas-protobuf` package on
PyPI. Run again only to follow a new Foxglove release:

    python3 -m venv /tmp/fx && /tmp/fx/bin/pip install foxglove-schemas-protobuf==0.4.0
    /tmp/fx/bin/python scripts/foxglove-proto.py

clients/python/check_recording.py checks each recording's copy against
the package in CI.
"""

import pathlib
import sys

from google.protobuf import descriptor_pb2
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame


def descriptor_set(message) -> bytes:
    """The message's file and its imports, imports first."""
    out = descriptor_pb2.FileDescriptorSet()
    seen = set()

    def add(fd):
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        proto = descriptor_pb2.FileDescriptorProto()
        fd.CopyToProto(proto)
        out.file.append(proto)

    add(message.DESCRIPTOR.file)
    return out.SerializeToString(deterministic=True)


def main() -> int:
    root = pathlib.Path(__file__).resolve().parent.parent / "record" / "schemas"
    root.mkdir(exist_ok=True)
    for m in (FrameTransforms, PoseInFrame):
        path = root / f"{m.DESCRIPTOR.full_name}.fds"
        path.write_bytes(descriptor_set(m))
        print(f"{path}: {path.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
