"""Regenerate the pictures and numbers of docs/environments.md.

Writes, next to this file: one layout PNG per environment (``rlaf show -o``),
one DFA SVG per task, and ``stats.json`` with, per environment, the optimal
steps (exact, by ``rlaf solve``, for discrete envs; for continuous ones the
steps a replay of the grid optimum takes, an upper bound) and the success rate
of a uniformly random policy within the registered step limit.

    .venv/bin/python docs/figures/envs/make_figures.py [--episodes N]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import rlaf_learn  # noqa: F401  (registers the environments)
import rlaf_spec
from rlaf_learn.cli.envs import save_layout_png
from rlaf_learn.envs import ENVS, GridWorld
from rlaf_learn.envs.continuous import velocity_plan
from rlaf_learn.envs.registry import spec_path
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct, resolve_dfa
from rlaf_learn.tasks.solve import optimal_plan, optimal_steps
from rlaf_spec.render import to_svg

HERE = Path(__file__).resolve().parent


def slug(env_id: str) -> str:
    return env_id.removeprefix("rlaf/").removesuffix("-v0")


def random_success_discrete(product: TabularProduct, limit: int, episodes: int) -> float:
    rng = np.random.default_rng(0)
    s, q = product.reset(episodes)
    done = np.zeros(episodes, dtype=bool)
    for _ in range(limit):
        out = product.step(s, q, rng.integers(product.n_actions, size=episodes))
        done |= product.accepting[out.dfa_states]
        s, q = out.states, out.dfa_states
    return float(done.mean())


def random_success_gym(env_id: str, episodes: int) -> float:
    env = ProductWrapper(gym.make(env_id))
    env.action_space.seed(0)
    wins = 0
    for k in range(episodes):
        env.reset(seed=k)
        term = trunc = False
        while not (term or trunc):
            _, _, term, trunc, info = env.step(env.action_space.sample())
        wins += bool(info["accepted"])
    return wins / episodes


def replay_grid_plan(env_id: str, grid_product: TabularProduct) -> int | None:
    env = ProductWrapper(gym.make(env_id))
    env.reset(seed=0)
    for t, a in enumerate(velocity_plan(optimal_plan(grid_product)), start=1):
        _, _, term, _, info = env.step(a)
        if term:
            return t if info["accepted"] else None
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10000, help="random rollouts (discrete)")
    ap.add_argument("--episodes-continuous", type=int, default=500)
    args = ap.parse_args()
    stats = {}
    for task in sorted({e.task for e in ENVS.values()}):
        spec = rlaf_spec.load_spec(spec_path(next(i for i, e in ENVS.items() if e.task == task)))
        (HERE / f"{task}-dfa.svg").write_text(to_svg(spec.dfa, title=task))
    for env_id, e in ENVS.items():
        save_layout_png(env_id, HERE / f"{slug(env_id)}.png")
        dfa = resolve_dfa(None, env_id)
        row: dict[str, object] = {"task": e.task, "dfa_states": dfa.states,
                                  "max_episode_steps": e.max_episode_steps}
        if e.discrete:
            product = TabularProduct.from_env(env_id)
            row["optimal_steps"] = optimal_steps(product)
            row["random_success"] = random_success_discrete(product, e.max_episode_steps,
                                                            args.episodes)
            row["random_episodes"] = args.episodes
        else:
            layout = e.kwargs.get("layout", "warehouse")
            grid = TabularProduct(GridWorld(layout).model, dfa)
            row["grid_plan_steps"] = replay_grid_plan(env_id, grid)
            row["random_success"] = random_success_gym(env_id, args.episodes_continuous)
            row["random_episodes"] = args.episodes_continuous
        stats[env_id] = row
        print(env_id, row, flush=True)
    (HERE / "stats.json").write_text(json.dumps(stats, indent=2) + "\n")


if __name__ == "__main__":
    main()
