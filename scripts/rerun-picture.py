#!/usr/bin/env python3
"""A picture of a recorded episode in the Rerun viewer (PyPI `rerun-sdk`).

    python scripts/rerun-picture.py FILE.mcap OUT.png [--keep DIR] [--size 1000x640]

1. `rerun mcap convert` turns the recording into Rerun's .rrd: Rerun's own
   MCAP importer decodes the Protobuf `/tf` (`foxglove.FrameTransforms`,
   `map` -> `robotN`) and `/elhplan/robotN/pose` channels. The script checks
   that every `/tf` message became a Transform3D row.
2. Beside it, with the rerun-sdk: the house (rooms, doors and furniture
   from `/scene/house`, read with PyPI's `mcap`), each robot's path (its
   poses, decoded by Foxglove's published Protobuf classes) in frame `map`,
   and a box per robot in frame `robotN`, which the viewer places with the
   transforms it decoded itself in step 1.
3. The two are merged and the viewer takes a screenshot (under `xvfb-run`
   with Mesa's software Vulkan when there is no display).

Needs: rerun-sdk, mcap, foxglove-schemas-protobuf; xvfb-run and
mesa-vulkan-drivers without a display. Nothing of the project is imported.
The viewer's gRPC server listens on 127.0.0.1 only.
"""

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

import rerun as rr
import rerun.blueprint as rrb
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import make_reader

APP = "elhplan"
COLORS = [(230, 90, 60), (60, 160, 230), (90, 200, 90), (230, 200, 60)]


def rerun_bin() -> str:
    exe = pathlib.Path(sys.executable).with_name("rerun")
    return str(exe) if exe.exists() else "rerun"


def read(path: str):
    """The house's entities, each robot's path, the number of /tf messages."""
    house, paths, tf = [], {}, 0
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            if channel.topic == "/scene/house" and not house:
                house = json.loads(message.data)["entities"]
            elif channel.topic == "/tf":
                tf += 1
            elif channel.topic.endswith("/pose") and channel.topic.startswith("/elhplan/robot"):
                robot = int(channel.topic.split("/")[2].removeprefix("robot"))
                p = PoseInFrame.FromString(message.data).pose.position
                paths.setdefault(robot, []).append((p.x, p.y, 0.05))
    return house, paths, tf


def tf_rows(rrd: pathlib.Path) -> int:
    """Transform3D rows Rerun decoded from the recording's /tf."""
    out = subprocess.run([rerun_bin(), "rrd", "print", str(rrd)], capture_output=True, text=True, check=True)
    rows = 0
    for line in out.stdout.splitlines():
        if " - /tf - " in line and "Transform3D:translation" in line:
            try:
                rows += int(line.split(" with ", 1)[1].split(" rows", 1)[0])
            except (IndexError, ValueError):
                raise SystemExit(f"unexpected `rerun rrd print` line: {line!r}")
    return rows


def log_scene(house, paths, out: pathlib.Path, recording_id: str) -> None:
    rec = rr.RecordingStream(APP, recording_id=recording_id)
    rec.save(str(out))
    centers, sizes, colors = [], [], []
    for e in house:
        for c in e.get("cubes", []):
            p, s, col = c["pose"]["position"], c["size"], c["color"]
            centers.append((p["x"], p["y"], p["z"]))
            sizes.append((s["x"] / 2, s["y"] / 2, max(s["z"], 0.02) / 2))
            colors.append(tuple(int(255 * col[k]) for k in ("r", "g", "b")))
    rec.log("house", rr.Boxes3D(centers=centers, half_sizes=sizes, colors=colors), rr.CoordinateFrame("map"),
            static=True)
    for robot, pts in sorted(paths.items()):
        color = COLORS[robot % len(COLORS)]
        rec.log(f"paths/robot{robot}", rr.LineStrips3D([pts], colors=[color], radii=[0.05]),
                rr.CoordinateFrame("map"), static=True)
        # placed by the transforms Rerun decoded from /tf, not by us
        rec.log(f"robots/robot{robot}", rr.Boxes3D(half_sizes=[(0.3, 0.3, 0.4)], centers=[(0, 0, 0.4)],
                                                    colors=[color], labels=[f"robot{robot}"]),
                rr.CoordinateFrame(f"robot{robot}"), static=True)
    view = rrb.Spatial3DView(origin="/", name="episode", contents=["/house/**", "/paths/**", "/robots/**"])
    rec.send_blueprint(rrb.Blueprint(view, collapse_panels=True))
    rec.flush()


def screenshot(rrd: pathlib.Path, png: str, size: str) -> None:
    cmd = [rerun_bin(), str(rrd), "--screenshot-to", png, "--window-size", size]
    # RUST_LOG=error: the viewer shows its warnings (software renderer,
    # container) as notifications over the picture
    env = dict(os.environ, WGPU_BACKEND=os.environ.get("WGPU_BACKEND", "vulkan"), RUST_LOG="error")
    env.setdefault("XDG_RUNTIME_DIR", tempfile.mkdtemp())
    if not os.environ.get("DISPLAY"):
        if shutil.which("xvfb-run") is None:
            raise SystemExit("no display and no xvfb-run: apt-get install xvfb mesa-vulkan-drivers")
        cmd = ["xvfb-run", "-a", "-s", f"-screen 0 {size}x24"] + cmd
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("png")
    ap.add_argument("--keep", metavar="DIR", help="keep the .rrd files here")
    ap.add_argument("--size", default="1000x640", help="window size in points (the PNG is twice that)")
    args = ap.parse_args()
    work = pathlib.Path(args.keep or tempfile.mkdtemp())
    work.mkdir(parents=True, exist_ok=True)
    subprocess.run([rerun_bin(), "analytics", "disable"], capture_output=True)
    recording_id = "elhplan-" + pathlib.Path(args.file).stem
    converted = work / "converted.rrd"
    subprocess.run([rerun_bin(), "mcap", "convert", args.file, "-o", str(converted), "--application-id", APP,
                    "--recording-id", recording_id], check=True, capture_output=True)
    house, paths, tf = read(args.file)
    rows = tf_rows(converted)
    print(f"Rerun decoded {rows} of {tf} /tf messages as transforms; {len(paths)} robot paths, "
          f"{len(house)} house entities")
    if tf == 0 or rows != tf:
        print("error: Rerun did not read every transform", file=sys.stderr)
        return 1
    scene = work / "scene.rrd"
    log_scene(house, paths, scene, recording_id)
    merged = work / "episode.rrd"
    with open(merged, "wb") as out:
        subprocess.run([rerun_bin(), "rrd", "merge", str(converted), str(scene)], stdout=out, check=True)
    screenshot(merged, args.png, args.size)
    print(f"{args.png} from {merged}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
