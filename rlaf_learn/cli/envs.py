"""``rlaf envs``, ``rlaf show`` and ``rlaf solve``: list, draw and solve the environments.

Registered into the ``rlaf`` dispatcher (:mod:`rlaf_learn.cli`) by
:func:`register`. Handlers return the exit status; a user's mistake (an
unknown id, ``solve`` on a continuous env) raises
:class:`~rlaf_spec.errors.RlafError`, which the dispatcher prints.
"""

from __future__ import annotations

import argparse
import io
import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rlaf_learn.envs.registry import ENVS, entry, spec_path
from rlaf_learn.experiments.run_files import write_bytes
from rlaf_spec.errors import RlafError

__all__ = ["register", "env_table", "save_layout_png"]


def _rel(path: Path) -> str:
    """``path`` relative to the working directory when it lies below it, else absolute."""
    path = path.resolve()
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def env_table() -> list[dict[str, Any]]:
    """One dict per registered env: id, spec, task, discrete, step limit, spaces, description."""
    rows = []
    for e in ENVS.values():
        env = gym.make(e.id)
        rows.append({
            "id": e.id, "spec": _rel(spec_path(e.id)), "task": e.task, "discrete": e.discrete,
            "max_episode_steps": e.max_episode_steps,
            "observation_space": str(env.observation_space),
            "action_space": str(env.action_space),
            "props": list(env.unwrapped.props),  # type: ignore[attr-defined]
            "description": e.description,
        })
        env.close()
    return rows


def _envs(args: argparse.Namespace) -> int:
    rows = env_table()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    cols = ("id", "spec", "max_episode_steps", "observation_space", "action_space")
    heads = ("id", "spec", "steps", "observation", "action")
    widths = [max(len(h), *(len(str(r[c])) for r in rows))
              for h, c in zip(heads, cols, strict=True)]
    print("  ".join(h.ljust(w) for h, w in zip(heads, widths, strict=True)).rstrip())
    for r in rows:
        print("  ".join(str(r[c]).ljust(w) for c, w in zip(cols, widths, strict=True)).rstrip())
    return 0


#: Picture formats of ``rlaf show -o``, by file suffix.
PICTURE_FORMATS = ("png", "svg", "pdf")


def _picture_format(out: str | os.PathLike[str]) -> str:
    suffix = Path(out).suffix.lower().removeprefix(".")
    if suffix not in PICTURE_FORMATS:
        raise RlafError(f"{os.fspath(out)}: cannot tell the picture format from the suffix "
                        f"{Path(out).suffix or '(none)'!r}; end the name in "
                        + ", ".join("." + f for f in PICTURE_FORMATS))
    return suffix


def save_layout_png(env_id: str, out: str | os.PathLike[str]) -> None:
    """Draw the start state of ``env_id`` with a colour legend into a PNG (or SVG, PDF) file.

    The format follows the suffix of ``out``; the file is written atomically.
    """
    fmt = _picture_format(out)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from rlaf_learn.envs.layouts import PROP_COLOURS
    from rlaf_learn.envs.mountain_car import MountainCarCollection

    entry(env_id)
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    img = np.asarray(env.render())
    unwrapped = env.unwrapped
    colours = dict(PROP_COLOURS)
    if isinstance(unwrapped, MountainCarCollection):
        colours.update(power_cell=(240, 210, 30), sensor_array=(60, 170, 220),
                       data_crystal=(200, 90, 200), base_station=(60, 180, 80))
    props = unwrapped.props  # type: ignore[attr-defined]
    h, w = img.shape[:2]
    fig, ax = plt.subplots(figsize=(max(3.0, w / 60 + 1.8), max(2.0, h / 60 + 0.6)), dpi=100)
    ax.imshow(img)
    ax.set_axis_off()
    ax.set_title(env_id, fontsize=9)
    handles = [Patch(color="#{:02x}{:02x}{:02x}".format(*colours[p]), label=p) for p in props]
    layout = getattr(unwrapped, "layout", None)
    terrain = {"#": ("rock", "#464646"), "~": ("river", "#4682dc"), "^": ("tree", "#1e6e32")}
    if isinstance(unwrapped, MountainCarCollection):
        handles += [Patch(color="#464646", label="rock"), Patch(color="#dc3c3c", label="energy")]
    elif layout is not None:
        present = set("".join(layout.rows))
        handles += [Patch(color=c, label=n) for ch, (n, c) in terrain.items() if ch in present]
    handles.append(Patch(color="black", label="agent"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              frameon=False)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, bbox_inches="tight")
    plt.close(fig)
    env.close()
    write_bytes(out, buf.getvalue())


