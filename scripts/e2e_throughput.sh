#!/bin/bash
# End-to-end throughput of one `atoc` binary: a paper-preset N=50 run for MIN minutes, then the
# CPU time of every process it started, sampled 20 s before the end.
# usage: scripts/e2e_throughput.sh BIN NAME MIN   (BIN: an `atoc` binary; writes runs/NAME*)
set -u
BIN=$1; NAME=$2; MIN=$3
mkdir -p runs && cd runs && rm -rf "$NAME"
"$BIN" train --run-dir "$NAME" --max-minutes "$MIN" --port 0 --seed 1 --no-progress > "$NAME.log" 2>&1 &
P=$!
sleep $((MIN * 60 - 20))
ps -eo pid,etimes,times,args | grep -E "(learner|actor) " | grep -v grep > "$NAME.ps"
cat /proc/loadavg >> "$NAME.ps"
wait $P
python3 - "$NAME" <<'PY'
import json, sys, statistics
name = sys.argv[1]
rows = [json.loads(l) for l in open(f"{name}/metrics.jsonl") if '"interval"' in l]
ups = [r["updates_per_s"] for r in rows if r["updates_per_s"] > 0]
oh = [r["overhead_share"] for r in rows if r["updates_per_s"] > 0]
wait = [r["actors_waiting"] for r in rows if r.get("actors_waiting") is not None]
print(f"{name}: intervals {len(rows)}, updates {rows[-1]['updates'] if rows else 0}, "
      f"updates/s median {statistics.median(ups):.3f} (after warm-up, {len(ups)} intervals), "
      f"overhead median {statistics.median(oh):.4f} max {max(oh):.4f}, "
      f"agent_steps/s mean {statistics.mean(r['agent_steps_per_s'] for r in rows):.0f}, "
      f"actors waiting {statistics.mean(wait) if wait else float('nan'):.3f} of statuses")
for l in open(f"{name}.ps"):
    print("  ", l.rstrip()[:160])
PY
