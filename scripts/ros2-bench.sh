#!/usr/bin/env bash
# The ROS 2 hop's latency, both ways, and the provider's CPU: ros2-hop-bench
# (a Rust DDS peer that is robot 0's driver and its agent at once) around
# the release elhplan-ros2, in a loopback-only network namespace.
#
#   scripts/ros2-bench.sh [--samples N]
set -euo pipefail
SELF=$(realpath "$0")
cd "$(dirname "$0")/.."
[[ "${ELHPLAN_IN_NETNS:-}" == 1 ]] || exec scripts/loopback-netns.sh "$SELF" "$@"
[[ -n "${ELHPLAN_NO_BUILD:-}" ]] || cargo build -q --release -p elhplan-ros2
export ROS_DISTRO=jazzy
target/release/ros2-hop-bench --provider target/release/elhplan-ros2 \
  --site sites/example/site.json --domain $(( ($$ % 200) + 10 )) "$@"
