#!/usr/bin/env bash
# The floors and the ceiling of every table: still, random and scripted policies (no training)
# on the same 30 seeded test games as the trained rows, at the paper's sizes (navigation N = 50
# and its N = 100 transfer, pushball N = 50, predator-prey 60 v 20) and in the small preset (10
# agents; predator-prey 10 predators v 20 prey), as scripts/reproduce.sh sizes them.
# Writes one JSON table per row into OUT (default results/ceilings) and prints a markdown table.
#
# Usage: scripts/ceilings.sh [ATOC_BINARY] [OUT]
set -euo pipefail
atoc=${1:-target/release/atoc}
out=${2:-results/ceilings}
mkdir -p "$out"
ev() { "$atoc" eval --episodes 30 --eval-seed 1000 "$@"; }
rows=(
  "navigation-n50|--preset paper --scenario navigation"
  "navigation-n100|--preset paper --scenario navigation --agents 100"
  "pushball-n50|--preset paper --scenario pushball"
  "predator_prey-60v20|--preset paper --scenario predator_prey"
  "navigation-small|--preset small --scenario navigation --agents 10"
  "pushball-small|--preset small --scenario pushball --agents 10"
  "predator_prey-small|--preset small --scenario predator_prey --agents 10"
)
for row in "${rows[@]}"; do
  name=${row%%|*}
  read -r -a args <<< "${row#*|}"
  for policy in still random scripted; do
    ev "${args[@]}" --policy "$policy" --json "$out/$name-$policy.json" > /dev/null
  done
  echo "== $name"
  python3 - "$out" "$name" <<'PY'
import json, sys
out, name = sys.argv[1], sys.argv[2]
tables = {p: json.load(open(f"{out}/{name}-{p}.json")) for p in ("still", "random", "scripted")}
metrics = sorted(k for k in tables["scripted"] if isinstance(tables["scripted"][k], dict))
print("| policy | " + " | ".join(metrics) + " |")
print("|---|" + "---:|" * len(metrics))
for p, t in tables.items():
    print(f"| {p} | " + " | ".join(f"{t[m]['mean']:.3f} ± {t[m]['std']:.3f}" for m in metrics) + " |")
PY
done
