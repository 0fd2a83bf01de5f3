#!/usr/bin/env bash
# Robots on ROS 2, with no ROS installation and no simulator: a fake fleet
# written on Eclipse Cyclone DDS from PyPI (clients/ros2-fleet, not Rust and
# not ours) drives the robots of a site file; elhplan-ros2 serves them to the
# unchanged agents and coordinator over the run's bus. Exits 0 when the
# fleet's own ground truth says the site's goal is met.
#
#   scripts/ros2-demo.sh [--release] [--site FILE] [--speedup F] [--fault KIND:ROBOT@S ...]
#                        [--stall-agent-at S] [--estop-at S] [--estop-on-skill] [--second-provider]
#                        [--nav2]
#
# --stall-agent-at S stops robot 0's agent (SIGSTOP) for 1 s, S wall seconds
# after robot 0 first moves (with --nav2: after robot 0 is given a goal at
# least 0.6 m away; a first waypoint a few cm off is done before S has
# passed), and only while robot 0 is driven, else at its next move;
# --estop-at S engages the operator stop for 1.5 s,
# S seconds after that first move.
# --estop-on-skill engages it the moment the fleet accepts robot 0's first
# skill goal, with skills of 6 simulated seconds, so the stop meets a skill
# under way, which elhplan-ros2 must cancel (FLEET cancel, skills_cancelled).
# They print the moment (STALL_AT / ESTOP_AT, epoch seconds) and make the
# fleet print each cmd_vel change between moving and zero, so the time from
# a stale command or a stop to a zero twist on the wire can be read off.
# --nav2 runs the robots as Nav2 robots: the agents send waypoints
# (`--motion waypoint`), elhplan-ros2 turns them into navigate_to_pose goals
# (`--waypoints nav2`), the fleet's own navigation drives; a stall or a stop
# cancels the goal (FLEET navcancel).
# --second-provider starts a second elhplan-ros2 on the same site once the
# first is up, which must refuse (SECOND_PROVIDER rc=...).
#
# Network: everything runs in a network namespace of its own (`unshare -rn`)
# whose only interface is loopback, so no DDS discovery or data can leave
# the machine; ROS_DOMAIN_ID is picked per run. Needs a python with
# `cyclonedds` (ELHPLAN_PYTHON_DDS, else python3).
set -euo pipefail
SELF=$(realpath "$0")
cd "$(dirname "$0")/.."
[[ "${ELHPLAN_IN_NETNS:-}" == 1 ]] || exec scripts/loopback-netns.sh "$SELF" "$@"

PROFILE=debug
SITE=sites/example/site.json
SPEEDUP=4
FAULTS=()
STALL_AT=""
ESTOP_AT=""
ESTOP_ON_SKILL=""
SECOND=""
NAV2=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --stall-agent-at) STALL_AT="$2"; shift 2 ;;
    --estop-at) ESTOP_AT="$2"; shift 2 ;;
    --estop-on-skill) ESTOP_ON_SKILL=1; shift ;;
    --second-provider) SECOND=1; shift ;;
    --nav2) NAV2=1; shift ;;
    --release) PROFILE=release; shift ;;
    --site) SITE="$2"; shift 2 ;;
    --speedup) SPEEDUP="$2"; shift 2 ;;
    --fault) FAULTS+=(--fault "$2"); shift 2 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
BIN="${ELHPLAN_BIN_DIR:-target/$PROFILE}"
if [[ -z "${ELHPLAN_NO_BUILD:-}" ]]; then
  FLAG=()
  [[ $PROFILE == release ]] && FLAG=(--release)
  cargo build -q "${FLAG[@]}" -p elhplan-ros2 -p agent-runtime -p harness
