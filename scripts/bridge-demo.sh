#!/usr/bin/env bash
# The HAL as a product, with no simulator anywhere: the example firmware (a
# kinematic fake robot) behind elhplan-bridge, the coordinator and one agent.
# Exits 0 when the firmware reports the goal met, printing its metrics and
# the bridge's counters.
#
#   scripts/bridge-demo.sh [--serial] [--speedup F] [--release]
set -euo pipefail
cd "$(dirname "$0")/.."
TRANSPORT=udp
SPEEDUP=4
PROFILE=debug
while [[ $# -gt 0 ]]; do
  case "$1" in
    --serial) TRANSPORT=serial; shift ;;
    --speedup) SPEEDUP="$2"; shift 2 ;;
    --release) PROFILE=release; shift ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
FLAG=()
[[ $PROFILE == release ]] && FLAG=(--release)
cargo build "${FLAG[@]}" -p elhplan-bridge -p elhplan-fake-firmware -p agent-runtime -p harness
BIN=target/$PROFILE
RUN="bridge-demo-$$"
DIR=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  rm -rf "$DIR"
}
trap cleanup EXIT

PORT=$((20000 + $$ % 20000))
if [[ $TRANSPORT == serial ]]; then
  "$BIN/elhplan-fake-firmware" --serial-pty --brief-out "$DIR/brief.json" --speedup "$SPEEDUP" > "$DIR/fw.out" &
  PIDS+=($!)
  for _ in $(seq 100); do grep -q '^SERIAL ' "$DIR/fw.out" 2>/dev/null && break; sleep 0.1; done
  LINK=(--serial "$(sed -n 's/^SERIAL //p' "$DIR/fw.out")")
else
  "$BIN/elhplan-fake-firmware" --udp "127.0.0.1:$PORT" --brief-out "$DIR/brief.json" --speedup "$SPEEDUP" > "$DIR/fw.out" &
  PIDS+=($!)
  for _ in $(seq 100); do [[ -s $DIR/brief.json ]] && break; sleep 0.1; done
  LINK=(--udp-listen "127.0.0.1:$PORT")
fi
FW=${PIDS[0]}
"$BIN/elhplan-bridge" --run-id "$RUN" --brief "$DIR/brief.json" "${LINK[@]}" > "$DIR/bridge.out" &
PIDS+=($!)
BRIDGE=$!
"$BIN/elhplan" coordinate --run-id "$RUN" --clock realtime > "$DIR/coord.out" &
PIDS+=($!)
sleep 1
"$BIN/elhplan-agent" --run-id "$RUN" --robot 0 --clock realtime --rt-priority 0 &
PIDS+=($!)

wait "$FW"
wait "$BRIDGE" || true
echo "== firmware (the far side's own ground truth)"
sed -n 's/^METRICS //p' "$DIR/fw.out"
echo "== bridge"
sed -n 's/^BRIDGE //p' "$DIR/bridge.out"
grep -q '"goal_met":true' "$DIR/fw.out"
