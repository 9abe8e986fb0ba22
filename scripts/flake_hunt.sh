#!/usr/bin/env bash
# Runs the whole workspace test suite N times on a clean clone of one revision, optionally with
# one core kept busy by a spinning process (the load the 2-core development machine sees while
# something else builds), and writes a markdown report: failures per test, wall time per run,
# mean "finished in" per test binary. A test that fails in some runs and not others is timing-
# or load-dependent; see the report's per-test table.
#
# Usage: scripts/flake_hunt.sh [--runs N] [--rev REV] [--load|--no-load] [--out FILE]
#                              [--timeout SECONDS]
set -euo pipefail

runs=5
rev=HEAD
load=1
out=flake_hunt.md
# A hung suite (a back-pressure deadlock, say) is a result too; without a limit it would stall
# the hunt. Exit status 124 in the runs table means the limit was hit.
run_timeout=3600

usage() { sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-0}"; }
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) runs=${2:?--runs needs a number}; shift 2 ;;
        --rev) rev=${2:?--rev needs a revision}; shift 2 ;;
        --load) load=1; shift ;;
        --no-load) load=0; shift ;;
        --out) out=${2:?--out needs a file}; shift 2 ;;
        --timeout) run_timeout=${2:?--timeout needs seconds}; shift 2 ;;
        -h|--help) usage 0 ;;
        *) echo "unknown argument: $1" >&2; usage 2 >&2 ;;
    esac
done
[[ $runs =~ ^[1-9][0-9]*$ ]] || { echo "--runs must be a positive integer" >&2; exit 2; }
[[ $run_timeout =~ ^[1-9][0-9]*$ ]] || { echo "--timeout must be a positive integer" >&2; exit 2; }

# The repository this script belongs to, whatever the caller's working directory.
src=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
sha=$(git -C "$src" rev-parse --verify "$rev^{commit}")
# Absolute paths: the runs happen inside the clone.
case "$out" in /*) ;; *) out="$PWD/$out" ;; esac
logdir="${out%.md}-logs"
mkdir -p "$logdir"

# Shared with .ci/run, so only the workspace crates rebuild. Caveat: the e2e harness runs
# $CARGO_TARGET_DIR/debug/atoc, which any other checkout building into this directory replaces;
# hunt while nobody else builds there, or point CARGO_TARGET_DIR elsewhere.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/atoc-target}"
export CARGO_TERM_COLOR=never

rm -f "$logdir"/run-*.log "$logdir"/run-*.tsv   # an earlier, longer hunt must not leak in

work=$(mktemp -d "${TMPDIR:-/tmp}/flake_hunt.XXXXXX")
spinner=
suite=
stop_spinner() {
    if [ -n "$spinner" ]; then
        kill "$spinner" 2>/dev/null || true
        wait "$spinner" 2>/dev/null || true
        spinner=
    fi
}
cleanup() {
    # TERM to timeout, which passes it on to the whole suite (cargo, test binaries, e2e children).
    if [ -n "$suite" ]; then kill -TERM "$suite" 2>/dev/null || true; wait "$suite" 2>/dev/null || true; fi
    stop_spinner
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# A clone, not a worktree: only committed files of REV are tested, and the build cannot pick up
# untracked files of the checkout the script lives in.
git clone --quiet --no-local "$src" "$work/atoc"
if ! git -C "$work/atoc" cat-file -e "$sha^{commit}" 2>/dev/null; then
    git -C "$work/atoc" fetch --quiet origin "$sha"   # a commit on no branch
fi
git -C "$work/atoc" checkout --quiet --detach "$sha"
cd "$work/atoc"

# Build once, uncounted. The e2e harness builds the atoc binary on first use; building it here
# keeps run 1's wall time comparable with the others.
echo "building $sha in $work/atoc (target dir $CARGO_TARGET_DIR)" >&2
cargo test --workspace --locked --no-run
cargo build --locked -p atoc-cli --bin atoc

now() { date +%s.%N; }

# One run's log -> TSV lines: "F<TAB>binary<TAB>test" per failed test, "C<TAB>binary" for a
# binary that printed no `test result:` (crashed, aborted or killed by the timeout), and
# "T<TAB>binary<TAB>seconds" per `test result: ... finished in Xs`.
parse_log() {
    awk '
    function close_binary() { if (bin != "" && !result) print "C\t" bin; bin = ""; result = 0 }
    /^ *Running / {
        close_binary()
        line = $0; sub(/^ *Running /, "", line)
        desc = line; sub(/ \(.*$/, "", desc)                  # "unittests src/lib.rs", "tests/e2e.rs"
        name = ""
        if (match(line, /\(.*\)$/)) {                           # (…/deps/atoc_model-0123abcd)
            path = substr(line, RSTART + 1, RLENGTH - 2)
            n = split(path, parts, "/"); name = parts[n]; sub(/-[0-9a-f]+$/, "", name)
        }
        bin = (name != "" ? name " (" desc ")" : desc)
        next
    }
    /^ *Doc-tests / { close_binary(); bin = $0; sub(/^ */, "", bin); next }
    /^test .* \.\.\. FAILED$/ {
        t = $0; sub(/^test /, "", t); sub(/ \.\.\. FAILED$/, "", t)
        print "F\t" bin "\t" t
        next
    }
    /^test result: / {
        result = 1
        if (match($0, /finished in [0-9.]+s/)) print "T\t" bin "\t" substr($0, RSTART + 12, RLENGTH - 13)
        next
    }
    END { close_binary() }
    ' "$1"
}