fi
PY="${ELHPLAN_PYTHON_DDS:-python3}"
export ROS_DISTRO=jazzy  # what ros2-client was built for; silences its warning
export ROS_DOMAIN_ID=$(( ($$ % 200) + 10 ))
export CYCLONEDDS_URI='<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="lo" multicast="true"/></Interfaces></General></Domain></CycloneDDS>'
RUN="ros2-demo-$$"
DIR=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [[ -n "${ELHPLAN_KEEP_LOGS:-}" ]] && { echo "logs in $DIR"; return; }
  rm -rf "$DIR"
}
trap cleanup EXIT
STAGE=starting
ROS2=""
# What the run shows so far: at its end, and when stopped from outside
# (SIGTERM/SIGINT: a caller's timeout), so a run that never ends still says
# how far it got.
report() {
  echo "== fleet (Cyclone DDS, its own ground truth)"
  grep '^FLEET' "$DIR/fleet.out" || cat "$DIR/fleet.out"
  echo "== elhplan-ros2"
  grep '^ROS2' "$DIR/ros2.out" || true
  echo "ROS2_EXIT ${ROS2_RC:-none}"
  # the provider's own warnings (DDS libraries' lines counted, not shown)
  sed 's/\x1b\[[0-9;]*m//g' "$DIR/ros2.log" | grep -E 'WARN|ERROR' | grep -v 'rustdds::\|ros2_client::' | head -60 || true
  echo "DDS_LIBRARY_LOG_LINES $(grep -cE 'rustdds::|ros2_client::' "$DIR/ros2.log" || true)"
  [[ -n "${ELHPLAN_KEEP_LOGS:-}" ]] && cp -r "$DIR" "${ELHPLAN_KEEP_LOGS}" 2>/dev/null
  return 0
}
interrupted() {
  echo "DEMO_INTERRUPTED before the goal was met (stage: $STAGE)"
  for f in coord agent0 agent1; do
    [[ -s "$DIR/$f.log" ]] && { echo "== $f.log (last lines)"; tail -5 "$DIR/$f.log"; }
  done
  report
  exit 124
}
# set before anything starts, so a stall anywhere still reports its stage
trap interrupted TERM INT
ROBOTS=$("$PY" -c 'import json,sys; print(len(json.load(open(sys.argv[1]))["robots"]))' "$SITE")

LOGCMD=()
[[ -n "$STALL_AT$ESTOP_AT$ESTOP_ON_SKILL" ]] && LOGCMD=(--log-cmd)
[[ -n "$ESTOP_ON_SKILL" ]] && LOGCMD+=(--skill-s 6)
PROVIDER_ARGS=()
AGENT_ARGS=()
[[ -n "$NAV2" ]] && { PROVIDER_ARGS=(--waypoints nav2); AGENT_ARGS=(--motion waypoint); }
STAGE=fleet
PYTHONPATH=clients/ros2-fleet "$PY" clients/ros2-fleet/fake_fleet.py "$SITE" --speedup "$SPEEDUP" "${FAULTS[@]}" "${LOGCMD[@]}" > "$DIR/fleet.out" 2>&1 &
FLEET=$!
PIDS+=($FLEET)
"$BIN/elhplan-ros2" --run-id "$RUN" --site "$SITE" --speedup "$SPEEDUP" "${PROVIDER_ARGS[@]}" > "$DIR/ros2.out" 2> "$DIR/ros2.log" &
ROS2=$!
PIDS+=($ROS2)
STAGE="provider up"
for _ in $(seq 100); do grep -q '^READY' "$DIR/ros2.out" 2>/dev/null && break; sleep 0.1; done
if [[ -n "$SECOND" ]]; then
  STAGE="second provider"
  set +e
  timeout 20 "$BIN/elhplan-ros2" --run-id "$RUN-second" --site "$SITE" --speedup "$SPEEDUP" "${PROVIDER_ARGS[@]}" > /dev/null 2> "$DIR/second.log"
  echo "SECOND_PROVIDER rc=$?"
  set -e
  grep -o 'Error: .*\|already has.*' "$DIR/second.log" | head -2 || true
