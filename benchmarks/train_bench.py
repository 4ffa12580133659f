"""Speed of `rlaf train` against a plain per-step gymnasium Q-learning loop, in one run.

Measures, on one task (default ``rlaf/DungeonQuest-v0`` with its shipped spec):

1. the plain loop: ``gym.make`` + :class:`~rlaf_learn.tasks.product.ProductWrapper`
   with the ``known`` reward, one ``env.step`` and one Q update per Python
   iteration, epsilon-greedy with the same decay, learning rate and discount;
2. ``rlaf train`` end to end, as a user runs it (a subprocess: start-up,
   imports, training, evaluation, files, plot), for a baseline and for
   ``dynamic``, whose reward-model time is shown apart;
3. the vectorised Q-learning itself (:meth:`QLearner.run`) for several numbers
   of parallel copies, with and without counterfactual replay.

First, the headline: a default ``rlaf train --method known`` (no flags but
``--env``, ``--method``, ``--out``), timed end to end as a subprocess in
``--repeat`` rounds, each right after its own plain loop; the median ratio to
the plain loop, the ceiling that ratio has at zero fixed cost (the Q-learning
alone), and the fixed cost itself, split into the interpreter with the
dispatcher's imports (``rlaf --help``) and the rest, with the imports by
top-level package (``-X importtime``).

    python benchmarks/train_bench.py                      # print the tables
    python benchmarks/train_bench.py --quick              # the headline only
    python benchmarks/train_bench.py --write docs/benchmarks-train.md

Numbers depend on the machine and on its load; the script prints both.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import rlaf_learn  # noqa: F401  (registers the envs)
from rlaf_learn.agents.q_learning import QConfig, QLearner, RewardTable, evaluate
from rlaf_learn.envs.registry import entry
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct
from rlaf_learn.tasks.solve import optimal_steps

GAMMA, LR, EPS_START, EPS_END, DECAY = 0.99, 0.5, 1.0, 0.05, 300_000


def plain_loop(env_id: str, steps: int, seed: int = 0,
               eval_every: int = 5000) -> dict[str, float | None]:
    """Textbook per-step tabular Q-learning on the gymnasium product wrapper.

    Every ``eval_every`` steps the greedy policy is checked (outside the timed
    part) to record when it first reaches the optimum.
    """
    env = ProductWrapper(gym.make(env_id), observation="pair")
    product = TabularProduct.from_env(env_id)
    opt, limit = optimal_steps(product), entry(env_id).max_episode_steps
    q = np.zeros((product.n_env_states, product.n_dfa_states, product.n_actions))
    rng = np.random.default_rng(seed)
    (s, d), _ = env.reset(seed=seed)
    episodes, seconds = 0, 0.0
    solved_at: int | None = None
    solved_s: float | None = None
    t0 = time.perf_counter()
    for t in range(steps):
        eps = EPS_START + min(1.0, t / DECAY) * (EPS_END - EPS_START)
        row = q[s, d]
        a = int(rng.integers(len(row))) if rng.random() < eps else int(
            rng.choice(np.flatnonzero(row == row.max())))
        (s2, d2), r, terminated, truncated, _ = env.step(a)
        target = r if terminated else r + GAMMA * q[s2, d2].max()
        q[s, d, a] += LR * (target - q[s, d, a])
        if terminated or truncated:
            episodes += 1
            (s, d), _ = env.reset()
        else:
            s, d = s2, d2
        if solved_at is None and (t + 1) % eval_every == 0:
            seconds += time.perf_counter() - t0
            ev = evaluate(product, q.reshape(-1, product.n_actions), 10, limit,
                          np.random.default_rng(0))
            if opt is not None and ev.success_rate >= 0.95 and ev.mean_length <= 1.1 * opt:
                solved_at, solved_s = t + 1, seconds
            t0 = time.perf_counter()
    seconds += time.perf_counter() - t0
    ev = evaluate(product, q.reshape(-1, product.n_actions), 10, limit, np.random.default_rng(0))
    return {"steps": steps, "seconds": seconds, "steps_per_s": steps / seconds,
            "episodes": episodes, "success": ev.success_rate, "length": ev.mean_length,
            "solved_at": solved_at, "solved_s": solved_s}


def rlaf_train(env_id: str, method: str, steps: int | None, n_envs: int | None,
               seed: int = 0) -> dict[str, Any]:
    """``rlaf train`` in a fresh process; wall time of the whole command."""
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "rlaf_learn.cli", "train", "--env", env_id, "--method",
                method, "--seed", str(seed), "--out", tmp]
        if steps is not None:
            argv += ["--steps", str(steps)]
        if n_envs is not None:
            argv += ["--envs", str(n_envs)]
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        s = json.loads((Path(tmp) / "summary.json").read_text())
    return {"method": method, "n_envs": s["n_envs"], "env_steps": s["env_steps"],
            "agent_steps": s["agent_env_steps"], "command_s": wall, "train_wall_s": s["wall_s"],
            "q_s": s["q_learning_s"], "reward_s": s["reward_model_s"], "eval_s": s["eval_s"],
            "q_steps_per_s": s["agent_env_steps"] / max(s["q_learning_s"], 1e-9),
            "success": s["success_rate"], "length": s["mean_length"],
            "solved_env_steps": s["solved_env_steps"], "solved_wall_s": s["solved_wall_s"]}


def command_seconds(argv: list[str], cwd: str | None = None) -> float:
    """Wall time of ``python -m rlaf_learn.cli ARGV`` in a fresh process."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rlaf_learn.cli", *argv], check=True,
                   capture_output=True, cwd=cwd)
    return time.perf_counter() - t0


