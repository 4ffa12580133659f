"""``python -m rlaf_learn.demo`` (what ``make demo`` runs): RLAF end to end on a shipped spec.

Compiles the spec of ``rlaf/DungeonQuest-v0`` (``specs/dungeon_quest.ltl``)
with :func:`rlaf_spec.load_spec` and prints its DFA's summary, trains the
``dynamic`` RLAF method on the env with its default budget through
:func:`rlaf_learn.train` (the DFA's ranking of the agent's own rollouts is
the only feedback), showing the progress ``rlaf train`` shows, and prints the
summary next to the optimum and where the learning curve is. It takes a few
seconds (well under two minutes on two cores).

    python -m rlaf_learn.demo [--out runs/demo] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import rlaf_learn
import rlaf_spec
from rlaf_learn.cli.progress import train_progress
from rlaf_learn.envs.registry import spec_path
from rlaf_spec import analysis

ENV = "rlaf/DungeonQuest-v0"
METHOD = "dynamic"


def spec_summary(dfa: rlaf_spec.DFA) -> list[str]:
    """The lines that describe a compiled spec: alphabet, states, subgoal order."""
    lines = [f"  propositions: {', '.join(dfa.props)}",
             f"  states:       {dfa.states} ({len(dfa.transitions())} edges), "
             f"initial {dfa.initial}, accepting {', '.join(map(str, sorted(dfa.accepting)))}"]
    d0 = analysis.distances(dfa)[dfa.initial]
    if d0 == float("inf"):
        return [*lines, "  unsatisfiable: no trace is accepted"]
    lines.append(f"  shortest accepted trace: {int(d0)} letters; subgoal order:")
    for step in analysis.subgoal_order(dfa):
        goals = ", ".join(sorted(step.subgoals)) or "(any letter)"
        lines.append(f"    {step.distance} to go: states {', '.join(map(str, step.states))} "
                     f"-> {goals}")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    """Compile, train, then print what came out; returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m rlaf_learn.demo",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--out", default="runs/demo", help="run folder (default: runs/demo)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    try:
        path = spec_path(ENV)
        t0 = time.perf_counter()
        dfa = rlaf_spec.load_spec(path).dfa
        print(f"spec {path}: compiled in {(time.perf_counter() - t0) * 1000:.0f} ms")
        print("\n".join(spec_summary(dfa)))
        print(f"\ntraining `{METHOD}` on {ENV} (seed {args.seed}) into {args.out} ...",
              flush=True)
        config = rlaf_learn.TrainConfig(ENV, METHOD, seed=args.seed)
        show, close = train_progress(f"{METHOD} {ENV.removeprefix('rlaf/')}")
        try:
            s = rlaf_learn.train(config, args.out, show, overwrite=True)
        finally:
            close()
    except rlaf_spec.RlafError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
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
