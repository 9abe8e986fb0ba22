#!/usr/bin/env bash
# Reproduces one of the paper's tables: trains every method (atoc, ddpg, commnet, bicnet) on
# SCENARIO with the same episode budget and seed, evaluates each on the same test games (the
# paper's 30, seeded alike for every row), and writes the table (markdown + JSON) and one figure
# of every method's learning curves into the docs directory.
#
# Usage: scripts/reproduce.sh SCENARIO [options]
#   SCENARIO            navigation | pushball | predator_prey
#   --episodes N        training budget per method, in collected episodes (default 400)
#   --minutes M         stop each training run after M minutes this time (0 = no limit); an
#                       unfinished run is resumed from its checkpoint when the script runs again
#   --preset P          paper (default) or small (10 agents, small batch: minutes, for a smoke run)
#   --seed S            training seed, the same for every method (default 1)
#   --games G           test games per row (default 30)
#   --eval-seed E       seed of the test games (default 1000)
#   --out DIR           run directories go to DIR/SCENARIO/METHOD (default runs/reproduce[-small])
#   --docs DIR          where the table and figure go (default docs/reproduction)
#   --atoc BIN          the atoc binary (default $ATOC_BIN, else target/release/atoc)
#   --methods "A B"     train and tabulate only these methods (default all four)
#   --results DIR       also copy each method's trained networks, config and metrics into
#                       DIR/METHOD (what `atoc eval --checkpoint DIR/METHOD` reads; a few MB each)
#   --from-results DIR  train nothing: evaluate and tabulate the networks committed in DIR/METHOD
#                       (as --results wrote them), e.g. to rebuild a table without run directories
#
# A run is finished when its newest checkpoint holds the budget's episodes; finished runs are not
# trained again, and evaluation always re-runs (it is cheap next to training).
set -euo pipefail

usage() { sed -n '2,26p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
case "${1:-}" in -h|--help) usage ;; "") usage 2 ;; esac

scenario="$1"; shift
case "$scenario" in
  navigation|pushball|predator_prey) ;;
  *) echo "SCENARIO must be navigation, pushball or predator_prey, got '$scenario'" >&2; usage 2 ;;
esac
episodes=400 minutes=0 preset=paper seed=1 games=30 eval_seed=1000 out="" docs=docs/reproduction
atoc="${ATOC_BIN:-target/release/atoc}"
methods="atoc ddpg commnet bicnet"
results="" from_results=""
while [ $# -gt 0 ]; do
  case "$1" in
    --episodes) episodes="$2" ;;
    --minutes) minutes="$2" ;;
    --preset) preset="$2" ;;
    --seed) seed="$2" ;;
    --games) games="$2" ;;
    --eval-seed) eval_seed="$2" ;;
    --out) out="$2" ;;
    --docs) docs="$2" ;;
    --atoc) atoc="$2" ;;
    --methods) methods="$2" ;;
    --results) results="$2" ;;
    --from-results) from_results="$2" ;;
    -h|--help) usage ;;
    *) echo "unknown option '$1'" >&2; usage 2 ;;
  esac
  shift 2 || { echo "option '$1' needs a value" >&2; exit 2; }
done
int() { [[ "$2" =~ ^[0-9]+$ ]] || { echo "--$1 must be a whole number, got '$2'" >&2; exit 2; }; }
int episodes "$episodes"; int seed "$seed"; int games "$games"; int eval-seed "$eval_seed"
[[ "$minutes" =~ ^[0-9]+([.][0-9]+)?$ ]] || { echo "--minutes must be a number >= 0, got '$minutes'" >&2; exit 2; }
[ "$episodes" -ge 1 ] && [ "$games" -ge 1 ] || { echo "--episodes and --games must be >= 1" >&2; exit 2; }
case "$preset" in paper|small) ;; *) echo "--preset must be paper or small, got '$preset'" >&2; exit 2 ;; esac
for m in $methods; do
  case "$m" in atoc|ddpg|commnet|bicnet) ;; *) echo "unknown method '$m' in --methods" >&2; exit 2 ;; esac
done
[ -x "$atoc" ] || { echo "no atoc binary at '$atoc' (cargo build --release, or --atoc BIN)" >&2; exit 2; }
if [ -z "$out" ]; then out=runs/reproduce; [ "$preset" = small ] && out=runs/reproduce-small; fi
root="$out/$scenario"
if [ -n "$from_results" ]; then
  [ -z "$results" ] || { echo "--from-results and --results do not go together" >&2; exit 2; }
  for m in $methods; do
    [ -f "$from_results/$m/state.json" ] \
      || { echo "--from-results: no networks of $m in '$from_results/$m'" >&2; exit 2; }
  done
fi
# Where method $1's networks are evaluated from: its run directory, or --from-results.
src() { if [ -n "$from_results" ]; then echo "$from_results/$1"; else echo "$root/$1"; fi; }
evals="$root/eval"
mkdir -p "$evals" "$docs"

# The preset's scenario at its size: the paper's (N=50, pushball 50, predator-prey 60 v 20), or
# 10 agents on the small preset (predator-prey: 10 predators, the paper's 20 prey).
size=()
[ "$preset" = small ] && size=(--agents 10)
transfer=100
[ "$preset" = small ] && transfer=20

