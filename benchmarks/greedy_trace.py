"""Where the greedy policy of a neural-route run goes: one episode from the start state.

Reads a run folder's checkpoint (a finished or interrupted ``rlaf train`` on the
neural route), plays one greedy episode in a fresh copy of its product env and
prints the position (for the continuous grids), the battery (the warehouse), the
DFA state and the action at every DFA step, every ``--every`` steps and at the end;
with it one sees where a policy that does not finish gets stuck (a fixed point where
the actor's action is 0, say, or a spent battery).

    python benchmarks/greedy_trace.py runs/bbc-dynamic
    python benchmarks/greedy_trace.py runs/bbc-dynamic --seed 3 --every 25
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rlaf_learn.experiments.checkpoint import load_checkpoint
from rlaf_learn.experiments.neural import NeuralRun
from rlaf_learn.experiments.run_folder import read_run_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a run folder of the neural route")
    ap.add_argument("--seed", type=int, default=0, help="the episode's reset seed")
    ap.add_argument("--every", type=int, default=50, help="print every N steps too")
    a = ap.parse_args()
    run = NeuralRun(read_run_config(a.run, ""))
    run.load(load_checkpoint(a.run))
    product, agent = run.product, run.agent
    assert agent is not None
    env = product.unwrapped
    obs, info = product.reset(seed=a.seed)
    q = info["dfa_state"]

    def where() -> str:
        pos, battery = getattr(env, "pos", None), getattr(env, "battery", None)
        return ("" if pos is None else f"position ({pos[0]:.2f}, {pos[1]:.2f}) ") + (
            "" if battery is None else f"battery {battery:.2f} ")

    print(f"start {where()}DFA state {q}")
    for t in range(1, 100_000):
        action = agent.act(obs)  # greedy: the action the evaluations take
        obs, _, terminated, truncated, info = product.step(action)
        moved = info["dfa_state"] != q
        if moved or t % a.every == 0 or terminated or truncated:
            print(f"step {t}: {where()}DFA state {info['dfa_state']}, action "
                  f"{np.round(np.asarray(action, dtype=float), 2).tolist()}"
                  + (" (accepted)" if info["accepted"] else ""))
            q = info["dfa_state"]
        if terminated or truncated:
            break


if __name__ == "__main__":
    main()
