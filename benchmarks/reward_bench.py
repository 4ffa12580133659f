"""Reward-stage speed: rollouts, DFA scores, preferences and the table reward model.

Measures, on one core, for every discrete env (or ``--env``) the static
variant's reward stage at the prototype's size (DESIGN 5.1): ``--segments``
coverage segments of ``--length`` steps from a random policy, 10 pairs a
segment, then :func:`~rlaf_learn.feedback.reward_model.train_reward` with the hinge
loss and with Bradley-Terry (best and median of ``--runs``, after a warm-up),
with the held-out preference accuracy. ``--loop`` also times one epoch of the
same training written as a Python loop over pairs (DESIGN 5.1, trap 3) and
scales it to the configured epochs.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/reward_bench.py [--env rlaf/IronSword-v0]
        [--segments 3000] [--length 30] [--runs 3] [--loop] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import torch

import rlaf_learn  # noqa: F401  (registers the environments)
from rlaf_learn.envs.registry import ENVS
from rlaf_learn.feedback.preferences import Preferences, preferences, split
from rlaf_learn.feedback.reward_model import RewardConfig, TableReward, hinge_loss, train_reward
from rlaf_learn.feedback.scoring import subtask_scores
from rlaf_learn.feedback.trajectories import Segments, rollout_segments
from rlaf_learn.tasks.product import TabularProduct


def loop_epoch_seconds(product: TabularProduct, seg: Segments, prefs: Preferences,
                       config: RewardConfig) -> float:
    """One epoch of hinge training with a Python loop over the pairs of each batch."""
    train, _ = split(prefs, config.holdout, np.random.default_rng(config.seed))
    train = train[train.strict]
    model = TableReward.for_product(product)
    opt = torch.optim.SGD(model.parameters(), lr=config.lr)
    flat = torch.from_numpy(seg.flat_sa(product))
    disc = config.gamma ** torch.arange(seg.length, dtype=torch.float32)
    t0 = time.perf_counter()
    for b in range(0, len(train), config.batch_size):
        losses = []
        for i in range(b, min(b + config.batch_size, len(train))):
            r1 = model(flat[train.first[i]]) @ disc
            r2 = model(flat[train.second[i]]) @ disc
            losses.append(hinge_loss(r1.view(1), r2.view(1),
                                     torch.tensor([float(train.label[i])]), config.margin))
        opt.zero_grad()
        torch.stack(losses).mean().backward()
        opt.step()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", action="append", help="env id (repeatable); default: all discrete")
    ap.add_argument("--segments", type=int, default=3000)
    ap.add_argument("--length", type=int, default=30)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--loop", action="store_true", help="also time a Python loop over pairs")
    ap.add_argument("--out", help="also write the table as Markdown here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    envs = args.env or [i for i, e in ENVS.items() if e.discrete]
    lines = [f"Reward stage, {args.segments} coverage segments x {args.length} steps, "
             f"{10 * args.segments} pairs, one core ({platform.processor() or platform.machine()}, "
             f"torch {torch.__version__}, {os.cpu_count()} CPUs)", "",
             "| env | product S x Q x A | rollout ms | score ms | pairs ms | "
             "hinge s (best / median) | held-out acc | BT s (best / median) | held-out acc |",
             "|---|---|---|---|---|---|---|---|---|"]
    print(lines[0])
    for env in envs:
        p = TabularProduct.from_env(env)
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        seg = rollout_segments(p, args.segments, args.length, rng)
        t_roll = time.perf_counter() - t0
        t0 = time.perf_counter()
        scores = subtask_scores(p, seg)
        t_score = time.perf_counter() - t0
        t0 = time.perf_counter()
        prefs = preferences(scores, 10 * args.segments, rng)
        t_pairs = time.perf_counter() - t0
        cells = []
        for loss in ("hinge", "bt"):
            config = RewardConfig(loss=loss)
            train_reward(p, seg, prefs, config)  # warm-up
            fits = [train_reward(p, seg, prefs, config) for _ in range(args.runs)]
            times = [f.seconds for f in fits]
            cells += [f"{min(times):.3f} / {statistics.median(times):.3f}",
                      f"{fits[-1].heldout_accuracy:.3f}"]
        row = (f"| {env} | {p.n_env_states} x {p.n_dfa_states} x {p.n_actions} | "
               f"{1e3 * t_roll:.1f} | {1e3 * t_score:.1f} | {1e3 * t_pairs:.1f} | "
               + " | ".join(cells) + " |")
        lines.append(row)
        print(row, flush=True)
        if args.loop:
            config = RewardConfig()
            one = loop_epoch_seconds(p, seg, prefs, config)
            note = (f"  {env}: Python loop over pairs, one epoch {one:.2f} s, "
                    f"x{config.epochs} epochs = {one * config.epochs:.1f} s")
            lines.append("")
            lines.append(note)
            print(note, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
