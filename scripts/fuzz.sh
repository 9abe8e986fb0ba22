#!/usr/bin/env bash
# Builds every cargo-fuzz target in fuzz/ on the stable toolchain and runs each for EXECS
# executions (default 10^6), one after another, then prints a markdown table of executions,
# crashes and seconds per target. Exit status 1 if any target crashed or stopped early.
#
# Usage: scripts/fuzz.sh [EXECS] [TARGET...]
#
# Stable works because cargo-fuzz's only nightly need is `-Zsanitizer=address`, which a stable
# rustc accepts under RUSTC_BOOTSTRAP=1 (the AddressSanitizer runtime ships with stable);
# install the driver once with `cargo install cargo-fuzz --locked`. Needs a C++ compiler for
# libFuzzer. Corpora (fuzz/corpus/<target>, seeded from proto/tests/vectors) and crash inputs
# (fuzz/artifacts/<target>) are kept between runs; both are git-ignored.
# FUZZ_TARGET_DIR (default ~/.cache/fuzz-target) keeps the fuzz build apart from the workspace's;
# FUZZ_CHUNK (default 50000) is how many executions one fuzzer process runs before a fresh one
# takes over the corpus; FUZZ_WORKERS (default: the cores) how many run at once.
set -euo pipefail

usage() { sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
case "${1:-}" in -h|--help) usage ;; esac

execs="${1:-1000000}"
chunk="${FUZZ_CHUNK:-50000}"
workers="${FUZZ_WORKERS:-$(nproc)}"
[[ "$chunk" =~ ^[0-9]+$ ]] && [ "$chunk" -ge 1 ] \
  || { echo "FUZZ_CHUNK must be a positive integer, got '$chunk'" >&2; exit 2; }
[[ "$execs" =~ ^[0-9]+$ ]] && [ "$execs" -ge 1 ] \
  || { echo "EXECS must be a positive integer, got '$execs'" >&2; usage 2; }
shift || true

root="$(cd "$(dirname "$0")/.." && pwd)"
fuzz="$root/fuzz"
target_dir="${FUZZ_TARGET_DIR:-$HOME/.cache/fuzz-target}"
triple="$(rustc -vV | sed -n 's/^host: //p')"
command -v cargo-fuzz >/dev/null \
  || { echo "cargo-fuzz is not installed: cargo install cargo-fuzz --locked" >&2; exit 2; }

cd "$fuzz"
all="$(cargo fuzz list)"
targets=("$@")
[ "${#targets[@]}" -gt 0 ] || mapfile -t targets <<< "$all"
for t in "${targets[@]}"; do
  grep -qx "$t" <<< "$all" || { echo "unknown target '$t'; targets: $(echo $all)" >&2; exit 2; }
done

# Optimised with debug assertions and overflow checks (cargo-fuzz's default), AddressSanitizer.
# 16 codegen units: the build (burn, zenoh) takes minutes instead of tens on two cores.
echo "== building the fuzz targets" >&2
RUSTC_BOOTSTRAP=1 nice -n 10 cargo fuzz build --codegen-units 16 --target-dir "$target_dir" >&2

# Seeds: the protocol's test vectors for the decoders (valid and invalid messages).
seed() {
  local t="$1" dir="corpus/$1"
  mkdir -p "$dir"
  case "$t" in
    decode_*) cp -n "$root"/proto/tests/vectors/*.msgpack "$dir"/ ;;
  esac
}

rows=()
failed=0
for t in "${targets[@]}"; do
  seed "$t"
  mkdir -p "artifacts/$t"
  before="$(ls "artifacts/$t" | wc -l)"
  logs="$(mktemp -d)"
  jobs=$(( (execs + chunk - 1) / chunk ))
  echo "== $t: $execs executions, $jobs fuzzer processes of $chunk, $workers at a time" >&2
  start=$(date +%s)
  # Fresh processes every $chunk executions, sharing the growing corpus: a learner core that is
  # created and dropped leaves ~13 KB in burn's process-wide autodiff state (more under ASan),
  # which a single process of 10^6 executions would pile up past the RSS limit.
  set +e
  # -detect_leaks=0: burn and zenoh keep process-wide pools alive to the end by design.
  (cd "$logs" && nice -n 10 "$target_dir/$triple/release/$t" -runs="$chunk" -jobs="$jobs" \
    -workers="$workers" -max_len=65536 -timeout=30 -rss_limit_mb=4096 -detect_leaks=0 \
    -print_final_stats=1 -artifact_prefix="$fuzz/artifacts/$t/" "$fuzz/corpus/$t") \
    > "$logs/main.log" 2>&1
  rc=$?
  set -e
  done_execs=$(cat "$logs"/fuzz-*.log 2>/dev/null \
    | sed -n 's/^stat::number_of_executed_units: *//p' | paste -sd+ | bc)
  done_execs=${done_execs:-0}
  log="$logs/main.log"
  secs=$(( $(date +%s) - start ))
  crashes=$(( $(ls "artifacts/$t" | wc -l) - before ))
  tail -3 "$log" >&2
  if [ "$rc" -ne 0 ] || [ "$crashes" -ne 0 ] || [ "$done_execs" -lt "$execs" ]; then
    failed=1
    echo "$t: exit $rc, $crashes new artifacts; logs kept in $logs" >&2
    cat "$logs"/*.log | grep -m5 -A15 'ERROR\|panicked' >&2 || true
  else
    rm -rf "$logs"
  fi
  rows+=("| \`$t\` | ${done_execs:-?} | $crashes | $secs |")
done

echo
echo "Fuzzing on $(rustc --version) (stable, RUSTC_BOOTSTRAP=1), $(date -u +%Y-%m-%d):"
echo "\`scripts/fuzz.sh $execs\`"
echo
echo "| target | executions | crashes | seconds |"
echo "|---|---:|---:|---:|"
printf '%s\n' "${rows[@]}"
exit "$failed"
