#!/usr/bin/env bash
# Team-size measurements: the simulator's full tick with 16 robots, the
# coordinator's time per tick and per reasoner request in a 16-robot
# lockstep episode, and the agents' loop timing and CPU in a 16-robot
# realtime episode (16 agents spinning at 100 Hz do not fit 2 cores: the
# numbers say so rather than hide it).
#
#   scripts/measure-team.sh [--robots 16] [--out out/team]
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOTS=16
OUT=out/team
while [[ $# -gt 0 ]]; do
  case "$1" in
    --robots) ROBOTS="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    *) echo "unknown argument: $1" >&2; exit 2 ;;
  esac
done
mkdir -p "$OUT"
cargo build --release -p harness -p sim -p agent-runtime
BIN=target/release/elhplan
export ELHPLAN_NO_BUILD=1

echo "== simulator full tick (sim_bench)"
cargo bench -p sim --bench sim_bench 2>/dev/null | grep -E "full tick|physics step" | tee "$OUT/sim_bench.txt"

echo "== lockstep episode, $ROBOTS robots, in-process"
$BIN run --suite transport --index 0 --robots "$ROBOTS" --runner in-process --quiet --out "$OUT/lockstep" > "$OUT/lockstep.txt"
python3 - "$OUT/lockstep/metrics.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
t, c = m["coordinator-tick"], m["reasoner-call"]
print(f"TR {m['tr']:.3f} SS {m['ss']} calls {m['calls']} wall {m['wall-s']:.1f} s")
print(f"coordinator per tick: p50 {t['p50-us']:.0f} us, p99 {t['p99-us']:.0f} us, max {t['max-us']:.0f} us over {t['samples']} ticks")
print(f"reasoner request (heuristic): p50 {c['p50-us']:.0f} us, p99 {c['p99-us']:.0f} us over {c['samples']} calls")
PY

echo "== realtime episode, $ROBOTS agents at 100 Hz, processes"
$BIN run --suite transport --index 0 --robots "$ROBOTS" --clock realtime --speedup 2 --timeout-s 400 --quiet --out "$OUT/realtime" > "$OUT/realtime.txt" || true
python3 - "$OUT/realtime" "$ROBOTS" <<'PY'
import re, sys, pathlib, statistics
d, n = pathlib.Path(sys.argv[1]), int(sys.argv[2])
rows = []
for r in range(n):
    text = (d / f"agent{r}.log").read_text(errors="replace") if (d / f"agent{r}.log").exists() else ""
    text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    m = re.search(r"period_p50_us=([\d.]+) period_p99_us=([\d.]+) period_max_us=([\d.]+) overruns=(\d+) iterations=(\d+) cpu_s=([\d.]+)", text)
    if m:
        rows.append(tuple(float(x) for x in m.groups()))
if not rows:
    print("no agent timing found (see the agent logs)"); sys.exit(0)
p99 = [x[1] for x in rows]; over = [x[3] for x in rows]; it = [x[4] for x in rows]; cpu = [x[5] for x in rows]
print(f"agents reporting: {len(rows)}/{n}")
print(f"period error p99 per agent: median {statistics.median(p99):.0f} us, worst {max(p99):.0f} us")
print(f"overruns: total {int(sum(over))} of {int(sum(it))} iterations")
print(f"CPU per agent: median {statistics.median(cpu):.2f} s, total {sum(cpu):.1f} s")
PY
grep -E "^(TR|SS)|TR " "$OUT/realtime.txt" | head -3 || true
