#!/usr/bin/env python3
"""Differences between two methods over training seeds, from `atoc eval --against` JSON files.

Each file holds one seed's paired difference (method A's seed k against method B's seed k on the
same test games). A comparison's row gives every seed's paired mean with its 95 % interval over
the games, then the mean of the per-seed means with a 95 % Student-t interval over the seeds
(n - 1 degrees of freedom), which is the interval a claim about the method (not one trained
network) needs.

Usage: scripts/seed_differences.py [--metrics m1,m2] LABEL=seed1.json,seed2.json,... [...]
Prints a markdown table.
"""

import argparse
import json
import math
import statistics
import sys

# Two-sided 97.5 % quantiles of Student's t for 1..10 degrees of freedom.
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228]


def over_seeds(means):
    """Mean of the per-seed means and its 95 % t half-width (None for a single seed)."""
    m = statistics.fmean(means)
    if len(means) < 2:
        return m, None
    t = T975[min(len(means) - 1, len(T975)) - 1]
    return m, t * statistics.stdev(means) / math.sqrt(len(means))


def paired(path, metric):
    with open(path) as f:
        d = json.load(f)["paired_difference"][metric]
    return d["mean"], d["ci95"]


def fmt(m, h):
    digits = 1 if abs(m) >= 0.1 or m == 0 else 3
    if round(m, digits) == 0:
        m = 0.0  # no "-0.000" for a tiny negative mean
    if h is None:
        return f"{m:+.{digits}f}"
    return f"{m:+.{digits}f} ± {h:.{digits}f}"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--metrics", default="occupied_pct,mean_reward,collisions")
    p.add_argument("comparisons", nargs="+", metavar="LABEL=F1,F2,...")
    a = p.parse_args()
    metrics = a.metrics.split(",")
    print("| comparison | metric | per seed (paired over the games) | over seeds (t, 95 %) |")
    print("|---|---|---|---|")
    for c in a.comparisons:
        label, _, files = c.partition("=")
        if not files:
            sys.exit(f"'{c}' is not LABEL=F1,F2,...")
        files = files.split(",")
        for metric in metrics:
            per_seed = [paired(f, metric) for f in files]
            m, h = over_seeds([s[0] for s in per_seed])
            seeds = " / ".join(fmt(*s) for s in per_seed)
            # Bold where the interval over seeds excludes 0, as in the project's other tables.
            cell = f"**{fmt(m, h)}**" if h is not None and abs(m) > h else fmt(m, h)
            print(f"| {label} | {metric} | {seeds} | {cell} |")


if __name__ == "__main__":
    main()
