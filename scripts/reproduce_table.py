#!/usr/bin/env python3
"""Writes one scenario's reproduction table (markdown, plus the same numbers as JSON) from the
`atoc eval --json` files that scripts/reproduce.sh leaves in RUNS/SCENARIO/eval. Standard library
only, so the script runs wherever the shell script does."""

import argparse
import json
import math
import pathlib
import platform
import re
import subprocess
import datetime

LABEL = {"atoc": "ATOC", "ddpg": "DDPG", "commnet": "CommNet", "bicnet": "BiCNet"}

# The paper's numbers (Tables 1 and 2); predator-prey is a figure without numbers.
PAPER = {
    "navigation": {
        "rows": ["ATOC", "ATOC w/o comm", "DDPG", "CommNet", "BiCNet"],
        "mean_reward": [-0.04, -0.22, -0.14, -0.60, -0.52],
        "collisions": [13, 47, 32, 59, 51],
        "occupied_pct": [92, 40, 22, 12, 16],
    },
    "navigation-transfer": {
        "rows": ["ATOC", "DDPG", "CommNet", "BiCNet"],
        "mean_reward": [-0.05, -0.23, -0.65, -0.73],
        "collisions": [28, 53, 68, 91],
        "occupied_pct": [89, 25, 17, 9],
    },
    "pushball": {
        "rows": ["ATOC", "ATOC w/o comm", "DDPG", "CommNet", "BiCNet"],
        "normalised mean reward": [0.95, 0.86, 0.50, 0.71, 0.77],
    },
}


def load(path):
    p = pathlib.Path(path)
    return json.loads(p.read_text()) if p.is_file() else None


def fmt(x):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.3f}" if abs(x) < 10 else f"{x:.1f}"


def metric_names(tables):
    names = set()
    for t in tables:
        if t:
            names |= {k for k, v in t.items() if isinstance(v, dict) and "mean" in v}
    return sorted(names)


def means_table(rows, metrics):
    out = ["| row | " + " | ".join(metrics) + " |", "|---|" + "---:|" * len(metrics)]
    for name, t in rows:
        if t is None:
            continue
        cells = [f"{fmt(t[m]['mean'])} ± {fmt(t[m]['std'])}" if m in t else "–" for m in metrics]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out