def _show(args: argparse.Namespace) -> int:
    entry(args.env_id)
    if args.output:
        _picture_format(args.output)  # before the drawing, which takes a while
        save_layout_png(args.env_id, args.output)
        print(f"wrote {args.output}")
        return 0
    env = gym.make(args.env_id, render_mode="ansi")
    env.reset(seed=0)
    print(env.render(), end="")
    env.close()
    return 0


def _solve(args: argparse.Namespace) -> int:
    from rlaf_learn.agents.q_learning import QConfig, RewardTable, optimal_q
    from rlaf_learn.tasks.solve import check_labels, optimal_steps, success_probability
    from rlaf_learn.tasks.task import is_user_env, tabular_product

    if not is_user_env(args.env_id):
        entry(args.env_id)
        if args.labeller or args.state_key or args.env_kwargs:
            raise RlafError(f"--labeller, --state-key and --env-kwargs are for your own env; "
                            f"{args.env_id} labels its own states")
    product = tabular_product(args.env_id, args.spec, args.labeller, None, args.state_key,
                              args.env_kwargs, args.max_episode_steps)
    if not is_user_env(args.env_id):
        check_labels(product, args.env_id, args.spec)  # names what the env never labels
    steps = optimal_steps(product)
    out: dict[str, Any] = {"env": args.env_id, "optimal_steps": steps}
    if product.stochastic:
        horizon = product.max_episode_steps
        if horizon is None:
            raise RlafError(f"{args.env_id} is stochastic and has no registered step limit; "
                            "give --max-episode-steps N (the horizon of the success "
                            "probability)")
        gamma = QConfig().gamma
        known = optimal_q(product, RewardTable.ending(product.flat_reward), gamma)
        out.update(stochastic=True, horizon=horizon,
                   max_success_probability=round(success_probability(product, horizon), 4),
                   known_reward_success_probability=round(
                       success_probability(product, horizon, known), 4),
                   gamma=gamma)
    if args.json:
        print(json.dumps(out))
    elif steps is None:
        print(f"{args.env_id}: acceptance is unreachable from the start state")
    elif product.stochastic:
        print(f"{args.env_id}: stochastic; acceptance possible in {steps} steps at best; "
              f"within {out['horizon']} steps with probability at most "
              f"{out['max_success_probability']}; the optimal policy of the known reward "
              f"(gamma {gamma}) succeeds with probability "
              f"{out['known_reward_success_probability']}")
    else:
        print(f"{args.env_id}: {steps} steps to acceptance (optimal)")
    return 0 if steps is not None else 1


def register(subparsers: Any) -> None:
    """Add ``envs``, ``show`` and ``solve`` to the ``rlaf`` dispatcher."""
    p = subparsers.add_parser("envs", help="list the registered environments",
                              description="List every rlaf/ environment with its spec, "
                              "spaces and step limit.")
    p.add_argument("--json", action="store_true", help="print a JSON list of objects")
    p.set_defaults(func=_envs)

    p = subparsers.add_parser("show", help="draw an environment's layout",
                              description="Print the layout as text, or draw it into a PNG.")
    p.add_argument("env_id", metavar="ENV_ID", help="e.g. rlaf/IronSword-v0 (see `rlaf envs`)")
    p.add_argument("-o", "--output", metavar="PNG",
                   help="write a picture instead of text (.png, .svg or .pdf)")
    p.set_defaults(func=_show)

    p = subparsers.add_parser("solve", help="optimal steps to acceptance (discrete envs)",
                              description="Exact breadth-first search on the product of a "
                              "discrete environment and its spec's DFA; for a stochastic env "
                              "also the best probability of acceptance within the step limit.")
    p.add_argument("env_id", metavar="ENV_ID",
                   help="a discrete env id (see `rlaf envs`), or your own env: a gymnasium id "
                        "or package.module:Class with --labeller and --spec")
    p.add_argument("--spec", metavar="SPEC.ltl", help="another spec (default: the env's own)")
    p.add_argument("--labeller", metavar="MODULE:FUNCTION",
                   help="your env's labelling function, (env, obs, info) -> set of "
                        "propositions")
    p.add_argument("--state-key", metavar="MODULE:FUNCTION",
                   help="what identifies your env's state (default: a Discrete observation)")
    p.add_argument("--env-kwargs", metavar="JSON", help="keyword arguments of your env")
    p.add_argument("--max-episode-steps", metavar="N", type=int,
                   help="step limit (default: the env's registered one)")
    p.add_argument("--json", action="store_true",
                   help='print {"env": ..., "optimal_steps": N}')
    p.set_defaults(func=_solve)
