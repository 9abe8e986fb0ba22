#!/usr/bin/env python3
"""The attention's held-out AUC by quarter of training, from a run's metrics.jsonl.

Each `delta_q` record carries `auc_before`: the AUC of the attention's p against the sign of
ΔQ on that batch, measured before the attention trains on it. This prints, per file, its mean
over each quarter of the run's updates, weighted by the batch's samples.

    scripts/attention_auc.py results/comm-needed/compass-atoc*/metrics.jsonl
"""
import json
import sys


def quarters(path):
    recs = []
    with open(path) as f:
        for line in f:
            if '"delta_q"' not in line:
                continue
            r = json.loads(line)
            if r.get("kind") == "delta_q" and r.get("auc_before") is not None:
                recs.append(r)
    if not recs:
        return None
    last = max(r["updates"] for r in recs)
    sums = [[0.0, 0] for _ in range(4)]
    for r in recs:
        q = min(3, 4 * r["updates"] // (last + 1))
        sums[q][0] += r["auc_before"] * r["samples"]
        sums[q][1] += r["samples"]
    return [s / n if n else None for s, n in sums], last


def main(paths):
    if not paths:
        sys.exit(__doc__)
    for p in paths:
        got = quarters(p)
        if got is None:
            print(f"{p}: no delta_q records with an AUC (a method without attention?)")
            continue
        qs, last = got
        shown = " -> ".join("-" if q is None else f"{q:.3f}" for q in qs)
        print(f"{p}: {shown} (updates 0..{last})")


if __name__ == "__main__":
    main(sys.argv[1:])