def paired_table(pairs, metrics):
    out = [
        "| difference (same games) | " + " | ".join(metrics) + " |",
        "|---|" + "---:|" * len(metrics),
    ]
    for name, t in pairs:
        if not t or "paired_difference" not in t:
            continue
        d = t["paired_difference"]
        cells = []
        for m in metrics:
            if m not in d:
                cells.append("–")
                continue
            mean, h = d[m]["mean"], d[m]["ci95"]
            sig = " *" if mean - h > 0 or mean + h < 0 else ""
            cells.append(f"{fmt(mean)} ± {fmt(h)}{sig}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out


def paper_table(key):
    p = PAPER.get(key)
    if not p:
        return []
    cols = [k for k in p if k != "rows"]
    out = ["| paper | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    for i, r in enumerate(p["rows"]):
        out.append(f"| {r} | " + " | ".join(str(p[c][i]) for c in cols) + " |")
    return out


def run_facts(runs, methods):
    """Per method: episodes and updates of the newest checkpoint, and the learner's last time_s."""
    facts = {}
    for m in methods:
        d = pathlib.Path(runs, m)
        # A run directory's newest checkpoint, or a results directory (`--from-results`).
        ckpts = sorted(d.glob("checkpoints/ckpt-*/state.json")) or sorted(d.glob("state.json"))
        state = json.loads(ckpts[-1].read_text()) if ckpts else {}
        secs = 0.0
        mpath = d / "metrics.jsonl"
        if mpath.is_file():
            # Each learner process counts time_s from its own start: sum each process's last value.
            last = 0.0
            for line in mpath.read_text().splitlines():
                try:
                    t = json.loads(line).get("time_s")
                except json.JSONDecodeError:
                    continue
                if isinstance(t, (int, float)):
                    if t + 1e-9 < last:
                        secs += last
                    last = t
            secs += last
        facts[m] = (state.get("episodes", 0), state.get("updates", 0), secs)
    return facts


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def binary_commit(version):
    """The commit in `atoc --version` ("atoc 0.1.0 (commit abc1234)"), or None."""
    m = re.search(r"\(commit ([0-9a-f]+)\)", version)
    return m.group(1) if m else None


def commit():
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("scenario")
    ap.add_argument("evals")
    ap.add_argument("out")
    ap.add_argument("--methods", required=True)
    ap.add_argument("--transfer", type=int, required=True)
    ap.add_argument("--games", type=int, required=True)
    ap.add_argument("--eval-seed", type=int, required=True)
    ap.add_argument("--episodes", type=int, required=True)
    ap.add_argument("--preset", required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--runs", required=True)
    ap.add_argument("--unfinished", default="")
    ap.add_argument("--from-results", default="")
    ap.add_argument("--atoc-version", default="", help="`atoc --version` of the binary that evaluated")
    a = ap.parse_args()
    methods = a.methods.split()
    ev = lambda name: load(pathlib.Path(a.evals, f"{name}.json"))
    facts = run_facts(a.runs, methods)
    source = f" --from-results {a.from_results}" if a.from_results else ""
    built = binary_commit(a.atoc_version)
    stamp = f"binary of commit {built}" if built else f"checkout at commit {commit()}"
    lines = [
        f"# Reproduction: {a.scenario} ({a.preset} preset)",
        "",
        f"Written by `scripts/reproduce.sh {a.scenario} --preset {a.preset} --episodes {a.episodes}"
        f" --seed {a.seed} --games {a.games} --eval-seed {a.eval_seed}{source}` on {cpu_model()},"
        f" {datetime.date.today().isoformat()}, {stamp}.",
        f"Every method trained with seed {a.seed} for a budget of {a.episodes} episodes; every row"
        f" is evaluated on the same {a.games} test games (seed {a.eval_seed}), mean ± std.",
        "",
        "| method | episodes trained | updates | learner wall time |",
        "|---|---:|---:|---:|",
    ]
    for m in methods:
        e, u, s = facts[m]
        lines.append(f"| {LABEL[m]} | {e} | {u} | {s / 60:.1f} min |")
    if a.unfinished.strip():
        lines += [
            "",
            f"**Not finished:** {', '.join(LABEL[m] for m in a.unfinished.split())} did not reach"
            f" the budget yet; their rows show the networks as far as they trained. Run the same"
            f" command again to continue them.",
        ]
    lines.append("")
    result = {}
    if a.scenario == "predator_prey":
        lines += cross_table(ev, methods, result)
        lines += cross_paired_table(ev, methods, result)
        floors = floor_rows(ev)
        lines += [
            "## Floors and ceiling (both teams play the same policy)",
            "",
        ] + means_table(floors, metric_names(t for _, t in floors)) + [""]
        result["floors"] = {n: t for n, t in floors if t}
    else:
        rows = []
        for m in methods:
            rows.append((LABEL[m], ev(m)))
            if m == "atoc":
                rows.append(("ATOC w/o comm (same network)", ev("atoc-nocomm")))
        rows += floor_rows(ev)
        metrics = metric_names(t for _, t in rows)
        lines += ["## Test games", ""] + means_table(rows, metrics) + [""]
        pairs = [("ATOC − ATOC w/o comm", ev("atoc-paired"))]
        pairs += [(f"ATOC − {LABEL[m]}", ev(f"atoc-vs-{m}")) for m in methods if m != "atoc"]
        lines += [
            "## Paired differences",
            "",
            "Mean difference over the same games ± the half-width of its 95 % confidence"
            " interval; * marks an interval that excludes 0.",
            "",
        ] + paired_table(pairs, metrics) + [""]
        result["rows"] = {n: t for n, t in rows if t}
        result["paired"] = {n: t.get("paired_difference") for n, t in pairs if t}
        if a.scenario == "navigation":
            tr = [(LABEL[m], ev(f"{m}-n{a.transfer}")) for m in methods]
            lines += [f"## Transfer to N = L = {a.transfer} (no retraining)", ""]
            lines += means_table(tr, metric_names(t for _, t in tr)) + [""]
            result["transfer"] = {n: t for n, t in tr if t}
        key = a.scenario
        if PAPER.get(key):
            lines += ["## The paper's numbers", ""] + paper_table(key) + [""]
            if a.scenario == "navigation":
                lines += paper_table("navigation-transfer") + [""]
    if pathlib.Path(a.out).with_name(f"{a.scenario}-curves.png").is_file():
        lines += [f"![learning curves of every method]({a.scenario}-curves.png)", ""]
    pathlib.Path(a.out).write_text("\n".join(lines))
    pathlib.Path(a.out).with_suffix(".json").write_text(json.dumps(result, indent=1))


def floor_rows(ev):
    """The untrained, random and still floors and, where it was evaluated, the scripted ceiling."""
    rows = [("untrained", ev("untrained")), ("random", ev("random")), ("stay still", ev("still"))]
    if ev("scripted"):
        rows.append(("scripted (ceiling)", ev("scripted")))
    return rows


def cross_table(ev, methods, result):
    """Rows: the predators' method; columns: the prey's; cells: predator score mean ± std."""
    out = [
        "## Cross-comparison: predator score",
        "",
        "Rows: the method that trained the predators; columns: the method that trained the prey."
        " Each cell is the predators' score (mean over predators of the episode's summed reward)"
        " on the same test games, mean ± std.",
        "",
        "| predators \\ prey | " + " | ".join(LABEL[q] for q in methods) + " |",
        "|---|" + "---:|" * len(methods),
    ]
    cells = {}
    for p in methods:
        row = []
        for q in methods:
            t = ev(f"cross-{p}-{q}")
            s = t.get("predator_score") if t else None
            cells[f"{p}-{q}"] = s
            row.append(f"{fmt(s['mean'])} ± {fmt(s['std'])}" if s else "–")
        out.append(f"| {LABEL[p]} | " + " | ".join(row) + " |")
    result["cross_predator_score"] = cells
    return out + [""]


def cross_paired_table(ev, methods, result):
    """The paper's two predator-prey claims, each as a paired difference of predator score on the
    same games against a baseline's own match (its predators against its prey)."""
    baselines = [m for m in methods if m != "atoc"]
    if "atoc" not in methods or not baselines:
        return []
    out = [
        "## Paired differences: ATOC against each baseline's own match",
        "",
        "Predator score on the same games, minus the baseline's predators against the baseline's"
        " prey (mean difference ± the half-width of its 95 % confidence interval; * marks an"
        " interval that excludes 0). *ATOC predators*: ATOC's predators take the baseline's"
        " predators' place (the paper: higher). *ATOC prey*: ATOC's prey take the baseline's prey's"
        " place (the paper: lower, the prey hold).",
        "",
        "| baseline | ATOC predators − baseline predators | ATOC prey − baseline prey |",
        "|---|---:|---:|",
    ]
    cells = {}
    for m in baselines:
        row = []
        for team in ["predators", "prey"]:
            t = ev(f"paired-atoc-{team}-{m}")
            d = (t or {}).get("paired_difference", {}).get("predator_score")
            cells[f"atoc-{team}-vs-{m}"] = d
            if d is None:
                row.append("–")
                continue
            sig = " *" if d["mean"] - d["ci95"] > 0 or d["mean"] + d["ci95"] < 0 else ""
            row.append(f"{fmt(d['mean'])} ± {fmt(d['ci95'])}{sig}")
        out.append(f"| {LABEL[m]} | " + " | ".join(row) + " |")
    result["paired_predator_score"] = cells
    return out + [""]


if __name__ == "__main__":
    main()