fi
STAGE=coordinator
"$BIN/elhplan" coordinate --run-id "$RUN" --clock realtime > "$DIR/coord.out" 2> "$DIR/coord.log" &
PIDS+=($!)
sleep 1
STAGE=agents
AGENTS=()
for r in $(seq 0 $((ROBOTS - 1))); do
  "$BIN/elhplan-agent" --run-id "$RUN" --robot "$r" --clock realtime --rt-priority 0 --site "$SITE" "${AGENT_ARGS[@]}" > "$DIR/agent$r.out" 2> "$DIR/agent$r.log" &
  PIDS+=($!)
  AGENTS+=($!)
done
now() { date +%s.%N; }
first_move() {
  for _ in $(seq 600); do grep -qE '^FLEET (cmd robot0 move|nav robot0)' "$DIR/fleet.out" 2>/dev/null && return; sleep 0.05; done
}
# a navigate_to_pose goal of robot 0's with at least 0.6 m to go (FLEET nav
# NS T X Y TO_GO): 0.6 s of wall time at the fleet's 0.5 m/s and speed-up 2
first_long_nav() {
  for _ in $(seq 600); do
    awk '$1 == "FLEET" && $2 == "nav" && $3 == "robot0" && $7 + 0 >= 0.6 { found = 1 } END { exit !found }' \
      "$DIR/fleet.out" 2>/dev/null && return
    sleep 0.05
  done
}
stall_trigger() { if [[ -n "$NAV2" ]]; then first_long_nav; else first_move; fi; }
# whether robot 0 is being driven by the fleet's last word on it: a moving
# cmd_vel or a navigate_to_pose goal under way
robot0_driven() {
  awk '$1 == "FLEET" && $3 == "robot0" {
         if ($2 == "nav" || ($2 == "cmd" && $4 == "move")) m = 1
         else if ($2 == "navcancel" || ($2 == "cmd" && $4 == "zero")) m = 0
       } END { exit !m }' "$DIR/fleet.out" 2>/dev/null
}
if [[ -n "$STALL_AT" ]]; then
  # the stall meets robot 0 driven (what the tests measure from): if the
  # move the trigger saw has ended by then, it waits for the next one
  ( stall_trigger; sleep "$STALL_AT"
    for _ in $(seq 1000); do robot0_driven && break; sleep 0.01; done
    echo "STALL_AT $(now)"; kill -STOP "${AGENTS[0]}"; sleep 1; kill -CONT "${AGENTS[0]}" ) &
  PIDS+=($!)
fi
first_goal() {
  for _ in $(seq 1200); do grep -q '^FLEET goal robot0' "$DIR/fleet.out" 2>/dev/null && return; sleep 0.05; done
}
if [[ -n "$ESTOP_ON_SKILL" ]]; then
  ( first_goal; echo "ESTOP_AT $(now)"
    "$BIN/elhplan" estop --run-id "$RUN" --reason test | { read -r _; echo "ESTOP_SENT $(now)"; cat > /dev/null; }
    sleep 1.5; "$BIN/elhplan" estop --run-id "$RUN" --resume > /dev/null ) &
  PIDS+=($!)
fi
if [[ -n "$ESTOP_AT" ]]; then
  # ESTOP_SENT: when `elhplan estop` says it sent the stop (its first line)
  ( first_move; sleep "$ESTOP_AT"; echo "ESTOP_AT $(now)"
    "$BIN/elhplan" estop --run-id "$RUN" --reason test | { read -r _; echo "ESTOP_SENT $(now)"; cat > /dev/null; }
    sleep 1.5; "$BIN/elhplan" estop --run-id "$RUN" --resume > /dev/null ) &
  PIDS+=($!)
fi
STAGE="episode (waiting for the fleet)"
set +e
wait "$FLEET"
FLEET_RC=$?
trap - TERM INT
# the provider ends by itself once the fleet's truth says done; a fleet that
# died leaves it holding the robots still until stopped
for _ in $(seq 50); do kill -0 "$ROS2" 2>/dev/null || break; sleep 0.1; done
kill -TERM "$ROS2" 2>/dev/null
wait "$ROS2"
ROS2_RC=$?
set -e
report
exit $FLEET_RC
