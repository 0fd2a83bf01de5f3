#!/usr/bin/env python3
"""Prints each robot's pose and the episode status of a live ELHPlan run.

    python3 clients/python/examples/watch.py --run-id <id> [--seconds 30]

Exits 0 once the run's EpisodeStatus says done (or --seconds pass after at
least one frame and one status were seen), 1 if nothing arrived, 2 on a bad
argument or a run that cannot be opened.
"""

import argparse
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))

import elhplan_wire as wire  # noqa: E402
from elhplan_client import ClientError, Run  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description="watch a live ELHPlan run")
    ap.add_argument("--run-id", required=True)
    ap.add_argument("--seconds", type=float, default=30.0, help="give up after this long")
    ap.add_argument("--every", type=float, default=0.5, help="print period, seconds")
    args = ap.parse_args()
    if not (args.seconds > 0 and args.every > 0):
        print("--seconds and --every must be > 0", file=sys.stderr)
        return 2
    try:
        run = Run(args.run_id)
        brief = None
        t0 = time.monotonic()
        while brief is None:
            brief = run.latest("brief")
            if time.monotonic() - t0 > args.seconds:
                print(f"no task brief on run {args.run_id} within {args.seconds} s", file=sys.stderr)
                return 1
            time.sleep(0.02)
        robots = int(brief.robots)
        print(f"run {args.run_id}: {robots} robots, {len(brief.rooms.items())} rooms, horizon {brief.horizon}, "
              f"clock {wire.ClockMode(brief.clock).name.lower()}", flush=True)
        frames, status, last_print = 0, None, 0.0
        poses = {}
        while time.monotonic() - t0 < args.seconds:
            for r in range(robots):
                for f in run.drain("{robot}/sensor", robot=r):
                    frames += 1
                    poses[r] = f
            for s in run.drain("status"):
                status = s
            now = time.monotonic()
            if now - last_print >= args.every or (status is not None and status.done):
                last_print = now
                parts = [f"robot{r} ({f.pose.x:6.2f}, {f.pose.y:6.2f}) room {f.room}" for r, f in sorted(poses.items())]
                line = " | ".join(parts)
                if status is not None:
                    line += f" || tick {status.header.tick} goals {status.satisfied}/{status.total} done {status.done}"
                print(line, flush=True)
            if status is not None and status.done:
                print(f"episode over: {status.satisfied}/{status.total} goal units, {frames} frames seen", flush=True)
                return 0
            time.sleep(0.005)
        if frames and status is not None:
            return 0
        print(f"nothing arrived within {args.seconds} s (frames {frames}, status {'yes' if status else 'no'})",
              file=sys.stderr)
        return 1
    except ClientError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
