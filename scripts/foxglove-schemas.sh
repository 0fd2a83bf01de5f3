#!/usr/bin/env bash
# Fetches Foxglove's published message schemas (@foxglove/schemas from the
# npm registry) and writes the JSON Schemas of the recordings' JSON scene
# channels (SceneUpdate, Log; the poses are Protobuf, checked against PyPI's
# foxglove-schemas-protobuf) as DIR/foxglove.<Name>.json, for clients/python/check_recording.py
# --foxglove-schemas DIR (a definition that is not ours to check against).
#   scripts/foxglove-schemas.sh DIR [VERSION]
set -euo pipefail
dir="$1"
version="${2:-2.1.0}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$dir"
( cd "$work" && npm pack --silent "@foxglove/schemas@$version" >/dev/null && tar xzf foxglove-schemas-*.tgz )
node -e '
const all = require(process.argv[1]);
const fs = require("fs");
for (const name of ["SceneUpdate", "Log"]) {
  if (!all[name]) { console.error("no schema " + name); process.exit(1); }
  fs.writeFileSync(`${process.argv[2]}/foxglove.${name}.json`, JSON.stringify(all[name]));
}
' "$work/package/dist/jsonschema/index.js" "$dir"
echo "Foxglove schemas $version in $dir"
