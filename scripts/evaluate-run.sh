#!/usr/bin/env bash
# Evaluates a trained run on the same 30 seeded test games as every baseline: the trained policy,
# the same games paired with communication off (each metric's difference with a 95 % CI), at the
# run's size and at N=100 (the paper's transfer test), against the untrained network, random
# actions, staying still and the scripted ceiling. Writes one JSON table per row next to the
# run and draws the curves.
# Usage: scripts/evaluate-run.sh RUN_DIR [ATOC_BINARY]
set -euo pipefail
run=${1:?usage: $0 RUN_DIR [ATOC_BINARY]}
atoc=${2:-target/release/atoc}
cfg="$run/config.toml"
"$atoc" eval --checkpoint "$run" --episodes 30 --paired --json "$run/eval-trained-paired.json"
"$atoc" eval --checkpoint "$run" --episodes 30 --paired --agents 100 --json "$run/eval-trained-paired-n100.json"
for policy in untrained random still scripted; do
    "$atoc" eval --config "$cfg" --policy "$policy" --episodes 30 --json "$run/eval-$policy.json"
done
"$atoc" plot "$run"
