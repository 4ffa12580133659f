"""The scoring validation study: do the DFA scores measure how good a trajectory is?

``rlaf validate-scoring`` (issue 13, the paper's validation of section 3.1).
On one discrete env, with a trained teacher (trained here, or ``--teacher-run``):

1. distil ``Q_dfa`` from the teacher (:mod:`rlaf_learn.experiments.teacher`);
2. roll out ``n_trajectories`` trajectories of varied quality from the start
   state: the teacher's policy epsilon-greedy, epsilon evenly spaced over
   [0, 1] (trajectory ``i`` of ``N`` uses ``i / (N - 1)``: from the teacher
   itself to a random walk), each ``length`` steps (default: the optimal
   number of steps of the task), acceptance absorbing (DESIGN 5.1);
3. score each with the transition-value score ``sum_t Q_dfa(q_t, sigma_t)``
   and, for comparison, the subtask score ``w_s N_s - w_d d``;
4. compare the scores with the ground truth of the trajectory: its true
   return (the ``known`` reward up to acceptance, as an episode counts it)
   by Pearson's r, and the subgoals it completed (the progress level of its
   last DFA state) by Spearman's rho;
5. from each trajectory's end point (env state and DFA state) run
   ``future_rollouts`` greedy rollouts of the teacher (random tie-breaking)
   for ``future_steps`` steps (default: half the optimal number of steps, so
   that an end point succeeds in time only when it has made about half of
   the task's progress or more): Pearson's r of the score with the future success rate
   (an accepting end point counts as a success) and with the future return
   (the ``known`` return of the continuation; also reported: the episode
   return, trajectory and continuation together); end points whose score is
   above the median against the others (at or below it), by their future
   success rates: the two means and a two-sided Mann-Whitney U test
   (:func:`rlaf_learn.experiments.stats.mann_whitney_u`).

:func:`validate_scoring` writes ``report.md``, ``results.json``, the data
(``trajectories.csv``), the distilled table (``transition_values.json``) and
the scatter plots (PNG and SVG) into the output folder.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rlaf_learn.agents.q_learning import greedy_actions
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.run_files import make_folder, write_csv, write_json, write_text
from rlaf_learn.experiments.stats import mann_whitney_u
from rlaf_learn.experiments.teacher import (
    DistilSettings,
    Teacher,
    distil_teacher,
    load_teacher,
    train_teacher,
)
from rlaf_learn.experiments.train import Progress
from rlaf_learn.feedback.scoring import score_tables, subtask_scores, transition_value_scores
from rlaf_learn.feedback.trajectories import Segments, concat, rollout_segments
from rlaf_learn.feedback.transition_values import letter_values
from rlaf_learn.settings import require_fields
from rlaf_learn.tasks.product import TabularProduct
from rlaf_learn.tasks.solve import optimal_steps
from rlaf_spec.errors import RlafError

__all__ = ["PAPER", "ValidationSettings", "fisher_interval", "pearson", "ranks", "spearman",
           "validate_scoring"]

#: The paper's numbers for the transition-value score (DungeonQuest).
PAPER = {"pearson_true_return": 0.87, "spearman_subgoals": 0.92,
         "pearson_future_success": 0.84, "pearson_future_return": 0.85,
         "future_success_above_median": 0.94, "future_success_below_median": 0.73}


@dataclass(frozen=True)
class ValidationSettings:
    """Settings of the validation study."""

    n_trajectories: int = 200
    """Trajectories of varied quality (epsilon evenly spaced over [0, 1])."""
    length: int | None = None
    """Steps per trajectory; None: the optimal number of steps of the task."""
    future_rollouts: int = 50
    """Greedy teacher rollouts from each trajectory's end point."""
    future_steps: int | None = None
    """Steps of each future rollout; None: half the optimal number of steps of the task
    (the numbers depend on it: docs/results.md)."""
    teacher_method: str = "static"
    """Method the teacher is trained with (when no --teacher-run is given); its Q must rise
    towards acceptance (an RLAF reward does; crm's and known's subgoal bonuses do not)."""
    teacher_steps: int = 300_000
    """Env-step budget of the teacher's training run."""
    distil: DistilSettings = field(default_factory=DistilSettings)
    """How the teacher's experience is drawn."""
    seed: int = 0
    """Seeds the teacher, the experience, the trajectories and the rollouts."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "n_trajectories": (4 <= self.n_trajectories <= 10**6, "must be in [4, 10**6]"),
            "length": (self.length is None or 1 <= self.length <= 100_000,
                       "must be in [1, 100000]"),
            "future_rollouts": (1 <= self.future_rollouts <= 10_000, "must be in [1, 10000]"),
            "future_steps": (self.future_steps is None or 1 <= self.future_steps <= 100_000,
                             "must be in [1, 100000]"),
            "teacher_steps": (1 <= self.teacher_steps <= 10**10, "must be in [1, 10**10]"),
            "seed": (0 <= self.seed <= 2**63 - 1, "must be in [0, 2**63 - 1]"),
        })


# ---- statistics (no scipy)

def ranks(x: Sequence[float] | np.ndarray) -> np.ndarray:
    """Ranks 1..n, tied values sharing their mean rank.

    >>> ranks([10, 20, 10, 30]).tolist()
    [1.5, 3.0, 1.5, 4.0]
    """
    v = np.asarray(x, dtype=float)
    order = np.argsort(v, kind="mergesort")
    out = np.empty(v.size)
    sv = v[order]
    i = 0
    while i < v.size:
        j = i
        while j + 1 < v.size and sv[j + 1] == sv[i]:
            j += 1
        out[order[i:j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return out


def pearson(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> float:
    """Pearson's correlation coefficient; NaN when either sample is constant.

    >>> round(pearson([1, 2, 3, 4], [2, 4, 5, 9]), 4)
    0.9648
    """
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    a, b = a - a.mean(), b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else math.nan


def spearman(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> float:
    """Spearman's rho: Pearson's r of the (mid-)ranks.

    >>> spearman([1, 2, 3, 4], [1, 3, 2, 4])
    0.8
    """
    return pearson(ranks(x), ranks(y))


def fisher_interval(r: float, n: int) -> tuple[float, float]:
    """Approximate 95% interval of a correlation ``r`` of ``n`` pairs (Fisher's z)."""
    if not math.isfinite(r) or n < 4 or abs(r) >= 1:
        return (r, r)
    z, half = math.atanh(r), 1.959964 / math.sqrt(n - 3)
    return (math.tanh(z - half), math.tanh(z + half))


# ---- the study

def _trajectories(product: TabularProduct, q: np.ndarray, n: int, length: int,
                  rng: np.random.Generator) -> tuple[Segments, np.ndarray]:
    policy = q.reshape(product.n_env_states, product.n_dfa_states, product.n_actions)
    eps = np.linspace(0.0, 1.0, n)
    parts = [rollout_segments(product, 1, length, rng, policy=policy, coverage=False,
                              epsilon=float(e)) for e in eps]
    return concat(*parts), eps


def _episode_return(product: TabularProduct, seg: Segments) -> np.ndarray:
    """The ``known`` return of each segment up to its first acceptance (episode semantics)."""
    q, lab = seg.dfa_states[:, :-1], seg.label_ids[:, 1:]
    return np.where(product.done[q], 0.0, product.reward[q, lab]).sum(axis=1)


def _futures(product: TabularProduct, q: np.ndarray, s0: np.ndarray, q0: np.ndarray,
             k: int, steps: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``k`` greedy rollouts from each end point: (success rate, mean return) per end point."""
    p = np.repeat(product.flat_index(s0, q0), k).astype(np.int64)
    ret = np.zeros(p.size)
    running = ~product.flat_done[p]
    success = product.flat_accepting[p].copy()
    for _ in range(steps):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            break
        a = greedy_actions(q[p[idx]], rng.random((idx.size, q.shape[1])))
        ret[idx] += product.flat_reward[p[idx], a]
        p2 = product.flat_next[p[idx], a]
        p[idx] = p2
        success[idx] |= product.flat_accepting[p2]
        running[idx] = ~product.flat_done[p2]
    return success.reshape(-1, k).mean(axis=1), ret.reshape(-1, k).mean(axis=1)


def _measures(score: np.ndarray, data: dict[str, np.ndarray]) -> dict[str, Any]:
    n = score.size
    out: dict[str, Any] = {}
    for key, target, fn in (("pearson_true_return", "true_return", pearson),
                            ("spearman_subgoals", "subgoals", spearman),
                            ("pearson_future_success", "future_success", pearson),
                            ("pearson_future_return", "future_return", pearson),
                            ("pearson_episode_return", "episode_return", pearson)):
        r = fn(score, data[target])
        out[key] = r
        out[key + "_ci"] = list(fisher_interval(r, n))
    med = float(np.median(score))
    above = score > med
    fs = data["future_success"]
    u, pval = mann_whitney_u(fs[above].tolist(), fs[~above].tolist())
    out.update(median_score=med, n_above=int(above.sum()), n_below=int((~above).sum()),
               future_success_above_median=float(fs[above].mean()) if above.any() else math.nan,
               future_success_below_median=(float(fs[~above].mean()) if (~above).any()
                                            else math.nan),
               mann_whitney_u=u, mann_whitney_p=pval)
    return out


def _clean(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def validate_scoring(env: str, out_dir: str | os.PathLike[str],
                     settings: ValidationSettings | None = None,
                     teacher_run: str | os.PathLike[str] | None = None,
                     progress: Callable[[Progress], None] | None = None,
                     stage: Callable[[str], None] | None = None,
                     command: str | None = None) -> dict[str, Any]:
    """Run the study of the module doc on ``env`` into ``out_dir``; returns results.json.

    Without ``teacher_run`` a teacher is trained into ``out_dir/teacher``
    (``progress`` sees its training); ``stage(name)`` is told each step of the
    study as it starts. ``command`` is written into the report.
    """
    s = settings or ValidationSettings()
    out = make_folder(out_dir, "output folder")
    say = stage or (lambda name: None)
    if teacher_run is None:
        say("teacher")
        teacher: Teacher = train_teacher(
            TrainConfig(env=env, method=s.teacher_method, seed=s.seed, steps=s.teacher_steps),
            out / "teacher", progress)
    else:
        teacher = load_teacher(teacher_run)
        if teacher.config.env != env:
            raise RlafError(f"--teacher-run {teacher_run} was trained on {teacher.config.env}, "
                            f"not on --env {env}; give a teacher of that env")
    product = teacher.product
    opt = optimal_steps(product)
    length = s.length or opt or 30
    future_steps = s.future_steps or max(1, (opt or 30) // 2)
    say("distil")
    tv = distil_teacher(teacher, s.distil, s.seed)
    tv.save(out / "transition_values.json")
    say("trajectories")
    rng = np.random.default_rng([s.seed, 4])
    seg, eps = _trajectories(product, teacher.q, s.n_trajectories, length, rng)
    say("futures")
    s_end, q_end = seg.states[:, -1], seg.dfa_states[:, -1]
    f_success, f_return = _futures(product, teacher.q, s_end, q_end, s.future_rollouts,
                                   future_steps, rng)
    true_ret = _episode_return(product, seg)
    data = {
        "epsilon": eps,
        "transition_value_score": transition_value_scores(letter_values(tv, product), seg,
                                                          product),
        "subtask_score": subtask_scores(product, seg),
        "true_return": true_ret,
        "subgoals": score_tables(product).level[q_end],
        "accepted": product.accepting[q_end].astype(float),
        "future_success": f_success,
        "future_return": f_return,
        "episode_return": true_ret + f_return,
    }
    say("report")
    results: dict[str, Any] = {
        "env": env, "teacher": {"run": str(teacher.run_dir), "method": teacher.config.method,
                                "seed": teacher.config.seed},
        "settings": {"n_trajectories": s.n_trajectories, "length": length,
                     "future_rollouts": s.future_rollouts, "future_steps": future_steps,
                     "seed": s.seed, "experience_rollouts": s.distil.experience_rollouts},
        "optimal_steps": opt,
        "accepted_fraction": float(data["accepted"].mean()),
        "scores": {name: _measures(data[name], data)
                   for name in ("transition_value_score", "subtask_score")},
        "paper": PAPER,
    }
    cols = list(data)
    write_csv(out / "trajectories.csv", cols,
              ([f"{data[c][i]:.6g}" for c in cols] for i in range(s.n_trajectories)))
    _plot(data, out)
    results = _clean(results)
    write_json(out / "results.json", results)
    write_text(out / "report.md", report(results, command))
    return results


_ROWS = (("pearson_true_return", "Pearson r, score vs true return"),
         ("spearman_subgoals", "Spearman rho, score vs subgoals completed"),
         ("pearson_future_success", "Pearson r, score vs future success rate"),
         ("pearson_future_return", "Pearson r, score vs future return (continuation)"),
         ("pearson_episode_return", "Pearson r, score vs episode return (both)"),
         ("future_success_above_median", "future success, score above the median"),
         ("future_success_below_median", "future success, score at or below the median"),
         ("mann_whitney_p", "Mann-Whitney U p-value (above vs below)"))


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.2g}" if abs(x) < 1e-2 and x != 0 else f"{x:.2f}"
    return str(x)


def report(results: dict[str, Any], command: str | None = None) -> str:
    """``report.md`` of :func:`validate_scoring`'s results."""
    tv, st = results["scores"]["transition_value_score"], results["scores"]["subtask_score"]
    paper = results["paper"]
    cfg = results["settings"]
    lines = [f"# Scoring validation on {results['env']}", ""]
    if command:
        lines += ["```", command, "```", ""]
    lines += [
        f"Teacher: `{results['teacher']['method']}` (seed {results['teacher']['seed']}, run "
        f"`{results['teacher']['run']}`). {cfg['n_trajectories']} trajectories of "
        f"{cfg['length']} steps from the start state, the teacher epsilon-greedy with epsilon "
        f"evenly spaced over [0, 1] ({results['accepted_fraction']:.0%} reach acceptance); "
        f"from each end point {cfg['future_rollouts']} greedy teacher rollouts of "
        f"{cfg['future_steps']} steps. Intervals: 95%, Fisher's z.", "",
        "| measure | transition-value score | subtask score | paper (transition value) |",
        "|---|---|---|---|",
    ]
    def cell(m: dict[str, Any], key: str) -> str:
        ci = m.get(key + "_ci")
        if ci and m.get(key) is not None and ci[0] is not None:
            return f"{_fmt(m[key])} [{_fmt(ci[0])}, {_fmt(ci[1])}]"
        return _fmt(m.get(key))

    for key, label in _ROWS:
        lines.append(f"| {label} | {cell(tv, key)} | {cell(st, key)} | {_fmt(paper.get(key))} |")
    lines += ["", "![scatter plots](scatter.png)", "",
              "Files: `results.json` (these numbers), `trajectories.csv` (one row per "
              "trajectory), `transition_values.json` (the distilled table), `scatter.png` / "
              "`scatter.svg`.", ""]
    return "\n".join(lines)


def _plot(data: dict[str, np.ndarray], out: Path) -> None:
    from matplotlib.figure import Figure  # not at import: it costs every import its time

    targets = (("true_return", "true return"), ("subgoals", "subgoals completed"),
               ("future_success", "future success rate"), ("future_return", "future return"))
    fig = Figure(figsize=(16, 7.5))
    axes = fig.subplots(2, 4)
    for row, (name, label) in enumerate((("transition_value_score", "transition-value score"),
                                         ("subtask_score", "subtask score"))):
        for col, (key, ylabel) in enumerate(targets):
            ax = axes[row, col]
            ax.scatter(data[name], data[key], c=data["epsilon"], cmap="viridis", s=12,
                       alpha=0.8)
            r = (spearman if key == "subgoals" else pearson)(data[name], data[key])
            sym = "rho" if key == "subgoals" else "r"
            ax.set(xlabel=label, ylabel=ylabel, title=f"{sym} = {r:.2f}")
            ax.grid(alpha=0.3)
    fig.suptitle("scores against ground truth (colour: the trajectory's epsilon, 0 = teacher)")
    fig.tight_layout()
    for fmt in ("png", "svg"):
        fig.savefig(out / f"scatter.{fmt}", dpi=100)

