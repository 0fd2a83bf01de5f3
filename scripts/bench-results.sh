#!/usr/bin/env bash
# Reproduces bench/RESULTS.md: both suites, every planner mode, 2-5 robots,
# 5 trials, heuristic reasoner, lockstep. Takes ~30-40 min on 2 cores.
#
#   scripts/bench-results.sh [--trials N] [--robots 2,3,4,5] [--out out/results]
set -euo pipefail
cd "$(dirname "$0")/.."
TRIALS=5
ROBOTS=2,3,4,5
OUT=out/results
while [[ $# -gt 0 ]]; do
  case "$1" in
    --trials) TRIALS="$2"; shift 2 ;;
    --robots) ROBOTS="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
PLANNERS=elhplan,stepwise,no-intention,single-action-refine,no-proactive
cargo build --release -p sim -p agent-runtime -p harness
mkdir -p "$OUT"
BIN=target/release/elhplan

# The speed goal: the whole transport suite, 5 trials, 2 robots, one planner.
start=$(date +%s.%N)
$BIN bench --suite transport --planner elhplan --robots 2 --trials "$TRIALS" --timeout-s 120 --out "$OUT/speed" > "$OUT/speed.log" 2>&1 || true
end=$(date +%s.%N)
SPEED=$(echo "$end - $start" | bc)

for suite in transport household; do
  $BIN bench --suite $suite --planner $PLANNERS --robots "$ROBOTS" --trials "$TRIALS" --timeout-s 120 --out "$OUT/$suite"
done

{
  echo "# Benchmark results"
  echo
  echo "Made by \`scripts/bench-results.sh --trials $TRIALS --robots $ROBOTS\` on $(date -u +%Y-%m-%d)"
  echo "($(nproc) cores, $(git rev-parse --short HEAD)); heuristic reasoner, lockstep clock,"
  echo "tokens estimated with o200k as the rendered prompt and answer would cost."
  echo
  echo "Speed: the whole transport suite (24 tasks x $TRIALS trials, 2 robots, elhplan) took $(printf "%.1f" "$SPEED") s wall"
  echo "(\`elhplan bench --suite transport --planner elhplan --robots 2 --trials $TRIALS\`)."
  echo
  echo "## Goals"
  echo
  python3 - "$OUT" <<'PY'
import json, sys, statistics as st
out = sys.argv[1]
def load(suite):
    rows = [json.loads(l) for l in open(f"{out}/{suite}/results.jsonl") if l.strip()]
    return [r for r in rows if not r.get("error")]
def mean(rows, key, planner, robots):
    v = [r[key] if key != "tc" else r["tc"]["total"] for r in rows if r["planner"] == planner and r["robots"] == robots]
    return st.mean(v) if v else float("nan")
for suite in ["transport", "household"]:
    rows = load(suite)
    robots = sorted({r["robots"] for r in rows})
    lo, hi = robots[0], robots[-1]
    e, s = mean(rows, "tc", "elhplan", lo), mean(rows, "tc", "stepwise", lo)
    print(f"* {suite}, {lo} robots: TC elhplan / stepwise = {e/s:.2f} (goal <= 0.30); "
          f"TR {mean(rows,'tr','elhplan',lo):.3f} vs {mean(rows,'tr','stepwise',lo):.3f}; "
          f"SS {mean(rows,'ss','elhplan',lo):.0f} vs {mean(rows,'ss','stepwise',lo):.0f}")
    print(f"* {suite}: TC elhplan {hi} robots / {lo} robots = {mean(rows,'tc','elhplan',hi)/mean(rows,'tc','elhplan',lo):.2f} (goal <= 2.0)")
PY
  echo
  for suite in transport household; do
    sed 's/^## /## /' "$OUT/$suite/summary.md"
    echo
    echo "Figures: \`$OUT/$suite/figures/\` (stages.svg, scaling.svg, ablation.svg, trajectories-*.svg)."
    echo
  done
} > bench/RESULTS.md
mkdir -p bench/figures
for suite in transport household; do
  for f in stages scaling ablation; do
    cp "$OUT/$suite/figures/$f.svg" "bench/figures/$suite-$f.svg" 2>/dev/null || true
  done
  for t in "$OUT/$suite/figures/"trajectories-*.svg; do
    [[ -f "$t" ]] && cp "$t" "bench/figures/$suite-$(basename "$t")"
  done
done
echo "wrote bench/RESULTS.md"
