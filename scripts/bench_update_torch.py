#!/usr/bin/env python3
"""PyTorch baselines for `learner/update_2560`, `learner/update_n50_overlapping` and `model/infer_50`.

The same updates as `learner/benches/update.rs`, with the paper's sizes (obs 32, act 2, thought
128, encoder 256, policy [256, 128], critic [512, 256], bi-LSTM 64 per direction). Each update
runs the paper's two DDPG phases (agents that acted alone, then agents that communicated): a TD
target from the target networks, a critic Adam step and an actor Adam step through mu_II, the
channel and mu_I; then both targets move by tau. Written the way a PyTorch user writes DDPG
(targets under no_grad, zero_grad/backward/step, Adam with eps=1e-8, the critic frozen with
`requires_grad_(False)` during the actor step as Spinning Up's DDPG does: the Rust actor step
also goes through a no-grad copy of the critic), not tuned further.

- `update_2560`: B = 2560 rows, 1,920 acting alone and 640 in 160 disjoint groups of 4.
- `update_n50_overlapping`: a minibatch shaped like a real N=50 run's: 52 joint steps of 50
  agents, initiators drawn with p = 0.45, each taking its 3 nearest agents (`overlapping_groups`
  of update.rs, ported to numpy: the same logic, not the same random numbers; the default --seed
  draws a batch of the Rust batch's printed shape, with 7 waves where a typical draw has 8-10).
  Groups overlap, so the channel keeps the paper's sequential semantics: an agent in several
  groups enters each later group with the thought the earlier one gave it. As in the Rust plan
  (model/src/plan.rs), the groups are scheduled into waves of disjoint groups; each wave is one
  `nn.LSTM(bidirectional)` call over its groups (padded, packed if group sizes differ), and
  `index_select`/`index_copy` thread the thoughts from wave to wave.
- `infer_50`: the rollout forward of `model/benches/model.rs`: 50 agents, thoughts, attention
  probabilities, the channel over 12 groups of 4, actions, under inference_mode.

Agents in no group get h~ by `--lone` (the Rust `net.lone`): `channel` (default, as the Rust
benches now run: each such row through the channel as a sequence of one) or `identity` (h~ = h,
the arithmetic of the figures taken before 2026-12-15).

    python3 scripts/bench_update_torch.py                  # all three, 2 threads, 30 reps
    python3 scripts/bench_update_torch.py --threads 1 2 --reps 30 --bench update_n50_overlapping
Prints the n50 batch's shape, the matmul multiply-adds of each update, then medians and
quartiles in ms per bench and thread count.
"""

import argparse
import copy
import os
import statistics
import time

import numpy as np
import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

OBS, ACT, TH, ENC, POL, CRIT, HID = 32, 2, 128, 256, (256, 128), (512, 256), 64
GAMMA, TAU, LR, EPS = 0.96, 0.001, 1e-3, 1e-8
# update_2560: 40 joint steps x 64 agents, 4 groups of 4 per step.
SOLO, GROUPS, GROUP = 1920, 160, 4
# update_n50_overlapping: 52 joint steps x 50 agents, p = 0.45, 3 nearest.
N50_STEPS, N50_AGENTS, N50_P, N50_M = 52, 50, 0.45, 3
BENCHES = ("update_2560", "update_n50_overlapping", "infer_50")


# ---------------------------------------------------------------------------------------------
# Groups and their waves (ports of model/src/grouping.rs, learner/src/batch.rs, model/src/plan.rs)


def form_groups(probs, initiators, fields, m):
    """`atoc_model::form_groups`: initiators by decreasing p (ties by index), each taking up to m
    collaborators (unselected first, then selected by others, then other initiators; nearest
    first in each class), listed by distance after the initiator."""
    n = len(probs)
    order = sorted((i for i in range(n) if initiators[i]), key=lambda i: (-probs[i], i))
    selected = [False] * n
    groups = []
    for i in order:
        cands = []
        seen = set()
        for j, d in fields[i]:
            if j >= n or j == i or j in seen or not np.isfinite(d):
                continue
            seen.add(j)
            cls = 2 if initiators[j] else (1 if selected[j] else 0)
            cands.append((cls, d, j))
        cands.sort()
        cands = sorted(cands[:m], key=lambda c: (c[1], c[2]))
        if not cands:
            continue
        for _, _, j in cands:
            selected[j] = True
        groups.append([i] + [j for _, _, j in cands])
    return groups


