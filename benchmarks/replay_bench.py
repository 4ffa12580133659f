"""The replay buffer's reward cost per TD3 step with static's learned potential.

Each env step of a TD3 run stores one transition and samples one counterfactual
batch (``rlaf_learn.agents.replay``). The buffer keeps a potential-shaped
reward's potential per stored move and live DFA state and reads the rewards of
a batch off that table. The baseline, in the same process on the same buffer, is
the buffer as it was before: the reward a plain function (so no table), each
stored reward computed at once (one call of the potential's network for it),
and the batch's rewards by one more call (2 x batch rows). Both run over the
same data from the same random state, with a real fit: ``static``'s potential as
a run fits it (seed 0, the default settings, its coverage segments in the buffer).

    python benchmarks/replay_bench.py
    python benchmarks/replay_bench.py --env rlaf/WarehouseRobotics-v0 --steps 3000

Prints milliseconds per step (the buffer's work only: storing, rewards, sampling;
no env step and no network update) and the ratio, per round.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rlaf_learn.agents.replay import ReplayBuffer, RewardFn, Transitions
from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.neural import NeuralRun


def steps(buffer: ReplayBuffer, reward: RewardFn, moves: list[tuple], batch: int,
          rng: np.random.Generator, eager: bool) -> float:
    """Milliseconds per step of storing ``moves`` one at a time with a counterfactual
    batch sampled after each, under ``reward`` (``eager``: each stored reward read
    before the sample)."""
    buffer.relabel(reward)  # not timed: a run does it once per fit
    t0 = time.perf_counter()
    for move in moves:
        buffer.add(*move)
        if eager:
            buffer.reward  # noqa: B018  (reading it computes the newest reward)
        buffer.sample(batch, rng, counterfactual=True)
    return (time.perf_counter() - t0) / len(moves) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="rlaf/DungeonQuestContinuous-v0")
    ap.add_argument("--steps", type=int, default=2000, help="steps timed per round and mode")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    run = NeuralRun(resolve(TrainConfig(env=args.env, method="static", seed=0)))
    t0 = time.perf_counter()
    run.start()  # the coverage segments, the fit, the agent; the segments go into its buffer
    assert run.agent is not None and run.learner is not None
    buffer, batch = run.agent.buffer, run.agent_config.batch_size
    print(f"{args.env}: static's fit in {time.perf_counter() - t0:.1f} s; "
          f"{len(buffer)} transitions stored, batch {batch}")
    # The moves to store: the stored ones again (the same observations a run stores).
    stored = buffer.stored(np.arange(args.steps) % len(buffer))
    moves = [({k: v[i] for k, v in stored.obs.items()}, int(stored.q[i]), stored.action[i],
              {k: v[i] for k, v in stored.next_obs.items()}, int(stored.next_q[i]),
              int(stored.letter[i]), bool(stored.env_terminated[i]),
              None if stored.dist is None else stored.dist[i],
              None if stored.next_dist is None else stored.next_dist[i])
             for i in range(args.steps)]
    table = buffer.reward_fn

    def plain(t: Transitions) -> np.ndarray:  # the same reward, not PotentialShaped
        return table(t)

    print("round | before: on arrival, no table (ms/step) | now: the table (ms/step) | ratio")
    for r in range(args.rounds):
        before = steps(buffer, plain, moves, batch, np.random.default_rng(r), eager=True)
        now = steps(buffer, table, moves, batch, np.random.default_rng(r), eager=False)
        print(f"{r + 1} | {before:.3f} | {now:.3f} | {before / now:.2f}x")


if __name__ == "__main__":
    main()
