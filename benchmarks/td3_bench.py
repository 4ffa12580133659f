"""Our TD3 against stable-baselines3's TD3: throughput, and success at equal env steps.

Both train on the same product MDP, one after the other in this process, with
the same settings: ``rlaf/BuildingBridgeContinuous-v0`` (or ``--env``) times its
default spec, the ``known`` DFA reward (or ``--reward METHOD``: a method's fixed
reward on the neural route, e.g. ``online``'s potential from the env's distances),
MLPs of ``--hidden`` for the actor and each critic, batch ``--batch``, one
gradient update per env step, the same learning starts, tau, noise, gamma and
learning rate, one torch thread, no counterfactual replay, and training episodes
from the start state (or, with ``--coverage``, both from DESIGN 5.1's coverage
starts: a random point and a random live DFA state; SB3 gets them from a reset
wrapper, and both are evaluated from the start state; their training episodes then end
after ``--train-episode-steps``, by default ``TD3Config.train_episode_steps``, SB3's
through a ``TimeLimit`` whose truncation it bootstraps, as ours does). SB3 sees
``ProductWrapper(observation="flat")`` (the env observation and the one-hot DFA
state, the same information) with the reward put in by ``ProductRewardWrapper``
(``step_reward``), ours ``observation="dict"`` with the reward as a replay reward
function. Our agent is driven here directly (``TD3.run``), not by ``rlaf train``, so the
run's checked greedy policy (``TD3Config.check_every``) plays no part: both libraries are
evaluated on the policy as learned.

The machine is shared and its load drifts, so the two are never timed one
after the other: training alternates one of our episodes with as many SB3 env
steps (``learn(n, reset_num_timesteps=False)``), and the updates-alone timing
alternates blocks of 50 updates. Printed, per library and as ratios (ours / SB3):

- env steps per second of the whole training loop (acting, storing, updating);
- gradient updates per second alone, from the filled buffer;
- greedy success rate and mean ``known`` return over ``--eval`` episodes after
  ``--steps`` env steps (the same for both), and with ``--eval-every N`` every
  ``N`` env steps on the way (outside the timed sections), with the first env
  steps at which each library's greedy success reached 0.9.

``--probe`` also times our updates alone at 1 and 2 torch threads and at
hidden widths 128 and 256 (the reasons for the defaults; two threads get a
tenth of the updates, as the 2-thread runs are very slow on a loaded machine),
and with the actor's pre-activation penalty against without it.

``--unscaled-boxes`` feeds our networks the env's box features as they are (in cells on
the grid worlds, as SB3 sees them) instead of scaled to [-1, 1]: the experiment of
docs/benchmarks.md on whether the input scale is why SB3 learned Iron Sword more often
(it is not).

Usage::

    .venv/bin/python benchmarks/td3_bench.py [--env rlaf/BuildingBridgeContinuous-v0]
        [--reward known|METHOD] [--steps 20000] [--updates 2000] [--eval 20]
        [--eval-every 0] [--coverage [--train-episode-steps 100]]
        [--pre-activation-weight 0.003] [--seed 0]
        [--unscaled-boxes] [--probe] [--out FILE.md]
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
from rlaf_learn.agents import observations
from rlaf_learn.agents.replay import DfaStepper, RewardFn, letter_reward
from rlaf_learn.agents.td3 import TD3, TD3Config
from rlaf_learn.methods import get_method, step_reward
from rlaf_learn.tasks.ground_truth import known_reward_function
from rlaf_learn.tasks.product import ProductWrapper, coverage_start
from rlaf_learn.tasks.reward_wrapper import ProductRewardWrapper

try:
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.noise import NormalActionNoise
except ImportError as exc:  # an optional extra
    raise SystemExit("benchmarks/td3_bench.py needs stable-baselines3: "
                     "pip install -e '.[sb3]'") from exc


def reward_fn(product: ProductWrapper, method: str) -> RewardFn:
    """Our replay reward: the known DFA reward or ``method``'s fixed neural-route reward."""
    if method == "known":
        known = known_reward_function(product.dfa)
        return letter_reward(product.dfa, lambda q, l, q2: known(q, l))
    kind = get_method(method)
    fn = kind.neural_reward(product.dfa, product.unwrapped, kind.Settings(), 0.99)
    if fn is None:
        raise SystemExit(f"--reward {method}: that method has no fixed reward")
    return fn


