"""The report of a comparison folder: ``summary.csv``, ``report.md`` and the figures.

Per (env, method), :func:`summarise` reduces the per-seed metrics of
:mod:`~rlaf_learn.experiments.curves` to a mean with a 95% t-interval
(:mod:`~rlaf_learn.experiments.stats`); the areas under the curves are taken
up to the env's horizon, where the fastest method has converged (DESIGN 5.2).
Per env, the method that needs the fewest env steps to the criterion (greedy
success >= 95% at <= 1.1x the optimal length) is compared with every other
method by a two-sided Mann-Whitney U test on the per-seed values,
Holm-corrected over the comparisons of that env (:func:`rank_methods`).
:func:`write_report` writes the table, the Markdown and the plots
(:mod:`~rlaf_learn.experiments.plots`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlaf_learn.experiments.curves import (
    METRICS,
    RATES,
    Run,
    by_env,
    horizon,
    load_runs,
    optimum,
    reward_horizon,
    run_metrics,
)
from rlaf_learn.experiments.grid import FAILED_DIR, Job, env_slug
from rlaf_learn.experiments.plots import plot_env
from rlaf_learn.experiments.run_files import write_csv, write_text
from rlaf_learn.experiments.stats import Interval, holm, interval, mann_whitney_u

__all__ = ["Comparison", "Row", "env_sentence", "env_table", "failures", "horizons_sentence",
           "rank_methods", "steps_text",
           "report_markdown", "summarise", "write_report", "write_summary_csv"]


@dataclass(frozen=True)
class Row:
    """One line of ``summary.csv``: a method on an env, every metric over its seeds."""

    env: str
    method: str
    seeds: tuple[int, ...]
    budget: int
    horizon: int
    """Env steps the success area spans (the env's :func:`horizon`)."""
    reward_horizon: int
    """Env steps the reward area spans (the env's :func:`reward_horizon`)."""
    optimal_steps: int | None
    metrics: dict[str, Interval]
    reached_95: int
    """Seeds whose greedy success reached 95% within the budget."""
    per_seed: dict[str, tuple[float, ...]]


def summarise(runs: Iterable[Run]) -> list[Row]:
    """One :class:`Row` per (env, method), in first-seen order.

    All seeds of an env share one budget (the largest), so curves and areas compare.
    """
    rows = []
    for env, methods in by_env(runs).items():
        budget = max(r.budget for rs in methods.values() for r in rs)
        opt = optimum(env)
        everyone = [r for rs in methods.values() for r in rs]
        span = horizon(everyone, budget)
        rspan = max(span, reward_horizon(everyone, budget))
        for method, rs in methods.items():
            per = [run_metrics(r, budget, span, rspan) for r in rs]
            keys = [k for k, _, _ in METRICS]
            rows.append(Row(
                env, method, tuple(r.seed for r in rs), budget, span, rspan,
                opt[0] if opt else None,
                {k: interval([p[k] for p in per], k in RATES) for k in keys},
                int(sum(p["reached_95"] for p in per)),
                {k: tuple(p[k] for p in per) for k in keys}))
    return rows


#: Metrics where less is better (the best method has the smallest mean).
LOWER_IS_BETTER = frozenset({"steps_to_95", "mean_length", "length_ratio", "wall_s"})

#: The metric that ranks the methods of a report (DESIGN 5.2's headline figure).
HEADLINE = "steps_to_95"


@dataclass(frozen=True)
class Comparison:
    """The best method of an env by a metric, tested against each other method."""

    env: str
    best: str
    others: tuple[tuple[str, float, float], ...]
    """``(method, raw p, Holm-adjusted p)`` for every other method, best first."""
    alpha: float = 0.05

    @property
    def significant(self) -> tuple[str, ...]:
        """The methods the best one beats at level ``alpha`` (after Holm)."""
        return tuple(m for m, _, p in self.others if p < self.alpha)


def rank_methods(rows: Sequence[Row], metric: str = HEADLINE,
                 alpha: float = 0.05) -> dict[str, Comparison]:
    """Per env: the method with the best mean ``metric`` (the smallest for those of
    :data:`LOWER_IS_BETTER`, else the largest), tested against every other.

    Two-sided Mann-Whitney U on the per-seed values, Holm-corrected within the env.
    """
    out: dict[str, Comparison] = {}
    envs: dict[str, list[Row]] = {}
    for r in rows:
        envs.setdefault(r.env, []).append(r)
    for env, rs in envs.items():
        scored = [r for r in rs if all(math.isfinite(x) for x in r.per_seed[metric])]
        if not scored:
            continue
        sign = -1.0 if metric in LOWER_IS_BETTER else 1.0
        best = max(scored, key=lambda r: sign * r.metrics[metric].mean)
        others = [r for r in scored if r is not best]
        raw = [mann_whitney_u(best.per_seed[metric], r.per_seed[metric])[1] for r in others]
        adj = holm(raw)
        trio = sorted(zip([r.method for r in others], raw, adj, strict=True),
                      key=lambda t: -sign * next(r.metrics[metric].mean for r in others
                                                 if r.method == t[0]))
        out[env] = Comparison(env, best.method, tuple(trio), alpha)
    return out


def steps_text(row: Row, at_least: bool = False) -> str:
    """``mean [lo, hi]`` of a row's env steps to the criterion (the mean alone for one
    seed), with ``(k/n reached)`` when some seeds never got there; ``at_least`` marks such
    a censored mean with ``>=``."""
    iv = row.metrics["steps_to_95"]
    text = f"{iv.mean:,.0f} [{iv.lo:,.0f}, {iv.hi:,.0f}]" if iv.n > 1 else f"{iv.mean:,.0f}"
    if row.reached_95 < len(row.seeds):
        text = (">= " if at_least else "") + f"{text} ({row.reached_95}/{len(row.seeds)} reached)"
    return text


def _p(p: float) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def env_sentence(cmp: Comparison, rows: Sequence[Row], metric: str = HEADLINE) -> str:
    """One sentence: which method is best on an env and whether the lead is significant."""
    row = {r.method: r for r in rows if r.env == cmp.env}
    best = row[cmp.best]
    title = next(t for k, t, _ in METRICS if k == metric)
    what = ("needs the fewest env steps to the criterion" if metric == "steps_to_95" else
            f"has the {'smallest' if metric in LOWER_IS_BETTER else 'largest'} {title}")
    shown = steps_text(best) if metric == "steps_to_95" else best.metrics[metric].fmt()
    n = len(best.seeds)
    head = f"On `{cmp.env}`, `{cmp.best}` {what} ({shown}, {n} seed{'s' * (n != 1)})"
    if not cmp.others:
        return head + "; it is the only method."
    not_sig = [(m, p) for m, _, p in cmp.others if p >= cmp.alpha]
    test = "two-sided Mann-Whitney U on the per-seed values, Holm-corrected"
    if not not_sig:
        worst = max(p for _, _, p in cmp.others)
        return head + (f"; it is significantly ahead of every other method "
                       f"({test}, all adjusted {_p(worst).replace('p =', 'p <=')}).")
    ties = ", ".join(f"`{m}` ({_p(p)})" for m, p in not_sig)
    if len(not_sig) == len(cmp.others):
        return head + (f", but the lead is not significant against any other method "
                       f"({test}): {ties}.")
    beaten = ", ".join(f"`{m}`" for m in cmp.significant)
    return head + (f"; it is significantly ahead of {beaten}, but not of {ties} ({test}).")


def horizons_sentence(row: Row) -> str:
    """What the areas of an env's rows span."""
    return (f"Success AUC over the first {row.horizon:,} env steps (where the fastest method "
            f"reaches the criterion on every seed), reward AUC over the first "
            f"{row.reward_horizon:,} (where the fastest method's reward per cumulative steps "
            f"has converged); budget {row.budget:,}.")


def _num(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6g}"


def write_summary_csv(rows: Sequence[Row], path: str | os.PathLike[str]) -> Path:
    """``summary.csv``: per env and method, each metric's mean and 95% interval over seeds."""
    cols = ["env", "method", "seeds", "budget", "horizon", "reward_horizon", "optimal_steps",
            "reached_95"]
    for k, _, _ in METRICS:
        cols += [k, f"{k}_lo", f"{k}_hi"]
    lines = []
    for r in rows:
        line: list[Any] = [r.env, r.method, len(r.seeds), r.budget, r.horizon, r.reward_horizon,
                           r.optimal_steps if r.optimal_steps is not None else "",
                           r.reached_95]
        for k, _, _ in METRICS:
            iv = r.metrics[k]
            line += [_num(iv.mean), _num(iv.lo), _num(iv.hi)]
        lines.append(line)
    return write_csv(path, cols, lines)


def env_table(rows: Sequence[Row]) -> list[str]:
    """The Markdown table of one env's rows (mean [95% interval] over seeds)."""
    heads = ["method", "seeds", "final success", "length (opt)", "env steps to 95%",
             "success AUC", "reward AUC", "wall s"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        m = r.metrics
        opt = f" ({r.optimal_steps})" if r.optimal_steps else ""
        steps = steps_text(r, at_least=True)
        lines.append("| " + " | ".join([
            f"`{r.method}`", str(len(r.seeds)), m["final_success"].fmt(),
            m["mean_length"].fmt(1) + opt, steps, m["auc_success"].fmt(),
            m["auc_reward"].fmt(), m["wall_s"].fmt(1)]) + " |")
    return lines


def report_markdown(rows: Sequence[Row], title: str = "Comparison",
                    figures: dict[str, str] | None = None,
                    failures: Sequence[str] = (), level: int = 1) -> str:
    """The Markdown report: per env a sentence, a table, and the figure (if given)."""
    h = "#" * level
    out = [f"{h} {title}", ""]
    out += ["Mean over seeds with a 95% t-interval in brackets. " + "; ".join(
        f"*{t}*: {d}" for _, t, d in METRICS if t != "length / optimum") + ".", ""]
    ranks = rank_methods(rows)
    for env in dict.fromkeys(r.env for r in rows):
        env_rows = [r for r in rows if r.env == env]
        out += [f"{h}# `{env}`", ""]
        if env in ranks:
            out += [env_sentence(ranks[env], env_rows), ""]
        out += env_table(env_rows) + ["", horizons_sentence(env_rows[0]), ""]
        if figures and env in figures:
            out += [f"![{env}]({figures[env]})", ""]
    if failures:
        out += [f"{h}# Failed jobs", ""] + [f"- {f}" for f in failures] + [""]
    return "\n".join(out)


def failures(out: str | os.PathLike[str]) -> list[str]:
    """``key: first line of the error`` of every job that failed (``out/failed/``)."""
    folder = Path(out) / FAILED_DIR
    lines = []
    for p in sorted(folder.glob("*.txt")) if folder.is_dir() else []:
        first = p.read_text(encoding="utf-8").splitlines()
        lines.append(f"`{p.stem.replace('__', '/')}`: {first[0] if first else 'failed'}")
    return lines


def write_report(out: str | os.PathLike[str], jobs: Iterable[Job] | None = None,
                 plots: bool = True, title: str = "Comparison") -> Path:
    """Write ``summary.csv``, ``report.md`` and (with ``plots``) the figures of folder ``out``.

    Figures go to ``out/plots/<env-slug>/`` (see :mod:`rlaf_learn.experiments.plots`).
    Returns the path of ``report.md``.
    """
    out = Path(out)
    runs = load_runs(out, jobs)
    rows = summarise(runs)
    write_summary_csv(rows, out / "summary.csv")
    figures: dict[str, str] = {}
    if plots:
        for env, methods in by_env(runs).items():
            paths = plot_env(env, methods, out / "plots" / env_slug(env))
            figures[env] = str(paths["overview"].relative_to(out).with_suffix(".png"))
    return write_text(out / "report.md", report_markdown(rows, title, figures, failures(out)))
