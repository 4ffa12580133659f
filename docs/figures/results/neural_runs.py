"""The record of the neural route's runs on the continuous tasks, and the tables made from it.

docs/results.md's tables of TD3 runs from "Twelfth runs" on are this script's output. Each run
of ``rlaf train`` is one row of ``neural_runs.csv`` (beside this file), computed from its run
folder's ``summary.json`` and ``eval.csv``; run folders are large and do not live in the
repository, the rows do, so that the five-seed tables can be made from runs of several
sessions. The rows of "Tenth runs" and "Eleventh runs" made at the current default's training
were read back from results.md's tables (which a script had made from their run folders);
they lack ``ended_at`` where the table did not give it.

    cd docs/figures/results
    ../../../.venv/bin/python neural_runs.py add --section S --commit C --load L DIR...
    ../../../.venv/bin/python neural_runs.py rows [--section S]   # the per-run table
    ../../../.venv/bin/python neural_runs.py matrix               # env x method summary
    ../../../.venv/bin/python neural_runs.py counts               # method x env, k of n
    ../../../.venv/bin/python neural_runs.py figure               # draws neural_runs.png
    ../../../.venv/bin/python neural_runs.py claim                # the paper's claim, tested
    ../../../.venv/bin/python neural_runs.py claim --ours online --against crm   # any pairs

Columns of a row (the env steps are those of the fair clock: the agent's, the reward data's
and the checks'):

- ``first_solved``: env steps of the first greedy evaluation with success >= 0.95 (the
  continuous tasks have no known optimum, so the length is not part of it); empty if none.
- ``solved_from``: of the first evaluation after which every evaluation is at >= 0.95;
  empty if the last one is not.
- ``share_from_50k``: the share of evaluations from 50,000 env steps on at >= 0.95 (empty
  when the run ended before, e.g. ``dynamic``'s stopping rule).
- ``final_success``, ``final_length``: the final evaluation (100 greedy episodes).
- ``kept_at``: agent env steps of the checked policy the run delivered (empty: none kept).
- ``ended_at``: env steps of the whole run (empty in rows read back from results.md's
  tables, which give it only for runs that were not solved or stopped early).
- ``load``: what ran beside it on the two cores: ``alone`` (nothing: the user's case of one
  ``rlaf train``), ``two`` (one other run, as most runs were made) or ``loaded`` (more
  processes for part of its time: its wall time is an upper bound). Runs are deterministic,
  so a run made again only to time it has the same results and another row.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
CSV = HERE / "neural_runs.csv"
FIGURE = HERE / "neural_runs.png"
FIELDS = ("section", "commit", "env", "method", "seed", "first_solved", "solved_from",
          "share_from_50k", "ended_at", "final_success", "final_length", "kept_at",
          "check_steps", "wall_min", "load", "episodes")
LOADS = ("alone", "two", "loaded")
ENVS = ("rlaf/BuildingBridgeContinuous-v0", "rlaf/DungeonQuestContinuous-v0",
        "rlaf/WarehouseRobotics-v0", "rlaf/IronSwordContinuous-v0",
        "rlaf/BlindCraftsmanContinuous-v0")
METHODS = ("static", "dynamic", "crm", "online", "known", "shaping", "rm", "lpopl")
#: A run ended solved when its final evaluation's greedy success is at least this.
ENDED = 0.9
BUDGET = 100_000


def row_of(folder: Path, section: str, commit: str, load: str) -> dict[str, str]:
    """One run folder as a row (read as `rlaf compare` reads it, judged by its criterion)."""
    from rlaf_learn.experiments.curves import load_run

    run = load_run(folder)
    summary = run.summary
    steps = run.eval_steps.astype(int)
    hits = run.solved_evals()
    first = run.solved_at()
    tail = len(hits)
    while tail > 0 and hits[tail - 1]:
        tail -= 1
    late = hits[steps >= 50_000]
    kept = summary.get("kept_policy_agent_steps")
    return {
        "section": section, "commit": commit, "env": run.env, "method": run.method,
        "seed": str(run.seed),
        "first_solved": "" if first is None else str(int(first)),
        "solved_from": str(steps[tail]) if tail < len(steps) else "",
        "share_from_50k": f"{late.mean():.2f}" if late.size else "",
        "ended_at": str(summary["env_steps"]),
        "final_success": f"{summary['success_rate']:.2f}",
        "final_length": f"{summary['mean_length']:.1f}",
        "kept_at": "" if kept is None else str(kept),
        "check_steps": str(summary.get("check_env_steps", 0)),
        "wall_min": f"{summary['wall_s'] / 60:.1f}", "load": load,
        "episodes": str(summary["episodes"]),
    }


def read() -> list[dict[str, str]]:
    if not CSV.is_file():
        return []
    with open(CSV, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def add(folders: list[Path], section: str, commit: str, load: str) -> None:
    rows = read()
    known = {(r["section"], r["env"], r["method"], r["seed"]) for r in rows}
    for folder in folders:
        row = row_of(folder, section, commit, load)
        key = (row["section"], row["env"], row["method"], row["seed"])
        if key in known:
            sys.exit(f"neural_runs.py: {folder}: {key} is in {CSV.name} already")
        known.add(key)
        rows.append(row)
    with open(CSV, "w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, FIELDS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def _n(text: str) -> str:
    return f"{int(text):,}"


def _wall(row: dict[str, str]) -> str:
    return f"{row['wall_min']} min" + {"alone": " (alone)", "two": "", "loaded": " (loaded)"}[
        row["load"]]


def table_rows(rows: list[dict[str, str]]) -> str:
    """The per-run table of docs/results.md."""
    out = ["| env | method | seed | first solved (env steps) | solved from then on | share "
           "from 50k | final greedy success | final length | kept at (agent env steps) | "
           "checks (env steps) | wall | episodes |", "|" + "---|" * 12]
    for r in rows:
        first = _n(r["first_solved"]) if r["first_solved"] else f"not in {_n(r['ended_at'])}"
        since = (_n(r["solved_from"]) if r["solved_from"] else
                 "never" if r["first_solved"] else "")
        share = r["share_from_50k"] or f"- (ended at {_n(r['ended_at'])})"
        success = float(r["final_success"])
        final = f"**{success:.2f}**" if _ended(r) else f"{success:.2f}"
        kept = _n(r["kept_at"]) if r["kept_at"] else "none"
        out.append(f"| `{r['env']}` | `{r['method']}` | {r['seed']} | {first} | {since} | "
                   f"{share} | {final} | {float(r['final_length']):.0f} | {kept} | "
                   f"{_n(r['check_steps'])} | {_wall(r)} | {r['episodes']} |")
    return "\n".join(out)


def latest(rows: list[dict[str, str]]) -> dict[tuple[str, str, str], dict[str, str]]:
    """The last row of each (env, method, seed): its results (a run made again has the same)."""
    return {(r["env"], r["method"], r["seed"]): r for r in rows}


def _ended(row: dict[str, str]) -> bool:
    return float(row["final_success"]) >= ENDED


def _runs(by: dict[tuple[str, str, str], dict[str, str]], env: str, method: str
          ) -> list[dict[str, str]]:
    """The runs of ``env`` and ``method`` in :func:`latest`'s ``by``, by seed."""
    return [r for (e, m, _), r in sorted(by.items()) if e == env and m == method]