# Episodes in the newest checkpoint of run directory $1 (0 without one).
episodes_done() {
  python3 - "$1" <<'EOF'
import json, pathlib, sys
d = pathlib.Path(sys.argv[1])
ckpts = sorted(d.glob("checkpoints/ckpt-*/state.json")) or sorted(d.glob("state.json"))
print(json.loads(ckpts[-1].read_text())["episodes"] if ckpts else 0)
EOF
}

train() {
  local m="$1" dir="$root/$1" done
  done="$(episodes_done "$dir")"
  if [ "$done" -ge "$episodes" ]; then
    echo "== $scenario/$m: finished ($done episodes), not trained again"
    return
  fi
  local budget=(--max-episodes "$episodes" --max-minutes "$minutes")
  if [ "$done" -gt 0 ] || [ -n "$(ls "$dir/checkpoints" 2>/dev/null)" ]; then
    echo "== $scenario/$m: resuming at $done of $episodes episodes"
    "$atoc" train --config "$dir/config.toml" --resume --port 0 --no-progress "${budget[@]}"
  else
    echo "== $scenario/$m: training $episodes episodes (seed $seed)"
    "$atoc" train --preset "$preset" --scenario "$scenario" "${size[@]}" --method "$m" \
      --seed "$seed" --run "repro-$scenario-$m" --run-dir "$dir" --port 0 --no-progress "${budget[@]}"
  fi
}

# The networks behind method $1's row: the newest checkpoint's online weights and state (which
# holds the run config) and the metrics, into --results DIR/$1.
save_row() {
  local m="$1" ckpt dst="$results/$1"
  ckpt="$(ls -d "$root/$m"/checkpoints/ckpt-* | sort | tail -1)"
  rm -rf "$dst" && mkdir -p "$dst"
  cp "$ckpt"/*.safetensors "$ckpt/state.json" "$root/$m/config.toml" "$root/$m/metrics.jsonl" "$dst/"
}

# A finished run's row is saved at once: the tables take hours of runs over several sessions, and
# a run directory lost later (a new machine) should not take the finished rows with it.
if [ -z "$from_results" ]; then
  for m in $methods; do
    train "$m"
    if [ -n "$results" ] && [ "$(episodes_done "$root/$m")" -ge "$episodes" ]; then
      save_row "$m" && echo "== $scenario/$m: saved to $results/$m"
    fi
  done
fi

unfinished=()
for m in $methods; do
  [ "$(episodes_done "$(src "$m")")" -ge "$episodes" ] || unfinished+=("$m")
done

ev() { "$atoc" eval --episodes "$games" --eval-seed "$eval_seed" "$@" > /dev/null; }
echo "== evaluating on $games test games (seed $eval_seed)"
first="${methods%% *}"
for p in untrained random still scripted; do
  ev --config "$(src "$first")/config.toml" --policy "$p" --json "$evals/$p.json"
done
for m in $methods; do
  if [ "$scenario" = predator_prey ]; then
    for q in $methods; do
      ev --checkpoint "$(src "$m")" --team "prey=$(src "$q")" --json "$evals/cross-$m-$q.json"
    done
    # The paper's two claims as paired differences on the same games, against each baseline's
    # own match (its predators against its prey): ATOC's predators in its predators' place, and
    # ATOC's prey in its prey's place.
    if [ "$m" != atoc ] && [[ " $methods " == *" atoc "* ]]; then
      for team in predators prey; do
        ev --checkpoint "$(src "$m")" --team "$team=$(src atoc)" --against "$(src "$m")" \
          --json "$evals/paired-atoc-$team-$m.json"
      done
    fi
  else
    ev --checkpoint "$(src "$m")" --json "$evals/$m.json"
    [ "$scenario" = navigation ] \
      && ev --checkpoint "$(src "$m")" --agents "$transfer" --json "$evals/$m-n$transfer.json"
    if [ "$m" = atoc ]; then
      ev --checkpoint "$(src atoc)" --paired --json "$evals/atoc-paired.json"
      ev --checkpoint "$(src atoc)" --no-comm --json "$evals/atoc-nocomm.json"
    elif [[ " $methods " == *" atoc "* ]]; then
      ev --checkpoint "$(src atoc)" --against "$(src "$m")" --json "$evals/atoc-vs-$m.json"
    fi
  fi
done

runs=()
for m in $methods; do runs+=("$(src "$m")"); done
# A run stopped within its first episodes may have no episode lines yet: no figure then.
rm -f "$docs/$scenario-curves.png"
"$atoc" plot "${runs[@]}" --out "$docs/$scenario-curves.png" > /dev/null \
  || echo "no learning-curve figure: a run has no episode lines yet" >&2

python3 "$(dirname "$0")/reproduce_table.py" "$scenario" "$evals" "$docs/$scenario.md" \
  --methods "$methods" --transfer "$transfer" --games "$games" --eval-seed "$eval_seed" \
  --episodes "$episodes" --preset "$preset" --seed "$seed" --runs "${from_results:-$root}" \
  --from-results "$from_results" --unfinished "${unfinished[*]:-}" \
  --atoc-version "$("$atoc" --version 2>/dev/null || true)"
echo "wrote $docs/$scenario.md$([ -f "$docs/$scenario-curves.png" ] && echo " and $docs/$scenario-curves.png")"

# Every row again, with its evaluation table (unfinished runs too: the table marks them).
if [ -n "$results" ]; then
  for m in $methods; do
    save_row "$m"
    cp "$evals/$m".json "$results/$m/eval.json" 2>/dev/null || true
  done
  echo "copied the trained networks into $results/"
fi
