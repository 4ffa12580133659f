"""The learning curves and numbers of docs/your-environment.md, regenerated.

    PYTHONPATH=. .venv/bin/python docs/examples/your_environment/figures.py [RUNS_DIR]

Trains each method of :data:`SETUPS` on FrozenLake-v1 (4x4, not slippery and
slippery) and CliffWalking-v1 for three seeds through ``rlaf_learn.train``
(the runs ``rlaf train`` makes), draws the greedy success rate of the
evaluations against env steps into ``docs/figures/your_environment/*.png``,
and prints a Markdown table: the optimum ``rlaf solve`` gives, and what the
trained greedy policies reach. On the slippery lake the success probability
of a policy is computed exactly from the enumerated model (the Q table of the
run's checkpoint, :func:`rlaf_learn.tasks.solve.success_probability`), beside
the optimum of the method's own reward (value iteration on its reward table).
"""

from __future__ import annotations

import csv
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the labeller modules beside this script

import rlaf_learn  # noqa: E402
from rlaf_learn.agents.q_learning import QConfig, optimal_q  # noqa: E402
from rlaf_learn.experiments.config import EvalConfig  # noqa: E402
from rlaf_learn.methods import get_method  # noqa: E402
from rlaf_learn.tasks.solve import optimal_steps, success_probability  # noqa: E402
from rlaf_learn.tasks.task import tabular_product  # noqa: E402

FIGURES = HERE.parent.parent / "figures" / "your_environment"
SEEDS = (0, 1, 2)
LAKE = dict(env="FrozenLake-v1", labeller="lake_labels:label",
            spec=str(HERE / "lake_gift.ltl"))
CLIFF = dict(env="CliffWalking-v1", labeller="cliff_labels:label",
             spec=str(HERE / "cliff_flag.ltl"))
#: (name, title, task fields, agent settings, budget, methods)
SETUPS = (
    ("lake", "FrozenLake-v1 4x4, not slippery", {**LAKE, "env_kwargs": '{"is_slippery": false}'},
     {}, 200_000, ("known", "crm", "static")),
    ("slippery_lake", "FrozenLake-v1 4x4, slippery", LAKE, {"lr": 0.1}, 1_000_000,
     ("known", "crm", "static")),
    ("cliff", "CliffWalking-v1 (step limit 200)", CLIFF, {"max_episode_steps": 200}, 200_000,
     ("known", "crm", "static")),
)


def _curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    with open(run / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    return (np.array([float(r["env_steps"]) for r in rows]),
            np.array([float(r["success_rate"]) for r in rows]))


def main(runs: Path) -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    print("| task | method | optimum (rlaf solve) | trained, 3 seeds | env steps | wall s |")
    print("|---|---|---|---|---|---|")
    for name, title, task, agent, steps, methods in SETUPS:
        product = tabular_product(task["env"], task["spec"], task["labeller"],
                                  env_kwargs=task.get("env_kwargs"),
                                  max_episode_steps=agent.get("max_episode_steps"))
        horizon = agent.get("max_episode_steps") or product.max_episode_steps
        fig, ax = plt.subplots(figsize=(5.2, 3.2), dpi=110)
        for method in methods:
            finals, walls, xs, ys = [], [], None, []
            for seed in SEEDS:
                config = rlaf_learn.TrainConfig(
                    method=method, seed=seed, steps=steps,
                    agent=QConfig(**agent),
                    evaluation=EvalConfig(eval_every=25_600 if product.stochastic else 1024,
                                          eval_episodes=200, final_eval_episodes=10_000),
                    **task)
                out = runs / f"{name}-{method}-{seed}"
                t0 = time.perf_counter()
                summary = rlaf_learn.train(config, out, overwrite=True)
                walls.append(time.perf_counter() - t0)
                x, y = _curve(out)
                xs = x if xs is None or len(x) < len(xs) else xs
                ys.append(y)
                if product.stochastic:
                    q = np.load(out / "checkpoint" / "arrays.npz")["learner.q"]
                    finals.append(success_probability(product, horizon, q))
                else:
                    finals.append(summary["mean_length"] if summary["success_rate"] == 1.0
                                  else float("nan"))
            n = min(len(y) for y in ys)
            mean = np.mean([y[:n] for y in ys], axis=0)
            assert xs is not None
            ax.plot(xs[:n], mean, label=method)
            if product.stochastic:
                kind = get_method(method)
                table = kind(product, kind.Settings().resolve(task["env"]), gamma=0.99,
                             seed=0).start(np.random.default_rng(0)) if not kind.learned else None
                own = ""
                if table is not None:
                    own_p = success_probability(product, horizon, optimal_q(product, table, 0.99))
                    own = f"; its own reward's optimal policy {own_p:.4f}"
                best = success_probability(product, horizon)
                optimum = f"success probability {best:.4f} at most{own}"
                trained = "success probability " + ", ".join(f"{v:.4f}" for v in finals)
            else:
                optimum = f"{optimal_steps(product)} steps"
                trained = "lengths " + ", ".join(f"{v:g}" for v in finals)
            print(f"| {title} | {method} | {optimum} | {trained} | {steps:,} | "
                  f"{np.mean(walls):.1f} |")
        if product.stochastic:
            ax.axhline(success_probability(product, horizon), color="grey", ls="--", lw=0.8,
                       label="best possible")
        ax.set_xscale("log")
        ax.set_xlabel("env steps (log scale)")
        ax.set_ylabel("greedy success rate")
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(f"{title}: mean of {len(SEEDS)} seeds", fontsize=9)
        ax.legend(fontsize=8, frameon=False)
        fig.tight_layout()
        fig.savefig(FIGURES / f"{name}.png")
        plt.close(fig)


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp))