def _walls(rows: list[dict[str, str]], env: str, method: str, load: str) -> str:
    """The range of the wall times of the seeds of ``env`` and ``method`` run at ``load``."""
    by = {r["seed"]: float(r["wall_min"]) for r in rows
          if r["env"] == env and r["method"] == method and r["load"] == load}
    if not by:
        return "-"
    lo, hi = min(by.values()), max(by.values())
    text = f"{lo:.1f} min" if lo == hi else f"{lo:.1f}-{hi:.1f} min"
    return f"{text} ({len(by)} run{'s' * (len(by) != 1)})"


def matrix(rows: list[dict[str, str]]) -> str:
    """Per env and method: runs that ended at >= 0.9 of those made, the median env steps to
    the first solved evaluation (over the runs that ended at >= 0.9), and the wall times of
    the runs made alone and two at a time without other load."""
    by = latest(rows)
    out = ["| env | method | ended >= 0.9 | seeds | median first solved (env steps) of these | "
           "wall, alone | wall, two at a time |", "|---|---|---|---|---|---|---|"]
    for env in ENVS:
        for method in METHODS:
            runs = _runs(by, env, method)
            if not runs:
                continue
            ok = sum(map(_ended, runs))
            firsts = [int(r["first_solved"]) for r in runs if r["first_solved"] and _ended(r)]
            median = f"{statistics.median(firsts):,.0f}" if firsts else "-"
            seeds = ",".join(sorted((r["seed"] for r in runs), key=int))
            out.append(f"| `{env}` | `{method}` | {ok} of {len(runs)} | {seeds} | {median} | "
                       f"{_walls(rows, env, method, 'alone')} | "
                       f"{_walls(rows, env, method, 'two')} |")
    return "\n".join(out)


