"""The exact planner, the tasks' difficulty, and the `rlaf envs/show/solve` commands."""

from __future__ import annotations

import itertools
import json
from collections import deque
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

import rlaf_learn  # noqa: F401  (registers the environments)
import rlaf_spec
from rlaf_learn.cli import main
from rlaf_learn.envs import GridWorld, env_ids
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct
from rlaf_learn.tasks.solve import optimal_plan, optimal_steps, solve, steps_to_acceptance
from rlaf_spec.analysis import distances

DISCRETE = env_ids(discrete=True)


def _naive_bfs(product: TabularProduct) -> int | None:
    """Shortest path with dict-based BFS and dfa.step: independent of the arrays."""
    m, dfa = product.model, product.dfa
    s0 = m.initial
    start = (s0, dfa.step(dfa.initial, m.labels(s0)))
    seen = {start: 0}
    queue = deque([start])
    while queue:
        s, q = queue.popleft()
        if q in dfa.accepting:
            return seen[(s, q)]
        for a in range(m.n_actions):
            s2 = int(m.transitions[s, a])
            nxt = (s2, dfa.step(q, m.labels(s2)))
            if nxt not in seen:
                seen[nxt] = seen[(s, q)] + 1
                queue.append(nxt)
    return None


def _brute_force(product: TabularProduct, max_len: int) -> int | None:
    """Try every action sequence of length 1, 2, ... max_len; the first that accepts wins."""
    for n in range(1, max_len + 1):
        seqs = np.array(list(itertools.product(range(product.n_actions), repeat=n)))
        s, q = product.reset(len(seqs))
        for t in range(n):
            out = product.step(s, q, seqs[:, t])
            s, q = out.states, out.dfa_states
            if product.accepting[q].any():
                return t + 1
    return None


@pytest.mark.parametrize("env_id", DISCRETE)
def test_every_discrete_task_is_solvable_and_real(tabular: Callable[[str], TabularProduct],
                                                  env_id: str) -> None:
    product = tabular(env_id)
    steps = solve(env_id)
    assert steps is not None and steps == _naive_bfs(product)
    n_subgoals = distances(product.dfa)[product.dfa.initial]
    assert steps >= 3 * n_subgoals  # clearly more steps than subgoals
    assert steps <= gym.spec(env_id).max_episode_steps / 3
    d = steps_to_acceptance(product)
    assert d[product.initial] == steps
    # every reachable product state with a live DFA state can still finish
    live = ~product.done
    assert np.isfinite(d[np.ix_(product.model.valid_states, np.flatnonzero(live))]).all()


@pytest.mark.parametrize(("layout", "task", "formula"), [
    ("w.#t\n.@..", "iron_sword", "seq(wood, table)"),
    ("k#d\n.cs\n@..", "dungeon_quest", "seq(all(seq(key, chest), shield), dragon)"),
    ("w@fh", "blind_craftsman", "seq(repeat(2, seq(wood, factory)), home)"),
])
def test_solve_matches_brute_force(layout: str, task: str, formula: str) -> None:
    env = GridWorld(layout, task=task)
    product = TabularProduct(env.model, rlaf_spec.compile(formula, props=list(env.props)))
    steps = optimal_steps(product)
    assert steps is not None
    assert _brute_force(product, steps) == steps
    assert _brute_force(product, steps - 1) is None


def test_unreachable_acceptance_is_none() -> None:
    env = GridWorld("w.#t\n.@#.", task="iron_sword")  # the table is walled off
    product = TabularProduct(env.model, rlaf_spec.compile("seq(wood, table)",
                                                          props=list(env.props)))
    assert optimal_steps(product) is None and optimal_plan(product) == []


@pytest.mark.parametrize(("env_id", "prop", "visits"), [
    ("rlaf/IronSword-v0", "table", 3),
    ("rlaf/BlindCraftsman-v0", "factory", 3),
    ("rlaf/BlindCraftsman-v0", "wood", 3),
    ("rlaf/MountainCarCollection-v0", "base_station", 1),
])
def test_optimal_plans_revisit_subgoals(tabular: Callable[[str], TabularProduct], env_id: str,
                                        prop: str, visits: int) -> None:
    product = tabular(env_id)
    plan = optimal_plan(product)
    env = ProductWrapper(gym.make(env_id))
    env.reset(seed=0)
    counted = 0
    for a in plan:
        _, _, term, _, info = env.step(a)
        counted += info["progressed"] and prop in info["labels"]
    assert term and info["accepted"] and counted == visits
    assert len(plan) == solve(env_id)


@pytest.mark.parametrize("env_id", DISCRETE)
def test_random_policy_rarely_succeeds(tabular: Callable[[str], TabularProduct],
                                       env_id: str) -> None:
    product = tabular(env_id)
    rng = np.random.default_rng(0)
    batch = 200
    s, q = product.reset(batch)
    done = np.zeros(batch, dtype=bool)
    for _ in range(gym.spec(env_id).max_episode_steps):
        out = product.step(s, q, rng.integers(product.n_actions, size=batch))
        done |= product.accepting[out.dfa_states]
        s, q = out.states, out.dfa_states
    assert done.mean() < 0.05


def test_cli_solve_envs_show(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    assert main(["solve", "rlaf/IronSword-v0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"env": "rlaf/IronSword-v0", "optimal_steps": 23}
    assert main(["envs", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in rows] == env_ids()
    for r in rows:
        assert {"id", "spec", "discrete", "max_episode_steps"} <= r.keys()
        assert r["spec"].endswith(f"{r['task']}.ltl")
    assert main(["envs"]) == 0
    assert "rlaf/WarehouseRobotics-v0" in capsys.readouterr().out
    assert main(["show", "rlaf/DungeonQuest-v0"]) == 0
    assert "A" in capsys.readouterr().out
    png = tmp_path / "dq.png"
    assert main(["show", "rlaf/DungeonQuest-v0", "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_cli_errors_list_known_ids(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "rlaf/Nope-v0", "--json"]) == 2
    err = capsys.readouterr().err
    assert "unknown environment" in err and "rlaf/IronSword-v0" in err
    assert main(["show", "rlaf/Nope-v0"]) == 2
    assert main(["solve", "rlaf/WarehouseRobotics-v0"]) == 2
    assert "continuous" in capsys.readouterr().err
