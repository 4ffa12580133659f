"""``python -m rlaf_learn.demo`` (what ``make demo`` runs): RLAF end to end on a shipped spec.

Compiles ``specs/dungeon_quest.ltl`` to its DFA, trains the ``dynamic`` RLAF
method on ``rlaf/DungeonQuest-v0`` with the env's default budget (the DFA's
ranking of the agent's own rollouts is the only feedback), and prints the
summary next to the optimum of ``rlaf solve`` and where the learning curve
is. It takes a few seconds (well under two minutes on two cores).

    python -m rlaf_learn.demo [--out runs/demo] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

ENV = "rlaf/DungeonQuest-v0"
METHOD = "dynamic"


def main(argv: Sequence[str] | None = None) -> int:
    """Train, then print what came out; returns the exit status."""
    from rlaf_learn.cli import main as rlaf
    from rlaf_learn.envs.registry import spec_path

    p = argparse.ArgumentParser(prog="python -m rlaf_learn.demo",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--out", default="runs/demo", help="run folder (default: runs/demo)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    spec = spec_path(ENV)
    print(f"spec {spec}:")
    status = rlaf(["check", str(spec)])
    if status:
        return status
    print(f"\ntraining `{METHOD}` on {ENV} (seed {args.seed}) into {args.out} ...", flush=True)
    status = rlaf(["train", "--env", ENV, "--method", METHOD, "--seed", str(args.seed),
                   "--out", args.out])
    if status:
        return status
    out = Path(args.out)
    s = json.loads((out / "summary.json").read_text())
    print(f"\ngreedy policy: success {s['success_rate']:.0%}, {s['mean_length']:.1f} steps "
          f"(optimum {s['optimal_steps']}), true return {s['mean_true_return']:.1f}")
    print(f"cost: {s['env_steps']:,} env steps ({s['reward_env_steps']:,} of them rollouts for "
          f"the reward), {s.get('rounds', 0)} rounds, {s['wall_s']:.1f} s "
          f"({s['reward_model_s']:.1f} s reward model); held-out preference accuracy "
          f"{s['heldout_accuracy']:.3f}")
    print(f"learning curve: {out / 'learning_curve.png'}")
    print(f"all files: {out}/ (config.json, metrics.csv, eval.csv, summary.json, checkpoint/)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