def overlapping_groups(rng, n, p):
    """update.rs `overlapping_groups`: agents uniform in [-1, 1]^2, field = the 3 nearest others,
    initiators Bernoulli(p), all with attention probability p."""
    pos = rng.uniform(-1.0, 1.0, (n, 2))
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    np.fill_diagonal(d, np.inf)
    nearest = np.argsort(d, axis=1, kind="stable")[:, :3]
    fields = [[(int(j), float(d[i, j])) for j in nearest[i]] for i in range(n)]
    initiators = rng.random(n) < p
    return form_groups([p] * n, initiators, fields, 3)


def split_atoc(step_groups, n_agents):
    """`batch::split` for ATOC: per joint step, agents in any group become communicating rows
    (in order of first appearance), the rest solo rows; groups rewritten to comm-row indices."""
    solo_rows, comm_rows, groups = 0, 0, []
    for gs in step_groups:
        row_of = {}
        for g in gs:
            for a in g:
                if a not in row_of:
                    row_of[a] = comm_rows + len(row_of)
        comm_rows += len(row_of)
        solo_rows += n_agents - len(row_of)
        groups.extend([row_of[a] for a in g] for g in gs)
    return solo_rows, comm_rows, groups


class Wave:
    """One batched channel call: `groups` disjoint sequences, padded to `steps`."""

    def __init__(self, groups):
        self.groups, self.steps = len(groups), max(len(g) for g in groups)
        lengths = [len(g) for g in groups]
        # Padding reads row 0; packing keeps it out of every real output.
        self.gather = torch.tensor([r for g in groups for r in g + [0] * (self.steps - len(g))])
        self.members = torch.tensor([r for g in groups for r in g])
        ragged = min(lengths) != self.steps
        self.lengths = torch.tensor(lengths) if ragged else None
        self.real = torch.tensor([k * self.steps + p for k, g in enumerate(groups) for p in range(len(g))]) if ragged else None


class GroupPlan:
    """`CommPlan::groups`: a group goes into the first wave after every earlier group it shares a
    row with, so a wave's groups are disjoint and each row meets its groups in their order."""

    def __init__(self, groups, n_rows):
        next_free = [0] * n_rows
        wave_of = []
        for g in groups:
            w = max(next_free[m] for m in g)
            for m in g:
                next_free[m] = w + 1
            wave_of.append(w)
        n_waves = max(wave_of, default=-1) + 1
        self.waves = [Wave([g for g, gw in zip(groups, wave_of) if gw == w]) for w in range(n_waves)]
        grouped = {m for g in groups for m in g}
        lone = [r for r in range(n_rows) if r not in grouped]
        self.lone = torch.tensor(lone) if lone else None
        self.n_rows, self.slots = n_rows, sum(len(g) for g in groups)


# ---------------------------------------------------------------------------------------------
# Networks


class Actor(nn.Module):
    def __init__(self, lone):
        super().__init__()
        self.lone = lone
        self.enc = nn.Sequential(nn.Linear(OBS, ENC), nn.ReLU(), nn.Linear(ENC, TH), nn.ReLU())
        self.channel = nn.LSTM(TH, HID, batch_first=True, bidirectional=True)
        self.policy = nn.Sequential(
            nn.Linear(2 * TH, POL[0]), nn.ReLU(), nn.Linear(POL[0], POL[1]), nn.ReLU(), nn.Linear(POL[1], ACT), nn.Tanh()
        )

    def alone(self, h):
        """h~ of rows in no group: a sequence of one through the channel, or h itself."""
        if self.lone == "identity":
            return h
        return self.channel(h.unsqueeze(1))[0].squeeze(1)

    def integrate(self, h, plan):
        if plan is None:  # the solo phase: every row alone
            return self.alone(h)
        cur = h
        for w in plan.waves:
            x = cur.index_select(0, w.gather).view(w.groups, w.steps, TH)
            if w.lengths is None:
                out = self.channel(x)[0]
            else:
                packed = pack_padded_sequence(x, w.lengths, batch_first=True, enforce_sorted=False)
                out = pad_packed_sequence(self.channel(packed)[0], batch_first=True, total_length=w.steps)[0]
            out = out.reshape(-1, TH)
            if w.real is not None:
                out = out.index_select(0, w.real)
            cur = cur.index_copy(0, w.members, out)
        if plan.lone is not None and self.lone != "identity":
            cur = cur.index_copy(0, plan.lone, self.alone(h.index_select(0, plan.lone)))
        return cur

    def forward(self, obs, plan):
        h = self.enc(obs)
        return self.policy(torch.cat([h, self.integrate(h, plan)], 1))


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(OBS + ACT, CRIT[0]), nn.ReLU(), nn.Linear(CRIT[0], CRIT[1]), nn.ReLU(), nn.Linear(CRIT[1], 1)
        )

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], 1))


class Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(TH, 64), nn.ReLU(), nn.Linear(64, 1), nn.Sigmoid())

    def forward(self, h):
        return self.net(h)


# ---------------------------------------------------------------------------------------------
# The update


def phase_data(rows):
    return (torch.rand(rows, OBS) * 2 - 1, torch.rand(rows, ACT) * 2 - 1, torch.rand(rows, 1) * 2 - 1,
            torch.rand(rows, OBS) * 2 - 1, torch.ones(rows, 1))


def make_update(solo_rows, comm_rows, plan, lone):
    actor, critic = Actor(lone), Critic()
    t_actor, t_critic = copy.deepcopy(actor), copy.deepcopy(critic)
    for t in (t_actor, t_critic):
        t.requires_grad_(False)
    opt_a = torch.optim.Adam(actor.parameters(), lr=LR, eps=EPS)
    opt_c = torch.optim.Adam(critic.parameters(), lr=LR, eps=EPS)
    phases = [(phase_data(n), p) for n, p in ((solo_rows, None), (comm_rows, plan)) if n > 0]
    pairs = [(pt, p) for t, s in ((t_actor, actor), (t_critic, critic)) for pt, p in zip(t.parameters(), s.parameters())]

    def phase(data, plan):
        obs, act, r, obs2, not_done = data
        with torch.no_grad():
            y = r + GAMMA * not_done * t_critic(obs2, t_actor(obs2, plan))
        q = critic(obs, act)
        closs = (q - y).pow(2).mean()
        opt_c.zero_grad()
        closs.backward()
        opt_c.step()
        critic.requires_grad_(False)  # no weight gradients for the critic in the actor step
        aloss = -critic(obs, actor(obs, plan)).mean()
        opt_a.zero_grad()
        aloss.backward()
        opt_a.step()
        critic.requires_grad_(True)
        return closs.item(), q.mean().item(), aloss.item()  # read back, as the Rust stats are

    def update():
        for data, p in phases:
            phase(data, p)
        with torch.no_grad():
            for pt, p in pairs:
                pt.mul_(1 - TAU).add_(p, alpha=TAU)

    return update


def update_macs(solo_rows, comm_rows, plan, lone):
    """Matmul multiply-adds of one update, counted as the Rust code does them (its LSTM skips
    h0·W_hh at each sequence's first step; PyTorch's multiplies the zero state too: the second
    number). Per row: target forward, online forward and backward (weights + inputs, no input
    gradient for the first layer of the critic step or of the encoder), critic frozen in the
    actor step."""
    enc = OBS * ENC + ENC * TH
    pol = 2 * TH * POL[0] + POL[0] * POL[1] + POL[1] * ACT
    crit = (OBS + ACT) * CRIT[0] + CRIT[0] * CRIT[1] + CRIT[1]
    ih, hh = 2 * TH * 4 * HID, 2 * HID * 4 * HID  # both directions, per position

    def chan(rows, p):
        rust = torch_ = 0
        if p is None:
            return (rows * ih, rows * (ih + hh)) if lone == "channel" else (0, 0)
        for w in p.waves:
            rust += w.steps * w.groups * ih + (w.steps - 1) * w.groups * hh
            torch_ += w.steps * w.groups * (ih + hh)
        if p.lone is not None and lone == "channel":
            rust += len(p.lone) * ih
            torch_ += len(p.lone) * (ih + hh)
        return rust, torch_

    out = [0, 0]
    for rows, p in ((solo_rows, None), (comm_rows, plan)):
        for k, c in enumerate(chan(rows, p)):
            fwd_a = rows * (enc + pol) + c
            # actor: target fwd, fwd, bwd (2x less encoder input grads); critic: target fwd,
            # critic step fwd + bwd (2x less first-layer input grads), actor step fwd + input grads.
            out[k] += 4 * fwd_a - rows * OBS * ENC + rows * (6 * crit - (OBS + ACT) * CRIT[0])
    return out


