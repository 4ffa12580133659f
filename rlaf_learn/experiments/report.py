"""Aggregation of a comparison folder: per-seed metrics, intervals, tests, summary.csv, report.md.

:mod:`rlaf_learn.experiments.compare` leaves one run folder per (env, method, seed);
this module reads them back (:func:`load_runs`), puts every run's curves on
a common grid of env steps (:func:`curves`), reduces each run to a handful
of numbers (:func:`run_metrics`), and summarises them over seeds with a 95%
t-interval (:func:`summarise`). Per env, the method with the largest area
under its reward-per-cumulative-steps curve is compared with every other
method by a two-sided Mann-Whitney U test on the per-seed areas, Holm-
corrected over the comparisons of that env (:func:`rank_methods`).

The test is implemented here (no scipy): the U statistic's exact null
distribution when there are no ties, the normal approximation with tie and
continuity corrections otherwise. It is distribution-free, which suits
per-seed areas that are bounded and often skewed (one seed that never
solves the task), and needs no equal-variance assumption.

>>> mann_whitney_u([1, 2, 3], [4, 5, 6])
(0.0, 0.1)
>>> [round(x, 3) for x in t_interval([1.0, 2.0, 3.0])]
[2.0, -0.484, 4.484]
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.experiments.compare import Job, env_slug, finished_jobs, job_dir

__all__ = [
    "Run", "Curves", "Interval", "Comparison", "METRICS", "load_run", "load_runs", "by_env",
    "t_quantile", "t_interval", "mann_whitney_u", "holm", "step_grid", "curves", "band",
    "run_metrics", "summarise", "rank_methods", "optimum", "write_summary_csv",
    "write_report", "report_markdown", "env_sentence",
]

#: Points of the common env-step grid every curve is put on.
GRID_POINTS = 100

#: Greedy success a run must reach to count as solved (for "env steps to 95% success").
SOLVED = 0.95


# --- reading runs ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One finished run: its job, its training episodes, its greedy evaluations, its summary."""

    job: Job
    env_steps: np.ndarray
    """Cumulative env steps when each training episode finished."""
    length: np.ndarray
    success: np.ndarray
    true_return: np.ndarray
    eval_steps: np.ndarray
    """Env steps of each greedy evaluation during training (may be empty)."""
    eval_success: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def budget(self) -> int:
        """The run's env-step budget (from its config, else the steps it took)."""
        return int(self.summary.get("budget") or self.job.steps or self.summary["env_steps"])


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """The numeric columns of a CSV file with a header line, by name (``{}`` if absent)."""
    if not path.is_file():
        return {}
    with open(path, encoding="utf-8") as f:
        names = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    if data.size == 0:
        return {n: np.zeros(0) for n in names}
    return {n: data[:, i] for i, n in enumerate(names)}


def load_run(path: str | os.PathLike[str], job: Job | None = None) -> Run:
    """Read the run folder ``path``: job.json, summary.json, metrics.csv, eval.csv."""
    path = Path(path)
    summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    if job is None:
        job = Job.from_json(json.loads((path / "job.json").read_text(encoding="utf-8")))
    cfg = path / "config.json"
    if cfg.is_file():
        steps = json.loads(cfg.read_text(encoding="utf-8")).get("steps")
        if steps:
            summary = {**summary, "budget": int(steps)}
    m = _read_csv(path / "metrics.csv")
    e = _read_csv(path / "eval.csv")
    empty = np.zeros(0)
    return Run(job, m.get("env_steps", empty), m.get("length", empty),
               m.get("success", empty), m.get("true_return", empty),
               e.get("env_steps", empty), e.get("success_rate", empty), summary)


def load_runs(out: str | os.PathLike[str], jobs: Iterable[Job] | None = None) -> list[Run]:
    """Every finished run of the comparison folder ``out`` (or only those of ``jobs``)."""
    chosen = finished_jobs(out) if jobs is None else list(jobs)
    return [load_run(job_dir(out, j), j) for j in chosen
            if (job_dir(out, j) / "summary.json").is_file()]


