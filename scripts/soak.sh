#!/usr/bin/env bash
# Soak: runs the fault and hostile-peer tests (tests/tests/faults.rs, tests/tests/hostile.rs)
# again and again, with their figures printed, and writes a markdown report: passes and
# failures per test, and every figure line the tests print (restart times, updates lost per
# learner kill, recovery times after a router restart or a link cut, flood rates). CI runs each
# test once; this is for the long runs behind docs/reliability.md.
#
# Usage: scripts/soak.sh [--runs N] [--out FILE] [--filter TEST_NAME_PART]
set -euo pipefail

runs=10
out=soak.md
filter=""

usage() { sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs=${2:?--runs needs a number}; shift 2 ;;
        --out) out=${2:?--out needs a file}; shift 2 ;;
        --filter) filter=${2:?--filter needs a test name part}; shift 2 ;;
        -h|--help) usage 0 ;;
        *) echo "unknown argument: $1" >&2; usage 2 >&2 ;;
    esac
done
case "$runs" in ''|*[!0-9]*|0) echo "--runs must be a positive integer, got '$runs'" >&2; exit 2 ;; esac

cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/atoc-target}"
logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT

cargo test --workspace --locked --test faults --test hostile --no-run
for i in $(seq 1 "$runs"); do
    echo "== soak run $i/$runs"
    set +e
    cargo test --workspace --locked --test faults --test hostile -- --nocapture --test-threads=1 \
        $filter >"$logs/run-$i.log" 2>&1
    echo "$?" >"$logs/run-$i.rc"
    set -e
    grep -E '^test .* \.\.\. ' "$logs/run-$i.log" || true
done

{
    echo "# Soak report"
    echo
    echo "$(date -u +%Y-%m-%dT%H:%MZ), $(git rev-parse --short HEAD), $runs runs, $(nproc) cores"
    echo
    echo "| test | passed | failed |"
    echo "|---|---|---|"
    cat "$logs"/run-*.log | grep -E '^test .* \.\.\. (ok|FAILED)' | sort | uniq -c |
        awk '{n=$1; name=$3; r=$5; if (r=="ok") ok[name]+=n; else bad[name]+=n; seen[name]=1}
             END {for (t in seen) printf "| %s | %d | %d |\n", t, ok[t], bad[t]}' | sort
    echo
    echo "## Figures"
    echo
    echo '```'
    grep -hE '^(round |training advanced|the cut actor|flood:|.*: updates [0-9]+ -> |groups and|the oversized|SKIPPED)' \
        "$logs"/run-*.log || true
    echo '```'
} >"$out"
echo "report: $out"
