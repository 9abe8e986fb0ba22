#!/usr/bin/env python3
"""PyTorch baselines for `learner/update_2560` and `model/infer_50`, run on the same machine.

The same update as `learner/benches/update.rs`: B = 2560 agent samples (obs 32, act 2, paper
sizes), 1,920 acting alone and 640 in 160 groups of 4 through the bi-LSTM channel. Each of the
two phases does a TD target from the target networks, a critic Adam step and an actor Adam step
through mu_II, the channel and mu_I; then both targets move by tau. Written the way a PyTorch
user writes DDPG (targets under no_grad, zero_grad/backward/step), not tuned further.

`infer_50` is the rollout forward of `model/benches/model.rs`: 50 agents, thoughts, attention
probabilities, the channel over 12 groups of 4 (the other 2 agents keep h~ = h), actions, under
inference_mode.

    python3 scripts/bench_update_torch.py --threads 1 2 --reps 30
Prints medians and quartiles in ms, per thread count given.
"""

import argparse
import copy
import statistics
import time

import torch
from torch import nn

OBS, ACT, TH, HID = 32, 2, 128, 64
SOLO, GROUPS, GROUP = 1920, 160, 4
GAMMA, TAU, LR = 0.96, 0.001, 1e-3


class Actor(nn.Module):
    def __init__(self):
        super().__init__()
        self.enc = nn.Sequential(nn.Linear(OBS, 256), nn.ReLU(), nn.Linear(256, TH), nn.ReLU())
        self.channel = nn.LSTM(TH, HID, batch_first=True, bidirectional=True)
        self.policy = nn.Sequential(
            nn.Linear(2 * TH, 256), nn.ReLU(), nn.Linear(256, 128), nn.ReLU(), nn.Linear(128, ACT), nn.Tanh()
        )

    def forward(self, obs, grouped):
        h = self.enc(obs)
        if grouped:  # rows are group-major: [groups * 4, TH] -> sequences of 4
            h_tilde, _ = self.channel(h.view(-1, GROUP, TH))
            h_tilde = h_tilde.reshape(-1, TH)
        else:
            h_tilde = h
        return self.policy(torch.cat([h, h_tilde], 1))


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(OBS + ACT, 512), nn.ReLU(), nn.Linear(512, 256), nn.ReLU(), nn.Linear(256, 1))

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], 1))


def phase_data(rows):
    return (torch.rand(rows, OBS) * 2 - 1, torch.rand(rows, ACT) * 2 - 1, torch.rand(rows, 1) * 2 - 1,
            torch.rand(rows, OBS) * 2 - 1, torch.ones(rows, 1))


def make_update():
    actor, critic = Actor(), Critic()
    t_actor, t_critic = copy.deepcopy(actor), copy.deepcopy(critic)
    opt_a = torch.optim.Adam(actor.parameters(), lr=LR)
    opt_c = torch.optim.Adam(critic.parameters(), lr=LR)
    phases = [(phase_data(SOLO), False), (phase_data(GROUPS * GROUP), True)]

    def phase(data, grouped):
        obs, act, r, obs2, not_done = data
        with torch.no_grad():
            y = r + GAMMA * not_done * t_critic(obs2, t_actor(obs2, grouped))
        closs = (critic(obs, act) - y).pow(2).mean()
        opt_c.zero_grad()
        closs.backward()
        opt_c.step()
        aloss = -critic(obs, actor(obs, grouped)).mean()
        opt_a.zero_grad()
        aloss.backward()
        opt_a.step()

    def update():
        for data, grouped in phases:
            phase(data, grouped)
        with torch.no_grad():
            for t, s in ((t_actor, actor), (t_critic, critic)):
                for pt, p in zip(t.parameters(), s.parameters()):
                    pt.mul_(1 - TAU).add_(p, alpha=TAU)

    return update


class Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(TH, 64), nn.ReLU(), nn.Linear(64, 1), nn.Sigmoid())

    def forward(self, h):
        return self.net(h)


def make_infer():
    actor, attention = Actor(), Attention()
    obs = torch.rand(50, OBS) * 2 - 1

    def infer():
        with torch.inference_mode():
            h = actor.enc(obs)
            p = attention(h)
            grouped, _ = actor.channel(h[:48].view(12, GROUP, TH))
            h_tilde = torch.cat([grouped.reshape(48, TH), h[48:]], 0)
            a = actor.policy(torch.cat([h, h_tilde], 1))
            return p.tolist(), a.tolist()

    return infer


def measure(f, reps, warm=5):
    for _ in range(warm):
        f()
    ms = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        ms.append((time.perf_counter() - t) * 1e3)
    q = statistics.quantiles(ms, n=4)
    return f"median {statistics.median(ms):.3f} ms (quartiles {q[0]:.3f}-{q[2]:.3f})"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--reps", type=int, default=30)
    args = ap.parse_args()
    torch.manual_seed(1)
    print(f"torch {torch.__version__}, {torch.get_num_interop_threads()} interop threads")
    for n in args.threads:
        torch.set_num_threads(n)
        print(f"threads={n}: update_2560 {measure(make_update(), args.reps)}")
        print(f"threads={n}: infer_50 {measure(make_infer(), 50 * args.reps, warm=50)}")


if __name__ == "__main__":
    main()
