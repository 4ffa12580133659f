"""The runs of a comparison folder, read back: their curves on common grids, their metrics.

:func:`load_runs` reads the run folders that :mod:`~rlaf_learn.experiments.compare`
installed; :func:`curves` puts each run's curves on a common grid of env
steps, :func:`episode_curve` on one of episode numbers, and
:func:`run_metrics` reduces a run to the per-seed numbers of :data:`METRICS`.
The report (:mod:`~rlaf_learn.experiments.report`) and the plots
(:mod:`~rlaf_learn.experiments.plots`) both read these, so a plot and the
numbers of ``report.md`` agree.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.envs.registry import ENVS
from rlaf_learn.experiments.config import SOLVED, SOLVED_LENGTH, solved
from rlaf_learn.experiments.grid import JOB_FILE, SUMMARY_FILE, Job, finished_folders, job_dir
from rlaf_learn.tasks.product import TabularProduct
from rlaf_learn.tasks.solve import optimal_plan

__all__ = ["GRID_POINTS", "METRICS", "RATES", "SOLVED", "SOLVED_LENGTH", "Curves", "Run",
           "binned", "by_env", "curves", "episode_curve", "horizon", "load_run", "load_runs",
           "reward_horizon",
           "optimum", "run_metrics", "solved", "step_grid"]

#: Points of the common env-step grid every curve is put on.
GRID_POINTS = 100

@dataclass(frozen=True)
class Run:
    """One finished run: who it is, its training episodes, its greedy evaluations, its summary."""

    env: str
    method: str
    seed: int
    env_steps: np.ndarray
    """Cumulative env steps when each training episode finished."""
    length: np.ndarray
    success: np.ndarray
    true_return: np.ndarray
    eval_steps: np.ndarray
    """Env steps of each greedy evaluation during training (may be empty)."""
    eval_success: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)
    eval_length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Mean greedy episode length of each evaluation (empty in folders of older versions)."""

    def solved_evals(self) -> np.ndarray:
        """Per greedy evaluation, whether it meets the criterion (:func:`solved`)."""
        return solved(self.eval_success, self.eval_length, self.summary.get("optimal_steps"))

    def solved_at(self) -> float | None:
        """Env steps of the first evaluation meeting the criterion (:func:`solved`), or None."""
        hit = np.flatnonzero(self.solved_evals())
        return float(self.eval_steps[hit[0]]) if hit.size else None

    @property
    def budget(self) -> int:
        """The run's env-step budget (from its config, else the steps it took)."""
        return int(self.summary.get("budget") or self.summary["env_steps"])


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """The numeric columns of a CSV file with a header line, by name (``{}`` if absent)."""
    if not path.is_file():
        return {}
    with open(path, encoding="utf-8") as f:
        names = f.readline().strip().split(",")
        rows = [line for line in f if line.strip()]
    if not rows:  # a run that ended before its first episode or evaluation
        return {n: np.zeros(0) for n in names}
    data = np.loadtxt(rows, delimiter=",", ndmin=2)
    return {n: data[:, i] for i, n in enumerate(names)}