: > "$work/runs.tsv"   # run, wall s, exit status
for i in $(seq 1 "$runs"); do
    log="$logdir/run-$i.log"
    if [ "$load" = 1 ]; then
        # One core's worth of competing work at normal priority, as when another build runs.
        sh -c 'while :; do :; done' &
        spinner=$!
    fi
    echo "run $i/$runs (load $([ "$load" = 1 ] && echo on || echo off)), log $log" >&2
    t0=$(now)
    rc=0
    # In the background so that Ctrl-C reaches our trap at once. timeout signals its whole process
    # group, so learner/actor children of the e2e tests go too. `trap -` undoes the SIGINT/SIGQUIT
    # ignore bash gives background jobs: the suite runs with the dispositions .ci/run gives it.
    ( trap - INT QUIT; exec timeout --kill-after=60 "$run_timeout" \
        cargo test --workspace --locked --no-fail-fast ) >"$log" 2>&1 &
    suite=$!
    wait "$suite" || rc=$?
    suite=
    t1=$(now)
    stop_spinner
    parse_log "$log" > "$logdir/run-$i.tsv"
    printf '%s\t%s\t%s\n' "$i" "$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')" "$rc" >> "$work/runs.tsv"
done

cpu=$(awk -F': *' '/^model name/ { print $2; exit }' /proc/cpuinfo 2>/dev/null)
short=$(git rev-parse --short "$sha")
{
    echo "# Flake hunt: atoc $short"
    echo
    echo "- Host CPU: ${cpu:-unknown} ($(nproc) cores)"
    echo "- Date: $(date -u '+%Y-%m-%d %H:%M:%S UTC')"
    echo "- Rev: \`$sha\` (\`$rev\`, committed tree only)"
    echo "- Load: $([ "$load" = 1 ] && echo 'on (one spinning process during each run)' || echo off)"
    echo "- Toolchain: $(cargo --version)"
    echo "- Runs: $runs, each \`cargo test --workspace --locked --no-fail-fast\`; logs in \`$logdir\`"
    echo
    echo "## Runs"
    echo
    echo "| run | wall s | exit | failed tests |"
    echo "|---:|---:|---:|---|"
    while IFS=$'\t' read -r i wall rc; do
        failed=$(awk -F'\t' '$1 == "F" { print $3 } $1 == "C" { print "(no result: " $2 ")" }' \
            "$logdir/run-$i.tsv" | sort -u | paste -sd, - | sed 's/,/, /g')
        if [ -z "$failed" ] && [ "$rc" != 0 ]; then failed="(cargo failed: see run-$i.log)"; fi
        echo "| $i | $wall | $rc | ${failed:-none} |"
    done < "$work/runs.tsv"
    echo
    echo "## Failures per test"
    echo
    # Counted once per run: a test either failed in a run or did not.
    for i in $(seq 1 "$runs"); do
        awk -F'\t' '$1 == "F" { print $3 "\t" $2 } $1 == "C" { print "(no test result: crashed or killed)\t" $2 }' \
            "$logdir/run-$i.tsv" | sort -u
    done | sort | uniq -c | sort -k1,1nr -k2 > "$work/failures.txt"
    if [ -s "$work/failures.txt" ]; then
        echo "| test | binary | failed |"
        echo "|---|---|---:|"
        awk -v n="$runs" '{
            count = $1; sub(/^ *[0-9]+ /, ""); split($0, f, "\t")
            printf "| %s | %s | %d/%d |\n", f[1], f[2], count, n
        }' "$work/failures.txt"
    else
        echo "No test failed in $runs runs."
    fi
    echo
    echo "## Per-binary \"finished in\" (s)"
    echo
    echo "| binary | mean | min | max | runs |"
    echo "|---|---:|---:|---:|---:|"
    for i in $(seq 1 "$runs"); do cat "$logdir/run-$i.tsv"; done | awk -F'\t' '
        $1 == "T" {
            b = $2; s = $3 + 0; sum[b] += s; n[b]++
            if (!(b in lo) || s < lo[b]) lo[b] = s
            if (!(b in hi) || s > hi[b]) hi[b] = s
        }
        END { for (b in sum) printf "%.2f\t%s\t%.2f\t%.2f\t%d\n", sum[b] / n[b], b, lo[b], hi[b], n[b] }
    ' | sort -t$'\t' -k1,1nr | awk -F'\t' '{ printf "| %s | %s | %s | %s | %s |\n", $2, $1, $3, $4, $5 }'
} > "$out"

echo "$out"
