"""Checkpoints of a training run: save the exact state, resume as if never interrupted.

A checkpoint is a directory with three files, none of them a pickle:

- ``state.json``: counters, settings, random-generator states (numpy's
  ``Generator.bit_generator.state`` is a plain dict of integers),
- ``arrays.npz``: numpy arrays (Q table, positions of the copies, the
  episode log, segments and preferences), loaded with ``allow_pickle=False``,
- ``tensors.pt``: torch tensors (the reward model's ``state_dict``), written by
  ``torch.save`` and read by ``torch.load(weights_only=True)``; absent when
  there are none, so runs without a learned reward never import torch.

:func:`save_checkpoint` writes into a temporary directory and renames it over
the old one, so an interrupt while saving never leaves half a checkpoint.

>>> import tempfile
>>> rng = np.random.default_rng(7)
>>> with tempfile.TemporaryDirectory() as d:
...     _ = save_checkpoint(d, {"rng": rng_state(rng)}, {"x": np.arange(3)})
...     ck = load_checkpoint(d)
>>> restore_rng(ck.state["rng"]).random() == rng.random(), ck.arrays["x"].tolist()
(True, [0, 1, 2])
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

__all__ = ["Checkpoint", "load_checkpoint", "restore_rng", "rng_state", "save_checkpoint"]

CHECKPOINT_DIR = "checkpoint"


@dataclass(frozen=True, eq=False)
class Checkpoint:
    """What a checkpoint holds."""

    state: dict[str, Any]
    arrays: dict[str, np.ndarray]
    tensors: dict[str, torch.Tensor] = field(default_factory=dict)


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The JSON-able state of a numpy generator."""
    return dict(rng.bit_generator.state)


def restore_rng(state: dict[str, Any]) -> np.random.Generator:
    """A generator in exactly the state :func:`rng_state` recorded."""
    name = state["bit_generator"]
    if not hasattr(np.random, name):
        raise RlafError(f"checkpoint has an unknown bit generator {name!r}")
    bitgen = getattr(np.random, name)()
    bitgen.state = state
    return np.random.Generator(bitgen)


def save_checkpoint(run_dir: str | os.PathLike[str], state: dict[str, Any],
                    arrays: dict[str, np.ndarray],
                    tensors: dict[str, torch.Tensor] | None = None) -> Path:
    """Write ``run_dir/checkpoint/`` atomically; returns its path."""
    run_dir = Path(run_dir)
    final = run_dir / CHECKPOINT_DIR
    tmp = run_dir / (CHECKPOINT_DIR + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    (tmp / "state.json").write_text(json.dumps(state, indent=1, sort_keys=True))
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    np.savez(tmp / "arrays.npz", **named)
    if tensors:
        import torch

        torch.save(dict(tensors), tmp / "tensors.pt")
    old = run_dir / (CHECKPOINT_DIR + ".old")
    if final.exists():
        if old.exists():
            shutil.rmtree(old)
        final.rename(old)
    tmp.rename(final)
    if old.exists():
        shutil.rmtree(old)
    return final


def load_checkpoint(run_dir: str | os.PathLike[str]) -> Checkpoint:
    """Read ``run_dir/checkpoint/``; a missing one raises an error that says so."""
    path = Path(run_dir) / CHECKPOINT_DIR
    if not (path / "state.json").is_file():
        old = Path(run_dir) / (CHECKPOINT_DIR + ".old")
        if (old / "state.json").is_file():  # interrupted between the two renames
            path = old
        else:
            raise RlafError(f"no checkpoint in {run_dir} (expected {path}/state.json); "
                            "resume a directory that `rlaf train --out` wrote")
    state = json.loads((path / "state.json").read_text())
    with np.load(path / "arrays.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    tensors: dict[str, Any] = {}
    if (path / "tensors.pt").is_file():
        import torch

        tensors = torch.load(path / "tensors.pt", weights_only=True)
    return Checkpoint(state, arrays, tensors)
