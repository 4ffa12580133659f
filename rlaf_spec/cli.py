"""`rlaf check`, `rlaf compile`, `rlaf render`: the spec side of the command line.

Registered into the `rlaf` dispatcher (:mod:`rlaf_learn.cli`); this module
imports nothing from rlaf_learn and no torch.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from rlaf_spec import analysis
from rlaf_spec.compile import DEFAULT_MAX_STATES, compile
from rlaf_spec.dfa import DFA
from rlaf_spec.errors import RlafError
from rlaf_spec.render import to_dot, to_svg
from rlaf_spec.shipped import spec_argument
from rlaf_spec.spec import load_spec

__all__ = ["register", "load_dfa"]


def _add_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", metavar="SPEC.ltl", type=spec_argument,
                   help="a spec file, or the name of a shipped task (e.g. dungeon_quest)")
    p.add_argument("--formula", metavar="TEXT", help="a bare formula instead of a spec file")
    p.add_argument("--max-states", type=int, default=DEFAULT_MAX_STATES, metavar="N",
                   help=f"stop with an error past N states (default {DEFAULT_MAX_STATES})")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the spec commands to the `rlaf` dispatcher."""
    p = sub.add_parser("check", help="parse and compile a spec, print a summary")
    _add_source(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("compile", help="compile a spec to JSON, DOT or SVG")
    _add_source(p)
    p.add_argument("--format", choices=("json", "dot", "svg"), default="json")
    p.add_argument("-o", "--out", metavar="OUT", help="write here instead of stdout")
    p.set_defaults(func=cmd_compile)

    p = sub.add_parser("render", help="draw a spec's DFA as SVG")
    _add_source(p)
    p.add_argument("-o", "--out", metavar="OUT.svg", required=True)
    p.set_defaults(func=cmd_render)


def load_dfa(args: argparse.Namespace) -> DFA:
    """The DFA named on the command line: ``SPEC`` or ``--formula TEXT``."""
    if (args.spec is None) == (args.formula is None):
        raise RlafError("give either a spec file or --formula TEXT (exactly one)")
    if args.formula is not None:
        return compile(args.formula, max_states=args.max_states)
    return load_spec(args.spec, max_states=args.max_states).dfa


def _write(text: str, out: str | None) -> None:
    if out is None:
        sys.stdout.write(text)
        return
    path = Path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise RlafError(f"cannot write {path}: {exc}") from None
    print(f"wrote {path}", file=sys.stderr)


def cmd_check(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    dfa = load_dfa(args)
    elapsed = time.perf_counter() - t0
    dist = analysis.distances(dfa)
    sinks = sorted(analysis.rejecting_sinks(dfa))
    edges = len(dfa.transitions())
    label = dfa.name or args.formula
    print(f"{label}: ok ({elapsed * 1000:.1f} ms)")
    print(f"  propositions: {', '.join(dfa.props) or '(none)'}")
    for g in dfa.exclusive:
        print(f"  exclusive:    {', '.join(sorted(g))}")
    print(f"  states:       {dfa.states} ({edges} edges), initial {dfa.initial}")
    print(f"  accepting:    {', '.join(map(str, sorted(dfa.accepting))) or '(none)'}")
    print(f"  rejecting sinks: {', '.join(map(str, sinks)) or '(none)'}")
    d0 = dist[dfa.initial]
    if d0 == float("inf"):
        print("  the formula is unsatisfiable: no trace is accepted")
        return 0
    print(f"  shortest accepted trace: {int(d0)} letters")
    order = analysis.subgoal_order(dfa)
    if order:
        print("  subgoal order (distance to acceptance: states -> next subgoals):")
        for step in order:
            goals = ", ".join(sorted(step.subgoals)) or "(any letter)"
            states = ", ".join(map(str, step.states))
            print(f"    {step.distance}: {states} -> {goals}")
    return 0


def cmd_compile(args: argparse.Namespace) -> int:
    dfa = load_dfa(args)
    if args.format == "json":
        text = json.dumps(dfa.to_json(), indent=2) + "\n"
    elif args.format == "dot":
        text = to_dot(dfa)
    else:
        text = to_svg(dfa)
    _write(text, args.out)
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    _write(to_svg(load_dfa(args)), args.out)
    return 0