def make_infer(lone):
    actor, attention = Actor(lone), Attention()
    obs = torch.rand(50, OBS) * 2 - 1
    plan = GroupPlan([[4 * g + k for k in range(4)] for g in range(12)], 50)  # 2 agents alone

    def infer():
        with torch.inference_mode():
            h = actor.enc(obs)
            p = attention(h)
            a = actor.policy(torch.cat([h, actor.integrate(h, plan)], 1))
            return p.tolist(), a.tolist()

    return infer


def n50_batch(seed):
    rng = np.random.default_rng(seed)
    steps = [overlapping_groups(rng, N50_AGENTS, N50_P) for _ in range(N50_STEPS)]
    solo, comm, groups = split_atoc(steps, N50_AGENTS)
    return solo, comm, groups


def measure(f, reps, warm=5):
    for _ in range(warm):
        f()
    ms = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ms.append((time.perf_counter() - t) * 1e3)
    q = statistics.quantiles(ms, n=4) if len(ms) > 1 else [ms[0]] * 3
    return f"median {statistics.median(ms):.3f} ms (quartiles {q[0]:.3f}-{q[2]:.3f}, {reps} reps)"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[2])
    ap.add_argument("--reps", type=int, default=30, help="timed updates per bench (infer_50: 50x as many forwards)")
    ap.add_argument("--warmup", type=int, default=5, help="untimed updates first (infer_50: 50x)")
    ap.add_argument("--bench", nargs="+", choices=BENCHES, default=list(BENCHES))
    ap.add_argument("--lone", choices=("channel", "identity"), default="channel", help="h~ of agents in no group")
    # 771: a draw of the same shape as the Rust bench's (2,600 rows, ~2,300 communicating, ~1,185
    # groups, 7 waves); the generator's median is 9 waves, and 7 comes up in ~2-3 % of draws.
    ap.add_argument("--seed", type=int, default=771, help="numpy seed of the n50 group structure")
    args = ap.parse_args()
    torch.manual_seed(1)
    print(f"torch {torch.__version__}, numpy {np.__version__}, {torch.get_num_interop_threads()} interop threads, lone={args.lone}")
    load, cores = os.getloadavg()[0], os.cpu_count()
    if load > 0.5 * cores:
        # Seen on the 2-core machine at load 10: with 2 threads, OpenMP's spin-waiting workers
        # lost their cores to other processes and updates took 20-50x longer (19 s, not 0.5 s).
        print(f"warning: load average {load:.1f} on {cores} cores: timings are not comparable; with several "
              f"threads on a loaded host set OMP_WAIT_POLICY=PASSIVE (now {os.environ.get('OMP_WAIT_POLICY', 'unset')})")

    shapes = {}
    if "update_2560" in args.bench:
        plan = GroupPlan([[GROUP * g + k for k in range(GROUP)] for g in range(GROUPS)], GROUPS * GROUP)
        shapes["update_2560"] = (SOLO, GROUPS * GROUP, plan)
    if "update_n50_overlapping" in args.bench:
        solo, comm, groups = n50_batch(args.seed)
        plan = GroupPlan(groups, comm)
        print(
            f"n50_overlapping: {solo + comm} rows, {comm} communicating, {len(groups)} groups, "
            f"{plan.slots} group slots, {len(plan.waves)} waves "
            f"(groups per wave {[w.groups for w in plan.waves]}, sizes {sorted({len(g) for g in groups})})"
        )
        shapes["update_n50_overlapping"] = (solo, comm, plan)
    for name, (solo, comm, plan) in shapes.items():
        rust, pt = update_macs(solo, comm, plan, args.lone)
        print(f"{name}: {rust / 1e9:.2f} G matmul multiply-adds per update as Rust counts them ({pt / 1e9:.2f} G in PyTorch's LSTM)")

    for n in args.threads:
        torch.set_num_threads(n)
        for name in args.bench:
            if name == "infer_50":
                r = measure(make_infer(args.lone), 50 * args.reps, warm=50 * args.warmup)
            else:
                r = measure(make_update(*shapes[name], args.lone), args.reps, warm=args.warmup)
            print(f"threads={n}: {name} {r}", flush=True)


if __name__ == "__main__":
    main()
