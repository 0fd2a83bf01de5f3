#!/usr/bin/env bash
# Beyond one host, on one machine: a robot "host" (bus domain `robots`:
# the simulator and the agents) and a planner "host" (bus domain
# `planner`: the coordinator), joined only by two elhplan-zenoh relays over
# TLS with client certificates made for this run. Exits 0 when the episode
# completes, printing the coordinator's summary and both relays' counts.
#
#   scripts/two-hosts-demo.sh [--robots N] [--suite household|transport]
#                             [--index I] [--clock lockstep|realtime] [--release]
#                             [--timeout-s S]
#
# On failure the logs stay in the folder it names.
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOTS=2
SUITE=household
INDEX=0
CLOCK=lockstep
PROFILE=debug
TIMEOUT_S=300
while [[ $# -gt 0 ]]; do
  case "$1" in
    --robots) ROBOTS="$2"; shift 2 ;;
    --suite) SUITE="$2"; shift 2 ;;
    --index) INDEX="$2"; shift 2 ;;
    --clock) CLOCK="$2"; shift 2 ;;
    --release) PROFILE=release; shift ;;
    --timeout-s) TIMEOUT_S="$2"; shift 2 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
FLAG=()
[[ $PROFILE == release ]] && FLAG=(--release)
cargo build "${FLAG[@]}" -p elhplan-zenoh -p sim -p agent-runtime -p coordinator
BIN=target/$PROFILE
RUN="twohosts-$$"
DIR=$(mktemp -d)
PIDS=()
OK=0
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  if [[ $OK == 1 ]]; then rm -rf "$DIR"; else echo "logs kept in $DIR" >&2; fi
}
trap cleanup EXIT
# Fails with the logs' last lines instead of waiting forever.
fail() {
  echo "$1" >&2
  for f in "$DIR"/*.log; do echo "== $f" >&2; grep -v Gossip "$f" | tail -5 >&2; done
  exit 1
}

"$BIN/elhplan-zenoh-certs" "$DIR/certs" robots planner > /dev/null
PORT=$((20000 + $$ % 20000))
LAST=$((ROBOTS - 1))
tls() { echo --tls-ca "$DIR/certs/ca.pem" --tls-cert "$DIR/certs/$1.pem" --tls-key "$DIR/certs/$1.key" --peer-name "$2"; }
# shellcheck disable=SC2046
ELHPLAN_BUS_DOMAIN=robots "$BIN/elhplan-zenoh" --run-id "$RUN" --side robots --robots "0-$LAST" \
  --listen "quic/127.0.0.1:$PORT" $(tls robots planner) > "$DIR/relay-robots.out" 2> "$DIR/relay-robots.log" &
PIDS+=($!); RELAY_A=$!
# shellcheck disable=SC2046
ELHPLAN_BUS_DOMAIN=planner "$BIN/elhplan-zenoh" --run-id "$RUN" --side planner --robots "0-$LAST" \
  --connect "quic/127.0.0.1:$PORT" $(tls planner robots) > "$DIR/relay-planner.out" 2> "$DIR/relay-planner.log" &
PIDS+=($!); RELAY_B=$!
# the run starts once each relay hears the other (what crosses before is dropped)
for _ in $(seq 400); do
  grep -q '^LINKED' "$DIR/relay-planner.out" 2>/dev/null && grep -q '^LINKED' "$DIR/relay-robots.out" 2>/dev/null && break
  sleep 0.05
done
grep -q '^LINKED' "$DIR/relay-planner.out" && grep -q '^LINKED' "$DIR/relay-robots.out" || fail "the relays did not link within 20 s"

ELHPLAN_BUS_DOMAIN=planner "$BIN/elhplan-coordinator" --run-id "$RUN" --clock "$CLOCK" > "$DIR/coord.out" 2> "$DIR/coord.log" &
PIDS+=($!); COORD=$!
ELHPLAN_BUS_DOMAIN=robots "$BIN/elhplan-sim" --run-id "$RUN" --robots "$ROBOTS" --clock "$CLOCK" \
  --suite "$SUITE" --index "$INDEX" --grace-ms 50 --metrics "$DIR/sim-metrics.json" > /dev/null 2> "$DIR/sim.log" &
PIDS+=($!); SIM=$!
sleep 0.3
for r in $(seq 0 "$LAST"); do
  ELHPLAN_BUS_DOMAIN=robots "$BIN/elhplan-agent" --run-id "$RUN" --robot "$r" --clock "$CLOCK" > /dev/null 2> "$DIR/agent$r.log" &
  PIDS+=($!)
done

for _ in $(seq $((TIMEOUT_S * 10))); do kill -0 "$SIM" 2>/dev/null || break; sleep 0.1; done
kill -0 "$SIM" 2>/dev/null && fail "the episode did not end within $TIMEOUT_S s"
wait "$SIM" || fail "the simulator failed"
wait "$COORD" || fail "the coordinator failed"
wait "$RELAY_A" "$RELAY_B" || true
echo "== coordinator (planner host)"
cat "$DIR/coord.out"
echo "== simulator (robot host)"
cat "$DIR/sim-metrics.json"; echo
echo "== relays"
echo "robots:  $(sed -n 's/^RELAY //p' "$DIR/relay-robots.out" | tail -1)"
echo "planner: $(sed -n 's/^RELAY //p' "$DIR/relay-planner.out" | tail -1)"
grep -q '^episode done' "$DIR/coord.out" || fail "the coordinator did not report the episode done"
OK=1
