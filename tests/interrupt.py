"""The interrupt of the resume tests: a ``should_stop`` for :func:`rlaf_learn.experiments.
train.train` that stops the run at its second check (after the first chunk of work)."""

from __future__ import annotations

from collections.abc import Callable


def stop_at_second_check() -> Callable[[], bool]:
    """``should_stop`` that turns true on its second call, and only then."""
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) == 2

    return stop
