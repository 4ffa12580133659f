"""Our TD3 against stable-baselines3's TD3: throughput, and success at equal env steps.

Both train on the same product MDP, one after the other in this process, with
the same settings: ``rlaf/BuildingBridgeContinuous-v0`` (or ``--env``) times its
default spec, the ``known`` DFA reward, MLPs of ``--hidden`` for the actor and
each critic, batch ``--batch``, one gradient update per env step, the same
learning starts, tau, noise, gamma and learning rate, one torch thread. SB3 sees
``ProductWrapper(observation="flat", reward="known")`` (the env observation and
the one-hot DFA state, the same information), ours ``observation="dict"`` with
the reward as a replay reward function.

``--rounds R`` repeats the pair R times, alternating ours and SB3 (the machine
is shared: load drifts), and reports the median of each figure and of the
per-round ratios. Printed, per library and as ratios (ours / SB3):

- env steps per second of the whole training loop (acting, storing, updating);
- gradient updates per second alone, from the filled buffer;
- greedy success rate and mean ``known`` return over ``--eval`` episodes after
  ``--steps`` env steps (the same for both).

``--probe`` also times our updates alone at 1 and 2 torch threads and at
hidden widths 128 and 256 (the reasons for the defaults; two threads get a
tenth of the updates, as the 2-thread runs are very slow on a loaded machine).

Usage::

    .venv/bin/python benchmarks/td3_bench.py [--env rlaf/BuildingBridgeContinuous-v0]
        [--steps 20000] [--updates 2000] [--eval 20] [--rounds 1] [--seed 0] [--probe]
        [--out FILE.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

import rlaf_learn  # noqa: F401  (registers the environments)
from rlaf_learn.agents.replay import letter_reward
from rlaf_learn.agents.td3 import TD3, TD3Config
from rlaf_learn.tasks.ground_truth import known_reward_function
from rlaf_learn.tasks.product import ProductWrapper

try:
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.noise import NormalActionNoise
except ImportError as exc:  # an optional extra
    raise SystemExit("benchmarks/td3_bench.py needs stable-baselines3: "
                     "pip install -e '.[sb3]'") from exc


def our_run(args: argparse.Namespace, hidden: tuple[int, ...]) -> dict[str, Any]:
    product = ProductWrapper(gym.make(args.env), observation="dict")
    known = known_reward_function(product.dfa)
    config = TD3Config(hidden=hidden, batch_size=args.batch, learning_starts=args.starts,
                       buffer_size=max(args.steps, 1) + 1000)
    agent = TD3(product, config, letter_reward(product.dfa, lambda q, l, q2: known(q, l)),
                np.random.default_rng(args.seed))
    t0 = time.perf_counter()
    agent.run(product, args.steps)
    train_s = time.perf_counter() - t0
    steps, updates = agent.env_steps, agent.n_updates
    t0 = time.perf_counter()
    for _ in range(args.updates):
        agent._update()
        agent.n_updates += 1
    update_s = time.perf_counter() - t0
    ev = agent.evaluate(product, args.eval, np.random.default_rng(args.seed + 1))
    return {"env_steps": steps, "updates": updates, "train_s": train_s,
            "steps_per_s": steps / train_s, "updates_per_s": args.updates / update_s,
            "success": ev.success_rate, "true_return": ev.mean_true_return}


def sb3_run(args: argparse.Namespace, hidden: tuple[int, ...]) -> dict[str, Any]:
    env = ProductWrapper(gym.make(args.env), observation="flat", reward="known")
    n = int(np.prod(env.action_space.shape))
    model = SB3TD3("MlpPolicy", env, learning_rate=1e-3, buffer_size=max(args.steps, 1) + 1000,
                   learning_starts=args.starts, batch_size=args.batch, tau=0.005, gamma=0.99,
                   train_freq=1, gradient_steps=1, policy_delay=2, target_policy_noise=0.2,
                   target_noise_clip=0.5, action_noise=NormalActionNoise(np.zeros(n),
                                                                         0.1 * np.ones(n)),
                   policy_kwargs={"net_arch": list(hidden)}, seed=args.seed, device="cpu",
                   verbose=0)
    t0 = time.perf_counter()
    model.learn(args.steps)
    train_s = time.perf_counter() - t0
    steps, updates = model.num_timesteps, model._n_updates
    t0 = time.perf_counter()
    model.train(gradient_steps=args.updates, batch_size=args.batch)
    update_s = time.perf_counter() - t0
    rng = np.random.default_rng(args.seed + 1)
    success, returns = [], []
    limit = env.spec.max_episode_steps if env.spec is not None else 1000
    for _ in range(args.eval):
        obs, info = env.reset(seed=int(rng.integers(2**31)))
        total, ended, n_steps = 0.0, bool(info["accepted"] or info["rejected"]), 0
        while not ended:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            total += float(info["known_reward"])
            n_steps += 1
            ended = terminated or truncated or n_steps >= (limit or 1000)
        success.append(bool(info["accepted"]))
        returns.append(total)
    return {"env_steps": steps, "updates": updates, "train_s": train_s,
            "steps_per_s": steps / train_s, "updates_per_s": args.updates / update_s,
            "success": float(np.mean(success)), "true_return": float(np.mean(returns))}


def probe(args: argparse.Namespace) -> list[str]:
    """Our updates per second alone at 1 and 2 threads, hidden 128 and 256."""
    lines = ["", "| torch threads | hidden | our updates/s |", "|---|---|---|"]
    product = ProductWrapper(gym.make(args.env), observation="dict")
    known = known_reward_function(product.dfa)
    for hidden in ((128, 128), (256, 256)):
        agent = TD3(product, TD3Config(hidden=hidden, batch_size=args.batch,
                                       learning_starts=10**9, buffer_size=5000),
                    letter_reward(product.dfa, lambda q, l, q2: known(q, l)),
                    np.random.default_rng(args.seed))
        agent.run(product, 2000)  # random actions only: a filled buffer
        for threads in (1, 2):
            torch.set_num_threads(threads)
            n = max(20, args.updates // (2 if threads == 1 else 20))
            for _ in range(20):
                agent._update()
            t0 = time.perf_counter()
            for _ in range(n):
                agent._update()
            rate = n / (time.perf_counter() - t0)
            lines.append(f"| {threads} | {hidden[0]}x{len(hidden)} | {rate:,.0f} |")
            print(lines[-1], flush=True)
    torch.set_num_threads(1)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="rlaf/BuildingBridgeContinuous-v0")
    ap.add_argument("--steps", type=int, default=20_000, help="env steps of each training run")
    ap.add_argument("--updates", type=int, default=2_000, help="updates of the updates-only timing")
    ap.add_argument("--eval", type=int, default=20, help="greedy evaluation episodes")
    ap.add_argument("--hidden", default="128,128")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--starts", type=int, default=1_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rounds", type=int, default=1, help="ours/SB3 pairs, alternating")
    ap.add_argument("--probe", action="store_true", help="also time threads and widths")
    ap.add_argument("--out", help="also write the table as Markdown here")
    args = ap.parse_args()
    hidden = tuple(int(h) for h in args.hidden.split(","))
    torch.set_num_threads(1)
    import stable_baselines3

    load0 = os.getloadavg()[0]
    runs: list[tuple[dict[str, Any], dict[str, Any]]] = []
    for r in range(args.rounds):
        ours = our_run(args, hidden)
        print(f"round {r} ours", {k: round(v, 3) for k, v in ours.items()}, flush=True)
        sb3 = sb3_run(args, hidden)
        print(f"round {r} sb3 ", {k: round(v, 3) for k, v in sb3.items()}, flush=True)
        runs.append((ours, sb3))
    head = (f"TD3 on {args.env} x its spec, known reward, hidden {args.hidden}, batch "
            f"{args.batch}, 1 update per env step, {args.steps} env steps, one torch thread, "
            f"{args.rounds} round(s), medians ({platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} CPUs, torch {torch.__version__}, stable-baselines3 "
            f"{stable_baselines3.__version__}, load {load0:.1f} at the start, "
            f"{os.getloadavg()[0]:.1f} at the end)")
    ours = {k: statistics.median(o[k] for o, _ in runs) for k in runs[0][0]}
    sb3 = {k: statistics.median(s[k] for _, s in runs) for k in runs[0][1]}
    lines = [head, "", "| | ours | stable-baselines3 | ours / SB3 |", "|---|---|---|---|"]
    for key, label in (("steps_per_s", "env steps/s (training loop, 1 update a step)"),
                       ("updates_per_s", "gradient updates/s (updates alone)")):
        ratio = statistics.median(o[key] / s[key] for o, s in runs)
        lines.append(f"| {label} | {ours[key]:,.0f} | {sb3[key]:,.0f} | **{ratio:.2f}x** |")
    lines.append(f"| training wall time, s | {ours['train_s']:.1f} | {sb3['train_s']:.1f} | "
                 f"{ours['train_s'] / sb3['train_s']:.2f} |")
    lines.append(f"| greedy success after {args.steps} steps ({args.eval} episodes) | "
                 f"{ours['success']:.2f} | {sb3['success']:.2f} | |")
    lines.append(f"| greedy mean known return | {ours['true_return']:.2f} | "
                 f"{sb3['true_return']:.2f} | |")
    if args.probe:
        lines += probe(args)
    print("\n".join(lines))
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
