"""The training-episode log of a run: ``metrics.csv``, one row per finished episode.

``env_steps`` counts every env step so far, the method's own data collection
included; success means the DFA accepted; the true return sums the ``known``
reward (DESIGN 6).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np

from rlaf_learn.agents.q_learning import EpisodeBatch
from rlaf_learn.experiments.run_files import write_csv

__all__ = ["EpisodeLog"]


class EpisodeLog:
    """One row per finished training episode: ``env_steps, episode, length, success,
    true_return``."""

    COLUMNS = ("env_steps", "episode", "length", "success", "true_return")

    def __init__(self) -> None:
        self._parts: list[EpisodeBatch] = []
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def extend(self, batch: EpisodeBatch, offset: int = 0) -> None:
        """Append ``batch``, its ``env_steps`` shifted by ``offset`` (steps spent elsewhere)."""
        if len(batch):
            self._parts.append(replace(batch, env_steps=batch.env_steps + offset))
            self._n += len(batch)

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns as arrays (``episode`` is 1, 2, ...)."""
        if self._parts:
            self._parts = [EpisodeBatch(*(np.concatenate([getattr(b, f) for b in self._parts])
                                          for f in ("env_steps", "length", "success",
                                                    "true_return")))]
            b = self._parts[0]
        else:
            b = EpisodeBatch(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool),
                             np.zeros(0))
        return {"env_steps": b.env_steps, "episode": np.arange(1, self._n + 1),
                "length": b.length, "success": b.success, "true_return": b.true_return}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> EpisodeLog:
        """The log :meth:`arrays` described."""
        log = cls()
        log.extend(EpisodeBatch(np.asarray(arrays["env_steps"], np.int64),
                                np.asarray(arrays["length"], np.int64),
                                np.asarray(arrays["success"], bool),
                                np.asarray(arrays["true_return"], np.float64)))
        return log

    def recent(self, n: int = 100) -> tuple[float, float]:
        """Success rate and mean length of the last ``n`` episodes (NaN if none)."""
        if not self._n:
            return math.nan, math.nan
        # Only the last few parts: the runner asks after every chunk, and joining the
        # whole log each time would make a long run quadratic.
        parts, rows = [], 0
        for b in reversed(self._parts):
            parts.append(b)
            rows += len(b)
            if rows >= n:
                break
        success = np.concatenate([b.success for b in reversed(parts)])[-n:]
        length = np.concatenate([b.length for b in reversed(parts)])[-n:]
        return float(success.mean()), float(length.mean())

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``metrics.csv``; the format is fixed so equal runs give equal files."""
        a = self.arrays()
        rows = zip(a["env_steps"].tolist(), a["episode"].tolist(), a["length"].tolist(),
                   a["success"].astype(int).tolist(),
                   (f"{x:.4f}" for x in a["true_return"].tolist()), strict=True)
        write_csv(path, self.COLUMNS, rows)
