"""The interrupt of the resume tests: a ``should_stop`` for :func:`rlaf_learn.experiments.
train.train` that stops the run at its second check (after the first chunk of work), and a
job that will not stop (:func:`stubborn_execute`)."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def stop_at_second_check() -> Callable[[], bool]:
    """``should_stop`` that turns true on its second call, and only then."""
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) == 2

    return stop


def stubborn_execute(job: Any, scratch_root: Path | None) -> Any:
    """An ``execute_fn`` for :func:`rlaf_learn.experiments.backends.run_local` that makes
    its scratch folder and then ignores Ctrl-C for ever: the job a driver's death must end
    by force. It shortens the job's grace period to 0.5 s (a module global, read by the
    watcher thread when the driver is gone)."""
    from rlaf_learn.experiments import backends

    assert scratch_root is not None
    backends.STOP_GRACE_S = 0.5
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    backends.scratch_folder(scratch_root, job, os.getpid()).mkdir(parents=True)
    while True:
        time.sleep(0.1)
