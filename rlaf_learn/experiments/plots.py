"""The four plots of a comparison, per env: mean over seeds, a 95% band, one line per method.

Drawn from the runs and on the grids of :mod:`rlaf_learn.experiments.curves`,
the same the report computes its areas on, so a plot and the numbers in
``report.md`` agree:

1. ``reward_per_episode``: true return (the ``known`` reward) of each training
   episode, against the episode number;
2. ``steps_per_episode``: length of each training episode;
3. ``reward_per_steps``: true return of the training episodes against the
   cumulative env steps spent (reward data included): the headline plot;
4. ``success``: greedy success rate of the evaluations during training
   against env steps.

Each is saved as PNG and SVG; ``overview`` puts the four side by side. The
optimum of :func:`rlaf_learn.tasks.solve.solve` is a dashed reference line where
the env has one: the optimal steps, and the true return of a shortest plan.
Figures are drawn with :class:`matplotlib.figure.Figure`, without pyplot (no
GUI backend, no global state).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlaf_learn.experiments.curves import Run, curves, episode_curve, optimum
from rlaf_learn.experiments.learning_curve import legend_or_note
from rlaf_learn.experiments.stats import band
from rlaf_learn.methods import METHODS

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["PLOTS", "method_colour", "plot_env"]

#: The plots of :func:`plot_env`: file stem, title, x label, y label.
PLOTS = (
    ("reward_per_episode", "reward per episode", "training episode", "true return"),
    ("steps_per_episode", "steps per episode", "training episode", "episode length (steps)"),
    ("reward_per_steps", "reward per cumulative steps", "env steps", "true return of episode"),
    ("success", "greedy success", "env steps", "greedy success rate"),
)

#: matplotlib's default colour cycle, one colour per registered method in turn.
_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
            "#7f7f7f", "#bcbd22", "#17becf")


def method_colour(method: str) -> str:
    """A fixed colour per method, the same in every figure: by the method's position in
    :data:`rlaf_learn.methods.METHODS`, so a new method gets the next colour.

    >>> method_colour("known") == method_colour("known") != method_colour("crm")
    True
    """
    names = list(METHODS)
    i = names.index(method) if method in names else len(names) + sum(map(ord, method))
    return _PALETTE[i % len(_PALETTE)]


def _series(stem: str, runs: Sequence[Run], budget: int) -> tuple[np.ndarray, np.ndarray]:
    if stem == "reward_per_episode":
        return episode_curve(runs, "true_return")
    if stem == "steps_per_episode":
        return episode_curve(runs, "length")
    cs = [curves(r, budget) for r in runs]
    values = np.array([c.reward_per_steps if stem == "reward_per_steps" else c.success
                       for c in cs])
    return cs[0].steps, values


def _draw(ax: Any, stem: str, methods: dict[str, list[Run]], budget: int,
          opt: tuple[int, float] | None) -> None:
    for method, runs in methods.items():
        x, values = _series(stem, runs, budget)
        if x.size == 0:
            continue
        mean, lo, hi = band(values)
        colour = method_colour(method)
        ax.plot(x, mean, color=colour, lw=1.4, label=f"{method} (n={len(runs)})")
        if stem == "success":  # a rate: the band stays in [0, 1]
            lo, hi = np.clip(lo, 0, 1), np.clip(hi, 0, 1)
        if len(runs) > 1:
            ax.fill_between(x, lo, hi, color=colour, alpha=0.18, lw=0)
    if opt is not None and stem == "steps_per_episode":
        ax.axhline(opt[0], ls="--", color="k", lw=0.9, label=f"optimum ({opt[0]} steps)")
    if opt is not None and stem in ("reward_per_episode", "reward_per_steps"):
        ax.axhline(opt[1], ls="--", color="k", lw=0.9,
                   label=f"shortest plan ({opt[1]:.1f})")
    if stem == "success":
        ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)


def plot_env(env: str, methods: dict[str, list[Run]], out_dir: str | os.PathLike[str],
             formats: Sequence[str] = ("png", "svg")) -> dict[str, Path]:
    """Draw the four plots and the overview of one env into ``out_dir``.

    ``methods`` maps each method to its runs (one per seed). Returns the path
    of each plot by stem (``reward_per_episode``, ..., ``overview``) in the
    first of ``formats``; every format is written beside it.
    """
    # Imported here, not above: matplotlib would cost every `import rlaf_learn` its import time.
    from matplotlib.figure import Figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    budget = max(r.budget for rs in methods.values() for r in rs)
    opt = optimum(env)
    name = env.removeprefix("rlaf/")
    paths: dict[str, Path] = {}

    def save(fig: Figure, stem: str, dpi: int) -> None:
        for fmt in formats:
            fig.savefig(out / f"{stem}.{fmt}", dpi=dpi)
        paths[stem] = out / f"{stem}.{formats[0]}"

    for stem, title, xlabel, ylabel in PLOTS:
        fig = Figure(figsize=(6.4, 4.0))
        ax = fig.subplots()
        _draw(ax, stem, methods, budget, opt)
        ax.set(title=f"{name}: {title}", xlabel=xlabel, ylabel=ylabel)
        legend_or_note(ax, "no run has data here")
        fig.tight_layout()
        save(fig, stem, 110)
    fig = Figure(figsize=(19, 4.0))
    axes = fig.subplots(1, 4)
    for ax, (stem, title, xlabel, ylabel) in zip(axes, PLOTS, strict=True):
        _draw(ax, stem, methods, budget, opt)
        ax.set(title=title, xlabel=xlabel, ylabel=ylabel)
    handles, labels = axes[2].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 8), fontsize=8,
               bbox_to_anchor=(0.5, -0.01))
    fig.suptitle(f"{env}: mean over seeds, 95% t-band", fontsize=11)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    save(fig, "overview", 100)
    return paths
