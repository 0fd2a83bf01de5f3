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
        for schema, channel, message in reader.iter_messages():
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
