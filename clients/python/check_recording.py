#!/usr/bin/env python3
"""Reads an elhplan recording with the `mcap` package from PyPI (a reader
that is not ours) and validates every message against the JSON Schema its
channel carries, with the `jsonschema` package (a full Draft 2020-12
validator). Nothing of the project is imported: the file must describe
itself.

    python check_recording.py FILE.mcap [--min-channels N]

Prints one line per channel (topic, schema, messages) and a total; exits 0
when every message parsed and validated, 1 otherwise, 2 on a file the
reader cannot open.
"""

import argparse
import json
import sys

from mcap.reader import make_reader
import jsonschema


class Protobuf:
    """Decoders for protobuf channels, from the schema the file carries."""

    def __init__(self):
        from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
        self.pb2, self.pool_mod, self.factory = descriptor_pb2, descriptor_pool, message_factory
        self.classes = {}
        self.published = {}
        try:
            import foxglove_schemas_protobuf  # noqa: F401
            self.foxglove = True
        except ImportError:
            self.foxglove = False
        self.foxglove_checked = 0

    def check_schema(self, schema) -> str:
        """'' or what is wrong with the schema's FileDescriptorSet."""
        try:
            return self._check_schema(schema)
        except Exception as e:  # a damaged or foreign schema: say so, do not crash
            return f"{schema.name}: not a usable FileDescriptorSet ({type(e).__name__}: {e})"

    def _check_schema(self, schema) -> str:
        fds = self.pb2.FileDescriptorSet.FromString(schema.data)
        pool = self.pool_mod.DescriptorPool()
        for f in fds.file:
            pool.Add(f)
        desc = pool.FindMessageTypeByName(schema.name)
        self.classes[schema.id] = self.factory.GetMessageClass(desc)
        if self.foxglove and schema.name.startswith("foxglove."):
            import importlib
            short = schema.name.split(".", 1)[1]
            mod = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
            cls = getattr(mod, short)
            theirs = self.pb2.FileDescriptorProto()
            cls.DESCRIPTOR.file.CopyToProto(theirs)
            ours = next((f for f in fds.file if f.name == theirs.name), None)
            if ours != theirs:
                return f"{schema.name}: the carried schema differs from foxglove-schemas-protobuf's"
            self.published[schema.id] = cls
        return ""

    def check(self, schema, data: bytes) -> str:
        """'' or why the message does not decode."""
        from google.protobuf.message import DecodeError
        try:
            m = self.classes[schema.id].FromString(data)
            if schema.id in self.published:
                p = self.published[schema.id].FromString(data)
                self.foxglove_checked += 1
                if p.SerializeToString(deterministic=True) != m.SerializeToString(deterministic=True):
                    return "Foxglove's class reads it differently"
                if not p.ListFields():
                    return "an empty message"
        except DecodeError as e:
            return f"not {schema.name}: {e}"
        return ""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("--min-channels", type=int, default=1,
                    help="channels that must hold at least one message")
    ap.add_argument("--require", action="append", default=[],
                    help="a topic that must hold at least one message")
    ap.add_argument("--foxglove-schemas", metavar="DIR",
                    help="a folder of Foxglove's published JSON schemas (foxglove.SceneUpdate.json, ...): "
                         "messages on foxglove.* channels are validated against them too")
    ap.add_argument("--foxglove-protobuf", action="store_true",
                    help="require foxglove-schemas-protobuf: every protobuf message must also parse with "
                         "Foxglove's published class")
    args = ap.parse_args()
    try:
        f = open(args.file, "rb")
    except OSError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    with f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        if header.profile != "elhplan":
            print(f"error: profile {header.profile!r}, not an elhplan recording", file=sys.stderr)
            return 2
        validators = {}
        published = {}
        counts = {}
        bad = 0
        foxglove_checked = 0
        proto = None
        proto_bad_schema = set()
        for schema, channel, message in reader.iter_messages():
            if schema is not None and schema.encoding == "protobuf" and channel.message_encoding == "protobuf":
                if proto is None:
                    proto = Protobuf()
                if schema.id not in proto.classes and schema.id not in proto_bad_schema:
                    why = proto.check_schema(schema)
                    if why:
                        print(f"{channel.topic}: {why}", file=sys.stderr)
                        proto_bad_schema.add(schema.id)
                if schema.id in proto_bad_schema:
                    bad += 1
                else:
                    why = proto.check(schema, message.data)
                    if why:
                        bad += 1
                        if bad <= 5:
                            print(f"{channel.topic} #{message.sequence}: {why}", file=sys.stderr)
                counts.setdefault((channel.topic, schema.name), 0)
                counts[(channel.topic, schema.name)] += 1
                continue
            if schema is None or schema.encoding != "jsonschema":
                print(f"{channel.topic}: no JSON Schema", file=sys.stderr)
                bad += 1
                continue
            if channel.message_encoding != "json":
                print(f"{channel.topic}: encoding {channel.message_encoding}", file=sys.stderr)
                bad += 1
                continue
            v = validators.get(schema.id)
            if v is None:
                doc = json.loads(schema.data)
                cls = jsonschema.validators.validator_for(doc)
                cls.check_schema(doc)
                v = validators[schema.id] = cls(doc)
            value = json.loads(message.data)
            errors = list(v.iter_errors(value))
            if args.foxglove_schemas and schema.name.startswith("foxglove."):
                pv = published.get(schema.name)
                if pv is None:
                    with open(f"{args.foxglove_schemas}/{schema.name}.json") as sf:
                        doc = json.load(sf)
                    cls = jsonschema.validators.validator_for(doc, default=jsonschema.Draft7Validator)
                    cls.check_schema(doc)
                    pv = published[schema.name] = cls(doc)
                errors += list(pv.iter_errors(value))
                foxglove_checked += 1
            if errors:
                bad += 1
                if bad <= 5:
                    e = errors[0]
                    path = "/".join(str(p) for p in e.absolute_path)
                    print(f"{channel.topic} #{message.sequence}: {path}: {e.message}", file=sys.stderr)
            counts.setdefault((channel.topic, schema.name), 0)
            counts[(channel.topic, schema.name)] += 1
        meta = {}
        for m in reader.iter_metadata():
            meta[m.name] = dict(m.metadata)
    for (topic, schema), n in sorted(counts.items()):
        print(f"{topic:36} {schema:22} {n:7}")
    total = sum(counts.values())
    stats = summary.statistics if summary else None
    print(f"messages {total}, channels with data {len(counts)}, invalid {bad}")
    if proto is not None:
        how = (f"{proto.foxglove_checked} also by foxglove-schemas-protobuf's classes" if proto.foxglove
               else "foxglove-schemas-protobuf not installed: not compared with Foxglove's definitions")
        print(f"protobuf messages decoded with the schemas the file carries; {how}")
        if args.foxglove_protobuf and proto.foxglove_checked == 0:
            print("error: no protobuf message checked by foxglove-schemas-protobuf", file=sys.stderr)
            return 1
    elif args.foxglove_protobuf:
        print("error: no protobuf channel to check", file=sys.stderr)
        return 1
    if args.foxglove_schemas:
        print(f"{foxglove_checked} messages checked against Foxglove's published schemas")
        if foxglove_checked == 0:
            print("error: no foxglove.* message to check", file=sys.stderr)
            return 1
    if stats is not None and stats.message_count != total:
        print(f"error: statistics say {stats.message_count} messages, read {total}", file=sys.stderr)
        return 1
    for key in ("elhplan.run", "elhplan.recorder"):
        if key not in meta:
            print(f"error: no {key} metadata", file=sys.stderr)
            return 1
    print(f"run {meta['elhplan.run'].get('run_id')}: task {meta['elhplan.run'].get('task')}, "
          f"recorder dropped {meta['elhplan.recorder'].get('dropped')}")
    if len(counts) < args.min_channels:
        print(f"error: {len(counts)} channels with data, wanted {args.min_channels}", file=sys.stderr)
        return 1
    topics = {t for (t, _) in counts}
    for t in args.require:
        if t not in topics:
            print(f"error: no message on {t}", file=sys.stderr)
            return 1
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
