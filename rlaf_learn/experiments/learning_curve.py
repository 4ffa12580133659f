"""The learning curve of one run: ``learning_curve.png`` in its run folder.

Success rate and episode length against env steps, for the training episodes
(epsilon-greedy, a moving average) and the greedy evaluations, with the
optimal length as a dashed line where it is known.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["legend_or_note", "plot_learning_curve"]


def legend_or_note(ax: Any, note: str) -> None:
    """The legend of ``ax``, or ``note`` in its middle where nothing is drawn (a run that
    ended before its first episode or evaluation)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best")
    else:
        ax.text(0.5, 0.5, note, ha="center", va="center", transform=ax.transAxes, color="0.4")


def plot_learning_curve(x: np.ndarray, success: np.ndarray, length: np.ndarray,
                        ex: np.ndarray, e_success: np.ndarray, e_length: np.ndarray,
                        optimal: int | None, title: str, path: Path) -> Path:
    """Draw the curve into ``path``: episodes at env steps ``x`` (their success and length),
    evaluations at env steps ``ex`` (success rate and mean length)."""
    # Figure without pyplot: no GUI backend, and a third of the import time.
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 3.6))
    ax1, ax2 = fig.subplots(1, 2)
    if x.size:
        k = max(1, min(200, x.size // 20))
        kernel = np.ones(k) / k
        step = max(1, (x.size - k + 1) // 2000)  # a few thousand points draw the same line
        for ax, y in ((ax1, success), (ax2, length)):
            ax.plot(x[k - 1:][::step], np.convolve(y, kernel, "valid")[::step], color="0.6",
                    lw=1, label=f"training episodes (mean of {k})")
    if ex.size:
        ax1.plot(ex, e_success, "o-", ms=3, color="C0", label="greedy evaluation")
        ax2.plot(ex, e_length, "o-", ms=3, color="C0", label="greedy evaluation")
    if optimal:
        ax2.axhline(optimal, ls="--", color="C3", lw=1, label=f"optimal ({optimal})")
    ax1.set(xlabel="env steps", ylabel="success rate", ylim=(-0.05, 1.05))
    ax2.set(xlabel="env steps", ylabel="episode length")
    for ax in (ax1, ax2):
        legend_or_note(ax, "no training episode or evaluation")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    # Fixed margins for the fixed figure size: tight_layout would draw the whole
    # figure once more only to measure its labels (a fifth of rlaf train's plot time).
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.14, top=0.89, wspace=0.2)
    fig.savefig(path, dpi=110)
    return path
