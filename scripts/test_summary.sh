#!/usr/bin/env bash
# Summarises a `cargo test` log: wall time of each test binary (slowest first, from libtest's
# "finished in" line) and every failed test with the binary it belongs to.
set -euo pipefail
log="${1:?usage: test_summary.sh CARGO_TEST_LOG}"
awk '
  # "Running tests/e2e.rs (…/deps/e2e-0123abcd)" -> "e2e (tests/e2e.rs)"
  /^ *Running / {
    path = $NF; gsub(/[()]/, "", path); sub(/^.*\//, "", path); sub(/-[0-9a-f]+$/, "", path)
    src = $0; sub(/^ *Running /, "", src); sub(/ \(.*$/, "", src)
    bin = path " (" src ")"; next
  }
  /^ *Doc-tests / { bin = "doc-tests " $2; next }
  /^test .* \.\.\. FAILED$/ { failed[++nf] = $2 "  (" bin ")" }
  /^test result:/ { t = $NF; sub(/s$/, "", t); times[bin] = t }
  END {
    print "\n== wall time per test binary (s) =="
    n = 0; for (b in times) { keys[++n] = b }
    for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (times[keys[j]] + 0 > times[keys[i]] + 0) { k = keys[i]; keys[i] = keys[j]; keys[j] = k }
    for (i = 1; i <= n; i++) printf "%8.2f  %s\n", times[keys[i]], keys[i]
    printf "\n== failed tests: %d ==\n", nf
    for (i = 1; i <= nf; i++) print failed[i]
  }' "$log"