def by_env(runs: Iterable[Run]) -> dict[str, dict[str, list[Run]]]:
    """``{env: {method: [runs by seed]}}``, envs and methods in first-seen order."""
    out: dict[str, dict[str, list[Run]]] = {}
    for r in runs:
        out.setdefault(r.job.env, {}).setdefault(r.job.method, []).append(r)
    for methods in out.values():
        for rs in methods.values():
            rs.sort(key=lambda r: r.job.seed)
    return out


# --- statistics --------------------------------------------------------------------------------

_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t_quantile(df: int) -> float:
    """The 97.5% quantile of Student's t with ``df`` degrees of freedom (for 95% intervals).

    A table up to 30, then the first Cornish-Fisher correction of the normal quantile.

    >>> t_quantile(9)
    2.262
    """
    if df < 1:
        return math.nan
    if df <= len(_T975):
        return _T975[df - 1]
    z = 1.959964
    return z + (z**3 + z) / (4 * df)


@dataclass(frozen=True)
class Interval:
    """A mean over seeds with its 95% t-interval (``lo == hi == mean`` for one seed)."""

    mean: float
    lo: float
    hi: float
    n: int

    def fmt(self, digits: int = 2) -> str:
        """``mean [lo, hi]``, or ``-`` when undefined."""
        if not math.isfinite(self.mean):
            return "-"
        if self.n < 2 or self.lo == self.hi:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"


def t_interval(values: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: the mean of ``values`` and its 95% t-interval; NaNs are dropped."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if v.size == 1:
        return m, m, m
    half = t_quantile(v.size - 1) * float(v.std(ddof=1)) / math.sqrt(v.size)
    return m, m - half, m + half


#: Metrics that are rates in [0, 1]: their intervals are clipped to that range.
RATES = ("final_success", "auc_success")


def _interval(values: Sequence[float], rate: bool = False) -> Interval:
    v = np.asarray(values, dtype=float)
    m, lo, hi = t_interval(v)
    if rate and math.isfinite(m):
        lo, hi = max(0.0, lo), min(1.0, hi)
    return Interval(m, lo, hi, int(np.isfinite(v).sum()))


@cache
def _u_counts(n1: int, n2: int) -> tuple[int, ...]:
    """Number of orderings of n1 + n2 distinct values giving each U = 0..n1*n2."""
    if n1 == 0 or n2 == 0:
        return (1,)
    a, b = _u_counts(n1 - 1, n2), _u_counts(n1, n2 - 1)
    out = [0] * (n1 * n2 + 1)
    for u, c in enumerate(a):  # the largest value is in sample 1: it beats all n2
        out[u + n2] += c
    for u, c in enumerate(b):
        out[u] += c
    return tuple(out)


def mann_whitney_u(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Two-sided Mann-Whitney U test of ``a`` against ``b``: ``(U of a, p-value)``.

    Exact when there are no ties and ``len(a) * len(b) <= 400``; otherwise the
    normal approximation with tie and continuity corrections. Identical
    samples (all values tied) give ``p = 1``.

    >>> mann_whitney_u([3, 4, 5, 6, 7], [1, 2, 2.5, 0, -1])[1] < 0.01
    True
    """
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n1, n2 = x.size, y.size
    if n1 == 0 or n2 == 0:
        return math.nan, math.nan
    both = np.concatenate([x, y])
    order = np.argsort(both, kind="mergesort")
    ranks = np.empty(both.size)
    sorted_v = both[order]
    i = 0
    ties = []
    while i < both.size:  # mid-ranks of tied runs
        j = i
        while j + 1 < both.size and sorted_v[j + 1] == sorted_v[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2 + 1
        if j > i:
            ties.append(j - i + 1)
        i = j + 1
    u = float(ranks[:n1].sum() - n1 * (n1 + 1) / 2)
    mu = n1 * n2 / 2
    if not ties and n1 * n2 <= 400:
        counts = np.array(_u_counts(n1, n2), dtype=float)
        k = int(round(min(u, n1 * n2 - u)))
        p = 2 * counts[:k + 1].sum() / counts.sum()
        return u, float(min(1.0, p))
    n = n1 + n2
    tie_term = sum(t**3 - t for t in ties) / (n * (n - 1))
    var = n1 * n2 / 12 * ((n + 1) - tie_term)
    if var <= 0:
        return u, 1.0
    z = max(0.0, abs(u - mu) - 0.5) / math.sqrt(var)
    return u, float(min(1.0, math.erfc(z / math.sqrt(2))))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (same order as given).

    >>> holm([0.01, 0.04, 0.03])
    [0.03, 0.06, 0.06]
    """
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    out = [0.0] * m
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * pvalues[i]))
        out[i] = round(running, 12)
    return out


