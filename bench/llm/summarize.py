#!/usr/bin/env python3
"""Summarises LLM episodes from their folders (exchanges.jsonl + metrics.json).

    python3 bench/llm/summarize.py LABEL=DIR [LABEL=DIR ...]

Per episode: answers (requests that ended, cancelled ones left out); JSON
valid (first answer of the right shape); usable first try (no repair, no
fallback); feasible first try (usable first try and every robot's first
action feasible now, by the recorder's check against the request's state);
repairs; fallbacks; wait-only answers among the LLM's own; tokens and the
cached share of prompt tokens; TR/SS from metrics.json (or the simulator's
partial numbers when the episode did not finish in time).
"""
import json
import os
import sys


def load(d):
    ex = []
    with open(os.path.join(d, "exchanges.jsonl")) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            v = json.loads(line)
            if v.get("kind") == "exchange":
                ex.append(v)
    m = {}
    p = os.path.join(d, "metrics.json")
    if os.path.exists(p):
        with open(p) as f:
            m = json.load(f)
    return ex, m


def pct(a, b):
    return "-" if b == 0 else f"{100.0 * a / b:.0f} %"


def row(label, d):
    ex, m = load(d)
    done = [e for e in ex if e["outcome"] != "cancelled"]
    n = len(done)
    notes = [e.get("answer", {}).get("notes", {}) for e in done]
    valid = sum(1 for x in notes if x.get("json_valid") or x.get("json-valid"))
    first = [e for e in done if e["outcome"] == "answered"]
    feasible = [e for e in first if all(e.get("check", {}).get("first-feasible", [False]))]
    repaired = sum(1 for x in notes if x.get("repaired"))
    fell = sum(1 for e in done if e["outcome"] in ("fell-back", "error"))
    own = [e for e in done if e["outcome"] in ("answered", "repaired")]
    wait_only = sum(1 for e in own if e.get("check", {}).get("wait-only"))
    pt = sum(e.get("answer", {}).get("usage", {}).get("prompt_tokens", 0) for e in done)
    ct = sum(e.get("answer", {}).get("usage", {}).get("completion_tokens", 0) for e in done)
    cached = sum(e.get("answer", {}).get("usage", {}).get("cached_prompt_tokens", 0) for e in done)
    lat = [e.get("answer", {}).get("latency-ms", 0) / 1e3 for e in done]
    tr = m.get("tr")
    ss = m.get("ss")
    fin = m.get("finished")
    err = m.get("error")
    return {
        "label": label,
        "answers": n,
        "json_valid": pct(valid, n),
        "usable_first_try": pct(len(first), n),
        "feasible_first_try": pct(len(feasible), n),
        "repairs": repaired,
        "fallbacks": f"{fell} ({pct(fell, n)})",
        "wait_only_of_own": f"{wait_only}/{len(own)}",
        "prompt_tokens": pt,
        "completion_tokens": ct,
        "cached_share": pct(cached, pt),
        "mean_call_s": round(sum(lat) / len(lat), 1) if lat else None,
        "TR": tr,
        "SS": ss,
        "finished": fin,
        "served_model": (m.get("provenance") or {}).get("served-model"),
        "error": (err or "")[:80] or None,
    }


def main():
    rows = [row(*a.split("=", 1)) for a in sys.argv[1:]]
    keys = list(rows[0].keys()) if rows else []
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(str(r[k]) for k in keys) + " |")


if __name__ == "__main__":
    main()