def import_seconds(argv: list[str], cwd: str) -> dict[str, float]:
    """Seconds of ``-X importtime`` self time of ``rlaf ARGV``, summed by top-level package."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "rlaf_learn.cli", *argv],
                          check=True, capture_output=True, text=True, cwd=cwd)
    by: dict[str, float] = {}
    for line in done.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            self_us, _, name = line[len("import time:"):].split("|")
            if self_us.strip().isdigit():
                top = name.strip().split(".")[0]
                by[top] = by.get(top, 0.0) + int(self_us) / 1e6
    return by


def headline(env_id: str, plain_steps: int, repeat: int, say: Callable[[str], None]) -> None:
    """The default ``rlaf train --method known`` against the plain loop, with its fixed cost.

    Each of the ``repeat`` rounds times the plain loop and then the command, and
    takes their ratio, so that a change of the machine's load between rounds
    moves both sides of a ratio alike; the median ratio is the headline.
    """
    pairs = [(float(plain_loop(env_id, plain_steps)["steps_per_s"] or 1.0),
              rlaf_train(env_id, "known", None, None)) for _ in range(repeat)]
    runs = [r for _, r in pairs]
    helps = [command_seconds(["--help"]) for _ in range(repeat)]
    checks = [command_seconds(["check", entry(env_id).task]) for _ in range(repeat)]
    med = statistics.median
    cmd = med(r["command_s"] for r in runs)
    q = med(r["q_s"] for r in runs)
    steps = runs[0]["env_steps"]
    ratios = [r["env_steps"] / r["command_s"] / pps for pps, r in pairs]
    ceilings = [r["agent_steps"] / r["q_s"] / pps for pps, r in pairs]
    shown = ", ".join(f"{x:.1f}x" for x in ratios)
    plains = ", ".join(f"{pps:,.0f}" for pps, _ in pairs)
    commands = ", ".join(f"{r['command_s']:.2f}" for r in runs)
    say(f"**Headline: default `rlaf train --env {env_id} --method known`** ({runs[0]['n_envs']} "
        f"copies, {steps:,} env steps), {repeat} rounds of the plain loop "
        f"({plains} steps/s) then the command ({commands} s): "
        f"**{med(ratios):.1f}x the plain loop** (median; rounds: {shown}; goal 30x). "
        f"Its Q-learning alone (median {q:.2f} s) runs at {med(ceilings):.1f}x the plain "
        f"loop: the ratio's ceiling with no fixed cost at all.")
    say("")
    fixed = cmd - q
    say(f"Fixed cost of that command, {fixed:.2f} s (end to end minus Q-learning): "
        f"`rlaf --help` (interpreter, dispatcher, `import rlaf_learn`) {med(helps):.2f} s; "
        f"`rlaf check {entry(env_id).task}` {med(checks):.2f} s; the rest of the run "
        f"(product MDP, optimum, evaluations, run files, learning_curve.png) "
        f"{fixed - med(helps):.2f} s. The run's own wall_s (set-up to summary, no imports): "
        f"{med(r['train_wall_s'] for r in runs):.2f} s.")
    say("")
    with tempfile.TemporaryDirectory() as tmp:
        by = import_seconds(["train", "--env", env_id, "--method", "known", "--out", "run"], tmp)
    top = sorted(by.items(), key=lambda kv: -kv[1])
    shown = ", ".join(f"{name} {sec:.2f}" for name, sec in top[:8])
    say(f"Imports of that command (`python -X importtime`, self time by top-level package, "
        f"one more run): {sum(by.values()):.2f} s in all; {shown}; torch "
        f"{'imported' if 'torch' in by else 'not imported'}.")
    say("")


def kernel(env_id: str, n_envs: int, counterfactual: bool, steps: int) -> float:
    """Product steps per second of :meth:`QLearner.run` alone."""
    product = TabularProduct.from_env(env_id)
    cfg = QConfig(n_envs=n_envs, counterfactual=counterfactual,
                  max_episode_steps=entry(env_id).max_episode_steps)
    agent = QLearner(product, cfg, RewardTable.ending(product.flat_reward))
    rng = np.random.default_rng(0)
    agent.run(min(steps, 20 * n_envs), rng)  # warm-up
    t0 = time.perf_counter()
    agent.run(steps, rng)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="rlaf/DungeonQuest-v0")
    p.add_argument("--plain-steps", type=int, default=150_000,
                   help="steps of the plain loop (it is slow)")
    p.add_argument("--baseline", default="crm")
    p.add_argument("--repeat", type=int, default=3,
                   help="runs of the headline command (the median is reported)")
    p.add_argument("--quick", action="store_true",
                   help="only the plain loop and the headline, not the tables")
    p.add_argument("--write", help="also write the markdown to this file")
    args = p.parse_args()
    env = args.env
    opt = optimal_steps(TabularProduct.from_env(env))
    out: list[str] = []

    def say(line: str = "") -> None:
        print(line, flush=True)
        out.append(line)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    say(f"Task `{env}` (shipped spec, optimum {opt} steps); {platform.processor() or 'cpu'}, "
        f"{os.cpu_count()} cores, load average {load:.1f} at the start; "
        f"Python {platform.python_version()}, numpy {np.__version__}.")
    say()
    plain = plain_loop(env, args.plain_steps)
    pps = float(plain["steps_per_s"] or 1.0)
    solved = (f"its greedy policy was optimal after {plain['solved_at']:,} steps "
              f"({plain['solved_s']:.1f} s)" if plain["solved_at"] else "not optimal yet")
    say("**Plain loop** (gymnasium `ProductWrapper`, `known` reward, one step and one update "
        f"per Python iteration): {plain['steps']:,} steps in {plain['seconds']:.1f} s = "
        f"**{pps:,.0f} steps/s**; {solved}.")
    say()
    headline(env, args.plain_steps, args.repeat, say)
    if args.quick:
        if args.write:
            Path(args.write).write_text("\n".join(out) + "\n")
        return
    say("**`rlaf train` end to end** (a fresh process: imports, training, evaluation, files, "
        "plot). Speed-up = end-to-end env steps per second over the plain loop's; "
        "\"w/o reward model\" leaves the reward model's fitting time out.")
    say()
    say("| method | --envs | --steps | env steps | command s | Q-learning s | reward model s "
        "| end-to-end steps/s | speed-up | w/o reward model | Q-learning steps/s "
        "| solved at (env steps, s) | success, length |")
    say("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    runs = [(args.baseline, None, None), (args.baseline, 256, 5_000_000),
            (args.baseline, 1024, 20_000_000), ("known", None, None),
            ("known", 1024, 20_000_000), ("static", None, None), ("dynamic", None, None),
            ("dynamic", 256, None)]
    for method, n_envs, steps in runs:
        r = rlaf_train(env, method, steps, n_envs)
        e2e = r["env_steps"] / r["command_s"]
        no_rm = r["env_steps"] / (r["command_s"] - r["reward_s"])
        at = (f"{r['solved_env_steps']:,}, {r['solved_wall_s']:.2f}"
              if r["solved_env_steps"] else "never")
        say(f"| {method} | {r['n_envs']} | {steps or 'default'} | {r['env_steps']:,} | "
            f"{r['command_s']:.2f} | {r['q_s']:.2f} | {r['reward_s']:.2f} | {e2e:,.0f} | "
            f"{e2e / pps:.0f}x | {no_rm / pps:.0f}x | {r['q_steps_per_s']:,.0f} | {at} | "
            f"{r['success']:.2f}, {r['length']:.0f} |")
    say()
    say("**Vectorised Q-learning alone** (`QLearner.run`, product steps per second):")
    say()
    say("| parallel copies | plain | counterfactual (every DFA state) |")
    say("|---|---|---|")
    for b in (1, 16, 64, 256, 1024, 4096):
        n = 50_000 if b == 1 else 2_000_000
        say(f"| {b} | {kernel(env, b, False, n):,.0f} | {kernel(env, b, True, n):,.0f} |")
    if args.write:
        Path(args.write).write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