# --- curves ------------------------------------------------------------------------------------

def step_grid(budget: int, points: int = GRID_POINTS) -> np.ndarray:
    """Bin edges ``0 .. budget`` of the common env-step grid (``points`` bins)."""
    return np.linspace(0.0, float(budget), points + 1)


def _binned(x: np.ndarray, y: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of ``y`` per bin of ``x``; empty bins take the last value before them (the
    first value before any), so a run that stopped early keeps its final level."""
    out = np.full(edges.size - 1, np.nan)
    if x.size == 0:
        return out
    idx = np.clip(np.searchsorted(edges, x, side="left") - 1, 0, edges.size - 2)
    sums = np.bincount(idx, weights=y, minlength=out.size)
    counts = np.bincount(idx, minlength=out.size)
    has = counts > 0
    out[has] = sums[has] / counts[has]
    filled = np.flatnonzero(has)
    fill_from = np.maximum.accumulate(np.where(has, np.arange(out.size), -1))
    out = np.where(fill_from >= 0, out[np.maximum(fill_from, 0)], out[filled[0]])
    return out


def _step_values(x: np.ndarray, y: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The step function through ``(x, y)`` (0 before the first point) at ``at``."""
    if x.size == 0:
        return np.zeros(at.size)
    k = np.searchsorted(x, at, side="right") - 1
    return np.where(k >= 0, y[np.maximum(k, 0)], 0.0)


@dataclass(frozen=True)
class Curves:
    """The curves of one run on common grids (one value per grid point)."""

    steps: np.ndarray
    """Env-step grid (bin centres)."""
    reward_per_steps: np.ndarray
    """Mean true return of the training episodes that ended in each env-step bin."""
    success: np.ndarray
    """Greedy success at each grid point (the last evaluation before it); the training
    success rate per bin when the run has no evaluations."""
    greedy: bool
    """Whether :attr:`success` comes from greedy evaluations."""


def curves(run: Run, budget: int | None = None, points: int = GRID_POINTS) -> Curves:
    """Put ``run`` on the env-step grid ``0 .. budget`` (default: its own budget)."""
    edges = step_grid(budget or run.budget, points)
    centres = (edges[:-1] + edges[1:]) / 2
    rps = _binned(run.env_steps, run.true_return, edges)
    if run.eval_steps.size:
        succ, greedy = _step_values(run.eval_steps, run.eval_success, centres), True
    else:
        succ, greedy = _binned(run.env_steps, run.success, edges), False
    # A run that stopped before the budget (``dynamic`` stops once its evaluations are
    # stable) goes on with the policy it stopped with: bins after its last step take its
    # final greedy evaluation, not the exploring returns of its last episodes.
    end = run.summary.get("env_steps")
    if end is not None:
        after = edges[:-1] >= float(end)
        final_ret, final_succ = (run.summary.get("mean_true_return"),
                                 run.summary.get("success_rate"))
        if final_ret is not None:
            rps = np.where(after, float(final_ret), rps)
        if final_succ is not None:
            succ = np.where(after, float(final_succ), succ)
    return Curves(centres, rps, np.nan_to_num(succ), greedy)


def episode_curve(runs: Sequence[Run], column: str,
                  points: int = GRID_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(episode numbers, values (seeds, points))``: ``column`` ("true_return" or "length")
    of the training episodes, in bins of episode number up to the fewest episodes any seed had.
    """
    n = min((r.length.size for r in runs), default=0)
    if n == 0:
        return np.zeros(0), np.zeros((len(runs), 0))
    edges = np.linspace(0, n, min(points, n) + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    rows = [_binned(np.arange(n) + 0.5, getattr(r, column)[:n], edges) for r in runs]
    return centres, np.array(rows)


def band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-wise ``(mean, lo, hi)`` of ``values`` (seeds, points): the 95% t-band."""
    cols = [t_interval(values[:, j]) for j in range(values.shape[1])]
    if not cols:
        e = np.zeros(0)
        return e, e, e
    m, lo, hi = (np.array(c) for c in zip(*cols, strict=True))
    return m, lo, hi


# --- metrics -----------------------------------------------------------------------------------

#: Per-seed metrics of :func:`run_metrics`: key, column title, what it is.
METRICS = (
    ("final_success", "final success", "greedy success rate of the final evaluation"),
    ("mean_length", "mean length", "greedy episode length of the final evaluation"),
    ("length_ratio", "length / optimum", "mean length over the optimal steps (1 is optimal)"),
    ("steps_to_95", "env steps to 95%", "env steps of the first greedy evaluation with "
     "success >= 0.95 (censored at the budget when never reached)"),
    ("auc_success", "success AUC", "area under the greedy success curve over the budget, "
     "divided by the budget (0..1)"),
    ("auc_reward", "reward AUC", "area under reward per cumulative steps over the budget, "
     "divided by the budget: the mean true return of training"),
    ("wall_s", "wall s", "wall time of the run (training and evaluation)"),
)


def run_metrics(run: Run, budget: int | None = None) -> dict[str, float]:
    """The per-seed numbers of ``run`` (keys of :data:`METRICS`, plus ``reached_95``)."""
    s = run.summary
    budget = budget or run.budget
    c = curves(run, budget)
    opt = s.get("optimal_steps")
    length = float(s.get("mean_length", math.nan))
    hit = np.flatnonzero(run.eval_success >= SOLVED) if run.eval_steps.size else np.zeros(0)
    reached = bool(hit.size)
    return {
        "final_success": float(s.get("success_rate", math.nan)),
        "mean_length": length,
        "length_ratio": length / opt if opt else math.nan,
        "steps_to_95": float(run.eval_steps[hit[0]]) if reached else float(budget),
        "reached_95": float(reached),
        "auc_success": float(c.success.mean()),
        "auc_reward": float(np.nanmean(c.reward_per_steps)) if c.reward_per_steps.size
        and np.isfinite(c.reward_per_steps).any() else math.nan,
        "wall_s": float(s.get("wall_s", math.nan)),
    }


@cache
def optimum(env_id: str) -> tuple[int, float] | None:
    """``(optimal steps, true return of a shortest plan)`` of a discrete env, else ``None``.

    The steps are :func:`rlaf_learn.tasks.solve.solve`'s; the return sums the
    ``known`` reward along one shortest plan (a reference, not a maximum).
    """
    from rlaf_learn.envs.registry import ENVS
    from rlaf_learn.tasks.product import TabularProduct
    from rlaf_learn.tasks.solve import optimal_plan

    if env_id not in ENVS or not ENVS[env_id].discrete:
        return None
    product = TabularProduct.from_env(env_id)
    plan = optimal_plan(product)
    if not plan:
        return None
    p = int(product.flat_index(*product.initial))
    ret = 0.0
    for a in plan:
        ret += float(product.flat_reward[p, a])
        p = int(product.flat_next[p, a])
    return len(plan), ret


@dataclass(frozen=True)
class Row:
    """One line of ``summary.csv``: a method on an env, every metric over its seeds."""

    env: str
    method: str
    seeds: tuple[int, ...]
    budget: int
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
        for method, rs in methods.items():
            per = [run_metrics(r, budget) for r in rs]
            keys = [k for k, _, _ in METRICS]
            rows.append(Row(
                env, method, tuple(r.job.seed for r in rs), budget, opt[0] if opt else None,
                {k: _interval([p[k] for p in per], k in RATES) for k in keys},
                int(sum(p["reached_95"] for p in per)),
                {k: tuple(p[k] for p in per) for k in keys}))
    return rows


@dataclass(frozen=True)
class Comparison:
    """The best method of an env by reward AUC, tested against each other method."""

    env: str
    best: str
    others: tuple[tuple[str, float, float], ...]
    """``(method, raw p, Holm-adjusted p)`` for every other method, best first."""
    alpha: float = 0.05

    @property
    def significant(self) -> tuple[str, ...]:
        """The methods the best one beats at level ``alpha`` (after Holm)."""
        return tuple(m for m, _, p in self.others if p < self.alpha)


def rank_methods(rows: Sequence[Row], metric: str = "auc_reward",
                 alpha: float = 0.05) -> dict[str, Comparison]:
    """Per env: the method with the highest mean ``metric``, tested against every other.

    Two-sided Mann-Whitney U on the per-seed values, Holm-corrected within the env.
    """
    out: dict[str, Comparison] = {}
    envs: dict[str, list[Row]] = {}
    for r in rows:
        envs.setdefault(r.env, []).append(r)
    for env, rs in envs.items():
        scored = [r for r in rs if math.isfinite(r.metrics[metric].mean)]
        if not scored:
            continue
        best = max(scored, key=lambda r: r.metrics[metric].mean)
        others = [r for r in scored if r is not best]
        raw = [mann_whitney_u(best.per_seed[metric], r.per_seed[metric])[1] for r in others]
        adj = holm(raw)
        trio = sorted(zip([r.method for r in others], raw, adj, strict=True),
                      key=lambda t: -next(r.metrics[metric].mean for r in others
                                          if r.method == t[0]))
        out[env] = Comparison(env, best.method, tuple(trio), alpha)
    return out


def _p(p: float) -> str:
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def env_sentence(cmp: Comparison, rows: Sequence[Row], metric: str = "auc_reward") -> str:
    """One sentence: which method is best on an env and whether the lead is significant."""
    row = {r.method: r for r in rows if r.env == cmp.env}
    best = row[cmp.best]
    head = (f"On `{cmp.env}`, `{cmp.best}` has the largest reward per cumulative steps "
            f"(AUC {best.metrics[metric].fmt()}, {len(best.seeds)} seeds)")
    if not cmp.others:
        return head + "; it is the only method."
    not_sig = [(m, p) for m, _, p in cmp.others if p >= cmp.alpha]
    test = "two-sided Mann-Whitney U on per-seed AUC, Holm-corrected"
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


# --- files -------------------------------------------------------------------------------------

def write_summary_csv(rows: Sequence[Row], path: str | os.PathLike[str]) -> Path:
    """``summary.csv``: per env and method, each metric's mean and 95% interval over seeds."""
    path = Path(path)
    cols = ["env", "method", "seeds", "budget", "optimal_steps", "reached_95"]
    for k, _, _ in METRICS:
        cols += [k, f"{k}_lo", f"{k}_hi"]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            line: list[Any] = [r.env, r.method, len(r.seeds), r.budget,
                               r.optimal_steps if r.optimal_steps is not None else "",
                               r.reached_95]
            for k, _, _ in METRICS:
                iv = r.metrics[k]
                line += [_num(iv.mean), _num(iv.lo), _num(iv.hi)]
            w.writerow(line)
    return path


def _num(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.6g}"


def env_table(rows: Sequence[Row]) -> list[str]:
    """The Markdown table of one env's rows (mean [95% interval] over seeds)."""
    heads = ["method", "seeds", "final success", "length (opt)", "env steps to 95%",
             "success AUC", "reward AUC", "wall s"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        m = r.metrics
        opt = f" ({r.optimal_steps})" if r.optimal_steps else ""
        reach = m["steps_to_95"]
        steps = (f"{reach.mean:,.0f} [{reach.lo:,.0f}, {reach.hi:,.0f}]" if reach.n > 1
                 else f"{reach.mean:,.0f}")
        if r.reached_95 < len(r.seeds):
            steps = f">= {steps} ({r.reached_95}/{len(r.seeds)} reached)"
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
        out += env_table(env_rows) + [""]
        if figures and env in figures:
            out += [f"![{env}]({figures[env]})", ""]
    if failures:
        out += [f"{h}# Failed jobs", ""] + [f"- {f}" for f in failures] + [""]
    return "\n".join(out)


def failures(out: str | os.PathLike[str]) -> list[str]:
    """``key: first line of the error`` of every job that failed (``out/failed/``)."""
    folder = Path(out) / "failed"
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
        from rlaf_learn.experiments.plots import plot_env

        for env, methods in by_env(runs).items():
            paths = plot_env(env, methods, out / "plots" / env_slug(env))
            figures[env] = str(paths["overview"].relative_to(out).with_suffix(".png"))
    text = report_markdown(rows, title, figures, failures(out))
    path = out / "report.md"
    path.write_text(text, encoding="utf-8")
    return path