def make_ours(args: argparse.Namespace, hidden: tuple[int, ...]) -> tuple[TD3, ProductWrapper]:
    product = ProductWrapper(gym.make(args.env), observation="dict")
    config = TD3Config(hidden=hidden, batch_size=args.batch, learning_starts=args.starts,
                       buffer_size=args.steps + 2000, coverage_starts=args.coverage,
                       train_episode_steps=args.train_episode_steps,
                       pre_activation_weight=args.pre_activation_weight)
    agent = TD3(product, config, reward_fn(product, args.reward),
                np.random.default_rng(args.seed))
    return agent, product


def make_sb3(args: argparse.Namespace, hidden: tuple[int, ...]) -> Any:
    product = ProductWrapper(gym.make(args.env), observation="flat", reward="known")
    n = int(np.prod(product.action_space.shape or ()))
    env: gym.Env = (product if args.reward == "known"
                    else ProductRewardWrapper(product, step_reward(args.reward, product)))
    train_env: gym.Env = env
    if args.coverage:  # our agent's coverage episodes, and their step limit
        train_env = gym.wrappers.TimeLimit(CoverageStarts(env, product, args.seed),
                                           args.train_episode_steps)
    model = SB3TD3("MlpPolicy", train_env, learning_rate=1e-3, buffer_size=args.steps + 2000,
                   learning_starts=args.starts, batch_size=args.batch, tau=0.005, gamma=0.99,
                   train_freq=1, gradient_steps=1, policy_delay=2, target_policy_noise=0.2,
                   target_noise_clip=0.5, action_noise=NormalActionNoise(np.zeros(n),
                                                                         0.1 * np.ones(n)),
                   policy_kwargs={"net_arch": list(hidden)}, seed=args.seed, device="cpu",
                   verbose=0)
    return model


class CoverageStarts(gym.Wrapper[Any, Any, Any, Any]):
    """Resets at a random point and a random live DFA state, as our TD3's coverage starts
    (``TD3Config.coverage_starts``) draw them."""

    def __init__(self, env: gym.Env, product: ProductWrapper, seed: int) -> None:
        super().__init__(env)
        self.dfa, self.live = product.dfa, DfaStepper(product.dfa).live
        self.rng = np.random.default_rng([seed, 7])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        q = int(self.live[self.rng.integers(self.live.size)])
        return self.env.reset(seed=seed, options=coverage_start(self.dfa, q))


def sb3_evaluate(model: Any, env: gym.Env, n: int, seed: int) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    success, returns = [], []
    limit = (env.spec.max_episode_steps if env.spec is not None else None) or 1000
    for _ in range(n):
        obs, info = env.reset(seed=int(rng.integers(2**31)))
        total, ended, n_steps = 0.0, bool(info["accepted"] or info["rejected"]), 0
        while not ended:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            total += float(info["known_reward"])
            n_steps += 1
            ended = terminated or truncated or n_steps >= limit
        success.append(bool(info["accepted"]))
        returns.append(total)
    return float(np.mean(success)), float(np.mean(returns))


