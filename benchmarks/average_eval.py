"""`rlaf train` on the neural route that also evaluates averaged copies of TD3's actor.

The greedy policy of a TD3 run from a fixed start flickers between solved and not from one
evaluation to the next (docs/results.md). This runs an ordinary ``rlaf train`` and, at
every evaluation, evaluates beside the run's own greedy policy the target actor (TD3's
Polyak average, weight ``tau``) and averaged actors of other weights, each in copies of
the evaluation's generator, so the run itself is untouched: its ``eval.csv`` and
``summary.json`` are those of the same command without this script, bit for bit, and
each averaged column is what ``--td3-average-tau`` with that weight would have
evaluated with ``--td3-check-every 0`` (up to ``dynamic``'s stopping rule, which reads the
run's own evaluations): the averages are evaluated as they are, never a checked copy.

Columns of ``DIR/average_eval.csv`` (greedy success rate and mean length of each):
``policy`` (the run's), ``target``, ``avg<w>`` (a plain average from the initial actor,
weight ``w`` at every actor update) and ``warm<w>`` (weight ``max(w, 10 / (k + 10))`` at
the k-th actor update, as ``--td3-average-tau w`` does); a last row with ``final`` 1 is
the final evaluation.

    python benchmarks/average_eval.py train --env rlaf/DungeonQuestContinuous-v0 \\
        --method dynamic --seed 1 --out runs/dqc-dynamic-1 [--plain 0.0003] [--warm 0.0001]

The run's own ``--td3-average-tau`` and ``--td3-check-every`` decide its ``policy``
column: the actor itself at average 0, the ``warm`` average of that weight otherwise, or
the checked copy of either once a check has kept one.
"""

from __future__ import annotations

import copy
import csv
import os
import sys
from typing import Any

import numpy as np
import torch

from rlaf_learn.agents.td3 import TD3, Actor, average_weight
from rlaf_learn.cli import main as rlaf_main
from rlaf_learn.experiments.neural import NeuralRun


def _weights(argv: list[str], flag: str, default: str) -> tuple[list[str], list[float]]:
    if flag in argv:
        i = argv.index(flag)
        return argv[:i] + argv[i + 2:], [float(w) for w in argv[i + 1].split(",")]
    return argv, [float(w) for w in default.split(",")]


def main() -> int:
    argv, plain = _weights(sys.argv[1:], "--plain", "0.0003,0.0001")
    argv, warm = _weights(argv, "--warm", "0.0003,0.0001")
    if "--out" not in argv:
        raise SystemExit("average_eval.py: give the run folder with --out DIR")
    out = argv[argv.index("--out") + 1]
    names = [f"avg{w:g}" for w in plain] + [f"warm{w:g}" for w in warm]
    build, update_batch, greedy = TD3._build, TD3._update_batch, NeuralRun._greedy
    nets: list[Actor] = []  # the averaged actors of the run's agent
    params: list[list[torch.Tensor]] = []

    def build_(self: TD3) -> None:
        build(self)
        nets[:] = [copy.deepcopy(self.actor).requires_grad_(False) for _ in names]
        params[:] = [list(a.parameters()) for a in nets]

    def update_batch_(self: TD3) -> None:
        n = self.n_updates
        update_batch(self)
        if (n + 1) % self.config.policy_delay == 0:  # an actor update
            k = (n + 1) // self.config.policy_delay - 1
            ws = plain + [average_weight(w, k) for w in warm]
            with torch.no_grad():
                for w, ps in zip(ws, params, strict=True):
                    torch._foreach_lerp_(ps, self._actor_params, w)

    def greedy_(self: NeuralRun, n: int, rng: np.random.Generator) -> Any:
        result = greedy(self, n, rng)
        agent = self.agent
        assert isinstance(agent, TD3)
        row: dict[str, float] = {"env_steps": self.env_steps,
                                 "final": int(n != self.config.evaluation.eval_episodes),
                                 "policy": result.success_rate,
                                 "policy_len": result.mean_length}
        own, kept = agent.greedy_actor, agent.kept
        for name, net in [("target", agent.actor_target), *zip(names, nets, strict=True)]:
            agent.greedy_actor, agent.kept = net, None  # the average itself, not checked
            try:
                r = greedy(self, n, copy.deepcopy(rng))
            finally:
                agent.greedy_actor, agent.kept = own, kept
            row[name], row[f"{name}_len"] = r.success_rate, r.mean_length
        path = os.path.join(out, "average_eval.csv")
        new = not os.path.exists(path)
        with open(path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(row))
            if new:
                w.writeheader()
            w.writerow(row)
        return result

    TD3._build = build_  # type: ignore[method-assign]
    TD3._update_batch = update_batch_  # type: ignore[method-assign]
    NeuralRun._greedy = greedy_  # type: ignore[method-assign]
    return rlaf_main(argv)


if __name__ == "__main__":
    sys.exit(main())
