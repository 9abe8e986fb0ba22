#!/bin/bash
# A/B benchmark on one host, back to back: the learner and model benches with the fused flex ops
# (default) and with ATOC_REFERENCE_OPS=1 (the same arithmetic in burn ops), alternating for
# ROUNDS rounds (default 2), then PyTorch's counterparts. Prints criterion's median lines.
# Build first: cargo bench --workspace --bench update --bench model --no-run
# PyTorch: python3 -m venv /work/venv-torch && /work/venv-torch/bin/pip install torch==2.15.0 numpy
# usage: scripts/bench_ab.sh [ROUNDS]   (TORCH_PY overrides /work/venv-torch/bin/python)
set -eu
rounds="${1:-2}"
root="$(cd "$(dirname "$0")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
newest() { ls -t "$target"/release/deps/"$1"-* | grep -v '\.d$' | head -1; }
update="$(newest update)"
model="$(newest model)"
torch_py="${TORCH_PY:-/work/venv-torch/bin/python}"
echo "host: $(lscpu | sed -n 's/^Model name: *//p'); $(date -u); load $(cat /proc/loadavg)"
echo "binaries: $update $model"
cd "$root/learner"
for round in $(seq "$rounds"); do
  for mode in fused reference; do
    if [ "$mode" = reference ]; then export ATOC_REFERENCE_OPS=1; else unset ATOC_REFERENCE_OPS; fi
    echo "== round $round, $mode"
    "$update" --bench --sample-size 10 --warm-up-time 2 --measurement-time 8 2>&1 \
      | grep -E "^learner/|time:"
    "$model" --bench --sample-size 20 --warm-up-time 2 --measurement-time 5 infer_50 2>&1 \
      | grep -E "^model/|time:"
  done
done
unset ATOC_REFERENCE_OPS
echo "== PyTorch, load $(cat /proc/loadavg)"
cd "$root" && "$torch_py" scripts/bench_update_torch.py --threads 2 --reps 20 --warmup 3 2>&1 | tail -8
echo "done $(date -u); load $(cat /proc/loadavg)"