def paired(args: argparse.Namespace, hidden: tuple[int, ...]) -> dict[str, Any]:
    """Both libraries trained side by side in alternating chunks (one of our episodes, then
    as many SB3 steps), so that both see the same load; then updates alone in alternating
    blocks; then a greedy evaluation of each."""
    agent, product = make_ours(args, hidden)
    model = make_sb3(args, hidden)
    # Evaluations in envs of their own: SB3's learn() stops mid-episode and goes on from
    # its last observation, so its training env must not be reset in between.
    eval_product = ProductWrapper(gym.make(args.env), observation="dict")
    env = ProductWrapper(gym.make(args.env), observation="flat", reward="known")
    t_ours = t_sb3 = 0.0
    chunk_ratios = []
    curve: list[tuple[int, float, float]] = []  # env steps, our success, SB3's
    next_eval = args.eval_every or args.steps + 1
    while agent.env_steps < args.steps:
        before = agent.env_steps
        t0 = time.perf_counter()
        agent.run(product, 1)  # one whole episode
        t1 = time.perf_counter()
        model.learn(agent.env_steps - before, reset_num_timesteps=False)
        t2 = time.perf_counter()
        t_ours, t_sb3 = t_ours + t1 - t0, t_sb3 + t2 - t1
        if before >= args.starts:
            chunk_ratios.append((t2 - t1) / (t1 - t0))
        if agent.env_steps >= next_eval and agent.env_steps < args.steps:
            curve.append(evaluate_both(agent, eval_product, model, env, args))
            print(f"{curve[-1][0]} env steps: greedy success ours {curve[-1][1]:.2f}, "
                  f"SB3 {curve[-1][2]:.2f}", flush=True)
            next_eval += args.eval_every
    steps = agent.env_steps
    assert model.num_timesteps == steps
    u_ours = u_sb3 = 0.0
    block = 50
    for _ in range(max(1, args.updates // block)):
        t0 = time.perf_counter()
        for _ in range(block):
            agent._update()
            agent.n_updates += 1
        t1 = time.perf_counter()
        model.train(gradient_steps=block, batch_size=args.batch)
        t2 = time.perf_counter()
        u_ours, u_sb3 = u_ours + t1 - t0, u_sb3 + t2 - t1
    n_up = block * max(1, args.updates // block)
    ev = agent.evaluate(eval_product, args.eval, np.random.default_rng(args.seed + 1))
    sb3_success, sb3_return = sb3_evaluate(model, env, args.eval, args.seed + 1)
    curve.append((steps, ev.success_rate, sb3_success))

    def first(col: int) -> int | None:
        return next((row[0] for row in curve if row[col] >= 0.9), None)

    return {"env_steps": steps, "ours_train_s": t_ours, "sb3_train_s": t_sb3,
            "ours_steps_per_s": steps / t_ours, "sb3_steps_per_s": steps / t_sb3,
            "median_chunk_ratio": statistics.median(chunk_ratios) if chunk_ratios else np.nan,
            "ours_updates_per_s": n_up / u_ours, "sb3_updates_per_s": n_up / u_sb3,
            "ours_success": ev.success_rate, "sb3_success": sb3_success,
            "ours_return": ev.mean_true_return, "sb3_return": sb3_return,
            "ours_first_solved": first(1), "sb3_first_solved": first(2),
            "evaluations": len(curve)}


def evaluate_both(agent: TD3, product: ProductWrapper, model: Any, env: gym.Env,
                  args: argparse.Namespace) -> tuple[int, float, float]:
    """Both libraries' greedy success now (the same reset seeds), untimed."""
    ev = agent.evaluate(product, args.eval, np.random.default_rng(args.seed + 1))
    return agent.env_steps, ev.success_rate, sb3_evaluate(model, env, args.eval,
                                                          args.seed + 1)[0]


def probe(args: argparse.Namespace) -> list[str]:
    """Our updates per second alone at 1 and 2 threads, hidden 128 and 256."""
    lines = ["", "| torch threads | hidden | our updates/s |", "|---|---|---|"]
    product = ProductWrapper(gym.make(args.env), observation="dict")
    known = known_reward_function(product.dfa)
    for hidden in ((128, 128), (256, 256)):
        agent = TD3(product, TD3Config(hidden=hidden, batch_size=args.batch,
                                       learning_starts=10**9, buffer_size=5000,
                                       coverage_starts=False),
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
    # The actor's pre-activation penalty (TD3Config.pre_activation_weight) against none,
    # alternating blocks of 50 updates from one filled buffer.
    agents = {}
    for weight in (TD3Config.pre_activation_weight, 0.0):
        agents[weight] = TD3(product, TD3Config(batch_size=args.batch, learning_starts=10**9,
                                                buffer_size=5000, coverage_starts=False,
                                                pre_activation_weight=weight),
                             letter_reward(product.dfa, lambda q, l, q2: known(q, l)),
                             np.random.default_rng(args.seed))
        agents[weight].run(product, 2000)
    spent = dict.fromkeys(agents, 0.0)
    blocks = max(1, args.updates // 50)
    for _ in range(blocks):
        for weight, agent in agents.items():
            t0 = time.perf_counter()
            for _ in range(50):
                agent._update()
                agent.n_updates += 1
            spent[weight] += time.perf_counter() - t0
    lines += ["", "| actor pre-activation weight | our updates/s (hidden 128x2, 1 thread) |",
              "|---|---|"]
    lines += [f"| {w:g} | {50 * blocks / t:,.0f} |" for w, t in spent.items()]
    print("\n".join(lines[-2:]), flush=True)
    return lines


def unscale_boxes() -> None:
    """Make our encoder pass box parts through unscaled (``--unscaled-boxes``), for this
    process: the scaling is one function of :mod:`rlaf_learn.agents.observations`."""
    scaled = observations._flat_feature

    def unscaled(p: observations.Part, x: np.ndarray) -> np.ndarray:
        if p.kind == "box":
            return x.reshape(x.shape[0], -1).astype(np.float32)
        return scaled(p, x)

    observations._flat_feature = unscaled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--env", default="rlaf/BuildingBridgeContinuous-v0")
    ap.add_argument("--reward", default="known",
                    help="known, or a method with a fixed neural-route reward (e.g. online)")
    ap.add_argument("--steps", type=int, default=20_000, help="env steps of each training run")
    ap.add_argument("--updates", type=int, default=2_000, help="updates of the updates-only timing")
    ap.add_argument("--eval", type=int, default=20, help="greedy evaluation episodes")
    ap.add_argument("--eval-every", type=int, default=0,
                    help="also evaluate both every N env steps (0: at the end only)")
    ap.add_argument("--hidden", default="128,128")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--starts", type=int, default=1_000)
    ap.add_argument("--coverage", action="store_true",
                    help="both libraries train from coverage starts (evaluation: the start)")
    ap.add_argument("--train-episode-steps", type=int,
                    default=TD3Config.train_episode_steps,
                    help="with --coverage: both libraries' training episodes end after this "
                         "many steps (evaluations keep the env's limit)")
    ap.add_argument("--pre-activation-weight", type=float,
                    default=TD3Config.pre_activation_weight,
                    help="our actor's pre-activation penalty (SB3's TD3 has none; 0: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--probe", action="store_true", help="also time threads and widths")
    ap.add_argument("--unscaled-boxes", action="store_true",
                    help="our networks see box features unscaled, as SB3 does (an experiment)")
    ap.add_argument("--out", help="also write the table as Markdown here")
    args = ap.parse_args()
    if args.unscaled_boxes:
        unscale_boxes()
    hidden = tuple(int(h) for h in args.hidden.split(","))
    torch.set_num_threads(1)
    import stable_baselines3

    load0 = os.getloadavg()[0]
    res = paired(args, hidden)
    print({k: v if v is None else round(v, 3) for k, v in res.items()}, flush=True)
    starts = (f"coverage starts, {args.train_episode_steps}-step training episodes"
              if args.coverage else "episodes from the start state")
    cpu = platform.processor() or platform.machine()
    scale = "unscaled" if args.unscaled_boxes else "scaled to [-1, 1]"
    head = (f"TD3 on {args.env} x its spec, {args.reward} reward, {starts}, our box features "
            f"{scale}, our actor's "
            f"pre-activation weight {args.pre_activation_weight:g}, seed {args.seed}, "
            f"hidden {args.hidden}, batch {args.batch}, 1 update per env step, "
            f"{res['env_steps']} env steps, one torch thread, trained side by side in "
            f"alternating chunks ({cpu}, {os.cpu_count()} CPUs, torch "
            f"{torch.__version__}, stable-baselines3 {stable_baselines3.__version__}, load "
            f"{load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end)")
    lines = [head, "", "| | ours | stable-baselines3 | ours / SB3 |", "|---|---|---|---|"]
    for key, label in (("steps_per_s", "env steps/s (training loop, 1 update a step)"),
                       ("updates_per_s", "gradient updates/s (updates alone)")):
        o, b = res[f"ours_{key}"], res[f"sb3_{key}"]
        lines.append(f"| {label} | {o:,.0f} | {b:,.0f} | **{o / b:.2f}x** |")
    lines.append(f"| median over chunks after learning starts, SB3 time / our time | | | "
                 f"{res['median_chunk_ratio']:.2f}x |")
    lines.append(f"| training wall time, s | {res['ours_train_s']:.1f} | "
                 f"{res['sb3_train_s']:.1f} | |")
    lines.append(f"| greedy success after {res['env_steps']} steps ({args.eval} episodes) | "
                 f"{res['ours_success']:.2f} | {res['sb3_success']:.2f} | |")
    lines.append(f"| greedy mean known return | {res['ours_return']:.2f} | "
                 f"{res['sb3_return']:.2f} | |")
    if args.eval_every:
        def at(v: int | None) -> str:
            return f"{v:,}" if v is not None else "not reached"
        lines.append(f"| first env steps at greedy success >= 0.9 (of {res['evaluations']} "
                     f"evaluations, every {args.eval_every:,}) | {at(res['ours_first_solved'])} | "
                     f"{at(res['sb3_first_solved'])} | |")
    if args.probe:
        lines += probe(args)
    print("\n".join(lines))
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