def _read(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def load_run(path: str | os.PathLike[str]) -> Run:
    """Read the run folder ``path``: job.json (or config.json), summary.json, the CSV files."""
    path = Path(path)
    summary = json.loads((path / SUMMARY_FILE).read_text(encoding="utf-8"))
    job = _read(path / JOB_FILE)
    # job.json holds the config; folders of older versions held env, method, seed at its top
    stored = job.get("config")
    config: dict[str, Any] = stored if isinstance(stored, dict) else \
        _read(path / "config.json") or job
    who = {k: config.get(k, summary.get(k)) for k in ("env", "method", "seed")}
    steps = config.get("steps") or job.get("steps")
    if steps:
        summary = {**summary, "budget": int(steps)}
    m = _read_csv(path / "metrics.csv")
    e = _read_csv(path / "eval.csv")
    empty = np.zeros(0)
    return Run(str(who["env"]), str(who["method"]), int(who["seed"] or 0),
               m.get("env_steps", empty), m.get("length", empty), m.get("success", empty),
               m.get("true_return", empty), e.get("env_steps", empty),
               e.get("success_rate", empty), summary, e.get("mean_length", empty))


def load_runs(out: str | os.PathLike[str], jobs: Iterable[Job] | None = None) -> list[Run]:
    """Every finished run of the comparison folder ``out`` (or only those of ``jobs``)."""
    folders = finished_folders(out) if jobs is None else [job_dir(out, j) for j in jobs]
    return [load_run(p) for p in folders if (p / SUMMARY_FILE).is_file()]


def by_env(runs: Iterable[Run]) -> dict[str, dict[str, list[Run]]]:
    """``{env: {method: [runs by seed]}}``, envs and methods in first-seen order."""
    out: dict[str, dict[str, list[Run]]] = {}
    for r in runs:
        out.setdefault(r.env, {}).setdefault(r.method, []).append(r)
    for methods in out.values():
        for rs in methods.values():
            rs.sort(key=lambda r: r.seed)
    return out


def step_grid(budget: int, points: int = GRID_POINTS) -> np.ndarray:
    """Bin edges ``0 .. budget`` of the common env-step grid (``points`` bins)."""
    return np.linspace(0.0, float(budget), points + 1)


def binned(x: np.ndarray, y: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of ``y`` per bin of ``x``; empty bins take the last value before them (the
    first value before any), so a run that stopped early keeps its final level.

    >>> binned(np.array([12.0, 14, 31]), np.array([1.0, 3, 10]), np.array([0.0, 10, 20, 30, 40]))
    array([ 2.,  2.,  2., 10.])
    """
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
    # Only the episodes that ended within the grid: over a horizon shorter than the run,
    # later ones must not lend their returns to it (a run with none there has no curve).
    inside = run.env_steps <= edges[-1]
    rps = binned(run.env_steps[inside], run.true_return[inside], edges)
    if run.eval_steps.size:
        succ, greedy = _step_values(run.eval_steps, run.eval_success, centres), True
    else:
        succ, greedy = binned(run.env_steps, run.success, edges), False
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
    rows = [binned(np.arange(n) + 0.5, getattr(r, column)[:n], edges) for r in runs]
    return centres, np.array(rows)


#: Per-seed metrics of :func:`run_metrics`: key, column title, what it is.
METRICS = (
    ("final_success", "final success", "greedy success rate of the final evaluation"),
    ("mean_length", "mean length", "greedy episode length of the final evaluation"),
    ("length_ratio", "length / optimum", "mean length over the optimal steps (1 is optimal)"),
    ("steps_to_95", "env steps to 95%", "env steps (reward data included) of the first "
     "greedy evaluation with success >= 0.95 at <= 1.1x the optimal length (censored at "
     "the budget when never reached)"),
    ("auc_success", "success AUC", "area under the greedy success curve up to the env's "
     "horizon (where the fastest method reaches the criterion on every seed), divided by it "
     "(0..1)"),
    ("auc_reward", "reward AUC", "area under reward per cumulative steps up to the env's "
     "reward horizon (where the fastest method's curve has converged), divided by it: the "
     "mean true return of training up to there ('-' for a run with no training episode "
     "within it)"),
    ("wall_s", "wall s", "wall time of the run (training and evaluation)"),
)

#: Metrics that are rates in [0, 1]: their intervals are clipped to that range.
RATES = ("final_success", "auc_success")


def horizon(runs: Iterable[Run], budget: int) -> int:
    """The env steps by which the fastest method has converged on every seed (DESIGN 5.2).

    Per method, the latest of its seeds' :meth:`Run.solved_at`; the smallest of
    those over the methods whose every seed got there; ``budget`` if none did.
    The areas under the curves are taken up to it, so that they compare the way
    there, not the long tail every method spends at its final policy.
    """
    latest: dict[str, float] = {}
    for r in runs:
        at = r.solved_at()
        if latest.get(r.method, 0.0) != math.inf:
            latest[r.method] = max(latest.get(r.method, 0.0),
                                   math.inf if at is None else at)
    best = min(latest.values(), default=math.inf)
    return budget if not math.isfinite(best) else max(1, min(budget, math.ceil(best)))


def reward_horizon(runs: Iterable[Run], budget: int, tolerance: float = 0.05) -> int:
    """The env steps by which the fastest method's reward per cumulative steps has
    converged (DESIGN 5.2): per method, the mean of its seeds' curves on the budget's grid
    is converged from the first bin after which it stays within ``tolerance`` of its range
    of its last value; the earliest such point over the methods (the budget if none).

    Training returns keep exploring long after a greedy policy is optimal (epsilon
    decays over 300,000 agent steps), so this horizon is later than :func:`horizon`.
    """
    edges = step_grid(budget)
    by: dict[str, list[np.ndarray]] = {}
    for r in runs:
        by.setdefault(r.method, []).append(curves(r, budget).reward_per_steps)
    best = budget
    for cs in by.values():
        stack = np.array(cs)
        if not np.isfinite(stack).any(axis=0).all():
            continue  # some bin without any seed's episodes: no curve to judge
        mean = np.nanmean(stack, axis=0)
        final, lo, hi = mean[-1], mean.min(), mean.max()
        bad = np.flatnonzero(np.abs(mean - final) > tolerance * (hi - lo))
        i = int(bad[-1]) + 1 if bad.size else 0
        if i < mean.size:
            best = min(best, math.ceil(edges[i + 1]))
    return int(best)


def run_metrics(run: Run, budget: int | None = None, span: int | None = None,
                reward_span: int | None = None) -> dict[str, float]:
    """The per-seed numbers of ``run`` (keys of :data:`METRICS`, plus ``reached_95``): the
    success area over ``0 .. span``, the reward area over ``0 .. reward_span`` (both
    default to the budget), steps to the criterion censored at ``budget``."""
    s = run.summary
    budget = budget or run.budget
    c = curves(run, span or budget)
    cr = curves(run, reward_span or budget)
    opt = s.get("optimal_steps")
    length = float(s.get("mean_length", math.nan))
    at = run.solved_at()
    return {
        "final_success": float(s.get("success_rate", math.nan)),
        "mean_length": length,
        "length_ratio": length / opt if opt else math.nan,
        "steps_to_95": at if at is not None else float(budget),
        "reached_95": float(at is not None),
        "auc_success": float(c.success.mean()),
        "auc_reward": float(np.nanmean(cr.reward_per_steps)) if cr.reward_per_steps.size
        and np.isfinite(cr.reward_per_steps).any() else math.nan,
        "wall_s": float(s.get("wall_s", math.nan)),
    }


@cache
def optimum(env_id: str) -> tuple[int, float] | None:
    """``(optimal steps, true return of a shortest plan)`` of a discrete env, else ``None``.

    The steps are :func:`rlaf_learn.tasks.solve.solve`'s; the return sums the
    ``known`` reward along one shortest plan (a reference, not a maximum).
    """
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
