#!/usr/bin/env bash
# Runs a command in a network namespace of its own whose only interface is
# loopback (multicast on), so DDS discovery and data cannot leave the
# machine whatever the DDS implementation does. Used by ros2-demo.sh and
# ros2-bench.sh.
#
#   scripts/loopback-netns.sh CMD [ARGS...]
set -euo pipefail
if [[ "${ELHPLAN_IN_NETNS:-}" != 1 ]]; then
  command -v unshare >/dev/null || { echo "loopback-netns: needs unshare (util-linux)" >&2; exit 2; }
  ELHPLAN_IN_NETNS=1 exec unshare --net --map-root-user "$0" "$@"
fi
PATH="$PATH:/usr/sbin:/sbin"
ip link set lo up
ip link set lo multicast on
if [[ $(ip -o link show | grep -vc ': lo:') -ne 0 ]]; then
  echo "loopback-netns: the namespace has an interface besides lo; refusing to run $1" >&2
  exit 2
fi
exec "$@"