def counts(rows: list[dict[str, str]]) -> str:
    """Method by env: the runs that ended at >= 0.9 of those made (bold where all did)."""
    by = latest(rows)
    envs = [e for e in ENVS if any(k[0] == e for k in by)]
    out = ["| method | " + " | ".join(e.removeprefix("rlaf/").removesuffix("-v0")
                                     for e in envs) + " |", "|---|" + "---|" * len(envs)]
    for method in METHODS:
        cells = []
        for env in envs:
            runs = _runs(by, env, method)
            ok = sum(map(_ended, runs))
            cell = f"{ok} of {len(runs)}" if runs else "not run"
            cells.append(f"**{cell}**" if runs and ok == len(runs) else cell)
        if any(c != "not run" for c in cells):
            out.append(f"| `{method}` | " + " | ".join(cells) + " |")
    return "\n".join(out)


def figure(rows: list[dict[str, str]], path: Path) -> None:
    """Per env, one line per method: each seed's env steps to its first solved evaluation
    (a dot if the run ended at >= 0.9, a ring if it did not hold), a cross at the right edge
    for a run never solved."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    by = latest(rows)
    envs = [e for e in ENVS if any(k[0] == e for k in by)]
    fig = Figure(figsize=(4.2 * len(envs), 3.4))
    axes = fig.subplots(1, len(envs), sharey=True, squeeze=False)[0]
    for ax, env in zip(axes, envs, strict=True):
        for y, method in enumerate(METHODS):
            runs = _runs(by, env, method)
            held = [int(r["first_solved"]) for r in runs if r["first_solved"] and _ended(r)]
            lost = [int(r["first_solved"]) for r in runs
                    if r["first_solved"] and not _ended(r)]
            never = sum(not r["first_solved"] for r in runs)
            ax.plot(held, [y] * len(held), "o", color="C0", ms=5, alpha=0.7)
            ax.plot(lost, [y] * len(lost), "o", mfc="none", color="C3", ms=5)
            if never:
                ax.plot([BUDGET * 1.04], [y], "x", color="C3", ms=6)
                ax.annotate(f"{never}", (BUDGET * 1.04, y), xytext=(5, -3),
                            textcoords="offset points", fontsize=7, color="C3")
            if not runs:
                ax.annotate("not run", (BUDGET / 2, y), ha="center", va="center",
                            fontsize=7, color="0.6")
        ax.set(title=env.removeprefix("rlaf/").removesuffix("-v0"), xlim=(0, BUDGET * 1.12),
               xlabel="env steps to the first greedy success >= 0.95")
        ax.axvline(BUDGET, color="0.7", lw=0.8)
        ax.grid(alpha=0.3, axis="x")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
    axes[0].set_yticks(range(len(METHODS)), METHODS)
    axes[0].set_ylim(len(METHODS) - 0.5, -0.5)
    fig.suptitle("TD3 at the current default, one mark per seed: dot = ended solved, ring = "
                 "solved, then lost; x = never solved (count beside it)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


#: The paper's claim for continuous control: the preference methods beat these.
OURS, BASELINES = ("static", "dynamic"), ("known", "shaping")


def claim(rows: list[dict[str, str]], ours: Sequence[str] = OURS,
          baselines: Sequence[str] = BASELINES, envs: Sequence[str] = ENVS) -> str:
    """Per env, each of ``ours`` (the paper's claim: the preference methods) against each
    of ``baselines`` (the claim's: the known reward and DFA shaping): env steps to the first
    greedy evaluation at >= 0.95 (a run not solved within the budget, 100,000, counts as the
    budget: censored, tied with the others not solved by then, a run first solved only at
    the final evaluation a few env steps past it among them), two-sided Mann-Whitney U on the
    seeds' values, Holm-corrected over the env's pairs (rlaf_learn.experiments.stats, as
    `rlaf compare`)."""
    from rlaf_learn.experiments.stats import holm, mann_whitney_u

    by = latest(rows)
    out = ["| env | pair | seeds | median env steps to the first >= 0.95 (never: 100,000) | "
           "ended >= 0.9 | p (Holm) |", "|---|---|---|---|---|---|"]

    for env in envs:
        runs = {m: _runs(by, env, m) for m in (*ours, *baselines)}
        steps = {m: [min(float(r["first_solved"] or BUDGET), BUDGET) for r in rs]
                 for m, rs in runs.items()}
        pairs = [(a, b) for a in ours for b in baselines
                 if len(steps[a]) >= 2 and len(steps[b]) >= 2]
        if not pairs:
            continue
        ps = holm([mann_whitney_u(steps[a], steps[b])[1] for a, b in pairs])
        for (a, b), p in zip(pairs, ps, strict=True):
            x, y = steps[a], steps[b]
            out.append(f"| `{env}` | `{a}` vs `{b}` | {len(x)} vs {len(y)} | "
                       f"{statistics.median(x):,.0f} vs {statistics.median(y):,.0f} | "
                       f"{sum(map(_ended, runs[a]))} vs {sum(map(_ended, runs[b]))} | "
                       f"{p:.3f} |")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("add", help="append the rows of run folders")
    a.add_argument("--section", required=True)
    a.add_argument("--commit", required=True)
    a.add_argument("--load", required=True, choices=LOADS)
    a.add_argument("folders", nargs="+", type=Path)
    r = sub.add_parser("rows", help="the per-run table")
    r.add_argument("--section")
    sub.add_parser("matrix", help="the env x method summary")
    sub.add_parser("counts", help="method x env: the runs that ended solved")
    sub.add_parser("figure", help=f"draw {FIGURE.name}")
    c = sub.add_parser("claim", help="methods against methods, by env steps to solved "
                       "(default: the paper's claim, static and dynamic against known "
                       "and shaping)")
    c.add_argument("--ours", nargs="+", choices=METHODS, default=OURS, metavar="METHOD",
                   help=f"methods tested (default: {' '.join(OURS)})")
    c.add_argument("--against", nargs="+", choices=METHODS, default=BASELINES, metavar="METHOD",
                   help=f"methods they are tested against (default: {' '.join(BASELINES)})")
    c.add_argument("--env", nargs="+", choices=ENVS, default=ENVS, metavar="ENV",
                   help="the envs, in this order (default: all five)")
    args = p.parse_args()
    if args.command == "add":
        add(args.folders, args.section, args.commit, args.load)
    elif args.command == "rows":
        print(table_rows([x for x in read() if args.section in (None, x["section"])]))
    elif args.command == "matrix":
        print(matrix(read()))
    elif args.command == "counts":
        print(counts(read()))
    elif args.command == "claim":
        print(claim(read(), args.ours, args.against, args.env))
    else:
        figure(read(), FIGURE)


if __name__ == "__main__":
    main()
