#!/usr/bin/env bash
# Evaluates a trained run against the untrained network and a random policy on the same 30 seeded
# test games, writes one JSON table per policy next to the run, and draws the learning curves.
# Usage: scripts/evaluate-run.sh RUN_DIR [ATOC_BINARY]
set -euo pipefail
run=${1:?usage: $0 RUN_DIR [ATOC_BINARY]}
atoc=${2:-target/release/atoc}
cfg="$run/config.toml"
"$atoc" eval --checkpoint "$run" --episodes 30 --json "$run/eval-trained.json"
"$atoc" eval --checkpoint "$run" --episodes 30 --no-comm --json "$run/eval-trained-nocomm.json"
"$atoc" eval --config "$cfg" --policy untrained --episodes 30 --json "$run/eval-untrained.json"
"$atoc" eval --config "$cfg" --policy random --episodes 30 --json "$run/eval-random.json"
"$atoc" plot "$run"
