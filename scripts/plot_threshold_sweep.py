#!/usr/bin/env python3
"""What each message buys: a threshold sweep's comm rate against one metric, one line per row.

Reads each row's eval-threshold-sweep.json (threshold -> the `atoc eval --json` table at that
threshold, as `atoc eval --sweep-thresholds` or separate `--threshold T` runs give it) and draws
the metric's mean against the comm rate, the points at T = 0.75 labelled. Needs matplotlib.

    scripts/plot_threshold_sweep.py --metric blind_speed --out docs/img/sweep.png \\
        results/comm-needed/compass-atoc results/comm-needed/compass-atoc-seed2
"""
import argparse
import json
import pathlib
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(row):
    path = pathlib.Path(row) / "eval-threshold-sweep.json"
    sweep = json.loads(path.read_text())
    if "threshold_sweep" in sweep:
        sweep = sweep["threshold_sweep"]
    return sorted(sweep.items(), key=lambda kv: float(kv[0]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="+", help="row directories holding eval-threshold-sweep.json")
    ap.add_argument("--metric", default="mean_reward")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(8, 5))
    # Rows that differ only in their "-seedN" suffix share a colour; each seed its line style.
    families, styles = {}, ["-", "--", ":", "-."]
    for row in a.rows:
        pts = load(row)
        xs = [v["comm_rate"]["mean"] for _, v in pts]
        ys = [v[a.metric]["mean"] for _, v in pts]
        name = pathlib.Path(row).name
        family = re.sub(r"-seed\d+$", "", name)
        colour = families.setdefault(family, f"C{len(families)}")
        seed = re.search(r"-seed(\d+)$", name)
        style = styles[(int(seed.group(1)) - 1) % len(styles)] if seed else styles[0]
        (line,) = ax.plot(xs, ys, marker="o", ms=4, color=colour, ls=style, label=name)
        for (t, _), x, y in zip(pts, xs, ys):
            if t == "0.75":
                ax.annotate(f"T={t}", (x, y), textcoords="offset points", xytext=(4, -10),
                            fontsize=7, color=line.get_color())
    ax.set_xlabel("comm rate at test (share of agent-steps in a group)")
    ax.set_ylabel(a.metric)
    ax.set_title(a.title or f"threshold sweep: {a.metric} against messages")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)


if __name__ == "__main__":
    main()
