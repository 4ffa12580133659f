"""Environment speed: steps per second through gymnasium, and of the batched product.

Measures, in one run on one core:

- a plain gymnasium ``FrozenLake-v1`` step loop (``gym.make``, random actions,
  reset when the episode ends): the reference;
- every rlaf env through the gymnasium API (``gym.make``), bare and inside
  the :class:`~rlaf_learn.tasks.product.ProductWrapper`;
- the batched :class:`~rlaf_learn.tasks.product.TabularProduct` step of every
  discrete env at B = 1024 and 4096 (product steps per second = B x calls per
  second), and the flat-index gather agents can use instead.

Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/env_bench.py [--seconds 1.0] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import rlaf_learn  # noqa: F401  (registers the environments)
from rlaf_learn.envs import env_ids
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct


def rate(step: Callable[[], int], seconds: float) -> float:
    """Steps per second of ``step`` (which returns the number of steps it took)."""
    step()  # warm up
    n, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(50):
            n += step()
    return n / elapsed


def gym_loop(env: gym.Env, seed: int = 0) -> Callable[[], int]:
    """One gymnasium step with pre-drawn random actions, resetting at episode ends."""
    env.action_space.seed(seed)
    pool = [env.action_space.sample() for _ in range(4096)]
    env.reset(seed=seed)
    i = 0

    def step() -> int:
        nonlocal i
        _, _, term, trunc, _ = env.step(pool[i % 4096])
        i += 1
        if term or trunc:
            env.reset()
        return 1

    return step


def batched(product: TabularProduct, batch: int, flat: bool = False) -> Callable[[], int]:
    """One batched product step of ``batch`` copies, random actions from a pool."""
    rng = np.random.default_rng(0)
    pool = rng.integers(product.n_actions, size=(64, batch))
    s, q = product.reset(batch, rng, coverage=True)
    p = product.flat_index(s, q)
    nxt, reward = product.flat_next, product.flat_reward
    i = 0

    def step() -> int:
        nonlocal s, q, p, i
        a = pool[i % 64]
        i += 1
        if flat:
            r = reward[p, a]
            p = nxt[p, a]
            del r
        else:
            out = product.step(s, q, a)
            s, q = out.states, out.dfa_states
        return batch

    return step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--out", help="also write the markdown report to this file")
    args = ap.parse_args()
    sec = args.seconds

    lines = [
        "## Environments",
        "",
        f"Measured by `benchmarks/env_bench.py --seconds {sec}` on one core "
        f"({platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"numpy {np.__version__}, gymnasium {gym.__version__}; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start). Steps per second; "
        "every ratio compares numbers taken in the same run.",
        "",
    ]
    frozen = rate(gym_loop(gym.make("FrozenLake-v1")), sec)
    lines += [f"Reference: plain gymnasium `FrozenLake-v1` step loop: **{frozen:,.0f}** steps/s.",
              "", "| env | gym API | in ProductWrapper |", "|---|---:|---:|"]
    for env_id in env_ids():
        bare = rate(gym_loop(gym.make(env_id)), sec)
        wrapped = rate(gym_loop(ProductWrapper(gym.make(env_id))), sec)
        lines.append(f"| `{env_id}` | {bare:,.0f} | {wrapped:,.0f} |")
        print(lines[-1], flush=True)
    lines += ["", "Batched `TabularProduct.step(states, dfa_states, actions)` (product steps/s, "
              "and the ratio to the FrozenLake loop), and the flat gather "
              "`flat_next[p, a]`, `flat_reward[p, a]`:", "",
              "| env | B=1024 | x FrozenLake | B=4096 | x FrozenLake | flat B=4096 "
              "| x FrozenLake |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    worst = np.inf
    for env_id in env_ids(discrete=True):
        product = TabularProduct.from_env(env_id)
        r1 = rate(batched(product, 1024), sec)
        r4 = rate(batched(product, 4096), sec)
        rf = rate(batched(product, 4096, flat=True), sec)
        worst = min(worst, r1 / frozen, r4 / frozen)
        lines.append(f"| `{env_id}` | {r1:,.0f} | {r1 / frozen:,.0f}x | {r4:,.0f} | "
                     f"{r4 / frozen:,.0f}x | {rf:,.0f} | {rf / frozen:,.0f}x |")
        print(lines[-1], flush=True)
    lines += ["", f"Slowest batched grid product step: **{worst:,.0f}x** the FrozenLake loop "
              "(goal: at least 100x).", ""]
    report = "\n".join(lines)
    print(report)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(report)


if __name__ == "__main__":
    main()
