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
the old one, so an interrupt while saving never leaves half a checkpoint;
``state.json`` records the SHA-256 of the other two, so :func:`load_checkpoint`
finds a damaged file at once and says which (the run cannot be resumed then).
Files that rlaf did not write are never deleted (:func:`foreign_files`).

>>> import tempfile
>>> rng = np.random.default_rng(7)
>>> with tempfile.TemporaryDirectory() as d:
...     _ = save_checkpoint(d, {"rng": rng_state(rng)}, {"x": np.arange(3)})
...     ck = load_checkpoint(d)
>>> restore_rng(ck.state["rng"]).random() == rng.random(), ck.arrays["x"].tolist()
(True, [0, 1, 2])
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rlaf_learn.experiments.run_files import is_temp_file, write_bytes, write_text
from rlaf_spec.errors import RlafError

if TYPE_CHECKING:
    import torch

__all__ = ["CHECKPOINT_DIRS", "Checkpoint", "damaged", "foreign_files", "has_checkpoint",
           "load_checkpoint", "remove_checkpoint", "restore_rng", "rng_state",
           "save_checkpoint"]

CHECKPOINT_DIR = "checkpoint"
TMP_DIR, OLD_DIR = CHECKPOINT_DIR + ".tmp", CHECKPOINT_DIR + ".old"
#: The directories a checkpoint lives in: the current one, and the two of a save under way.
CHECKPOINT_DIRS = (CHECKPOINT_DIR, TMP_DIR, OLD_DIR)
STATE_FILE, ARRAYS_FILE, TENSORS_FILE = "state.json", "arrays.npz", "tensors.pt"
CHECKPOINT_FILES = (STATE_FILE, ARRAYS_FILE, TENSORS_FILE)
_FILES_KEY = "checkpoint_files"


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


def _discard(path: Path) -> None:
    """Delete a checkpoint directory of ours: only the files rlaf writes there.

    A file someone else put there stays, and with it the directory.
    """
    if not path.is_dir():
        return
    for f in path.iterdir():
        if f.name in CHECKPOINT_FILES or is_temp_file(f.name, CHECKPOINT_FILES):
            f.unlink()
    with contextlib.suppress(OSError):  # not empty: a foreign file keeps it
        path.rmdir()


def foreign_files(run_dir: str | os.PathLike[str]) -> list[Path]:
    """Files in the checkpoint directories of ``run_dir`` that rlaf did not write."""
    run_dir = Path(run_dir)
    found = []
    for name in CHECKPOINT_DIRS:
        d = run_dir / name
        if d.is_dir():
            found += [f for f in sorted(d.iterdir()) if f.name not in CHECKPOINT_FILES
                      and not is_temp_file(f.name, CHECKPOINT_FILES)]
        elif d.exists() or d.is_symlink():
            found.append(d)
    return found


def remove_checkpoint(run_dir: str | os.PathLike[str], only_unfinished: bool = False) -> None:
    """Delete the checkpoint of ``run_dir`` (rlaf's files only; see :func:`foreign_files`).

    ``only_unfinished``: only a save that never completed (``checkpoint.tmp``).
    """
    for name in (TMP_DIR,) if only_unfinished else CHECKPOINT_DIRS:
        _discard(Path(run_dir) / name)


def has_checkpoint(run_dir: str | os.PathLike[str]) -> bool:
    """Whether ``run_dir`` holds a checkpoint (complete or not) that :func:`load_checkpoint`
    would read; a checkpoint.tmp alone is an unfinished first save, not a checkpoint."""
    run_dir = Path(run_dir)
    return any((run_dir / name / f).exists() for name in (CHECKPOINT_DIR, OLD_DIR)
               for f in CHECKPOINT_FILES)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def save_checkpoint(run_dir: str | os.PathLike[str], state: dict[str, Any],
                    arrays: dict[str, np.ndarray],
                    tensors: dict[str, torch.Tensor] | None = None) -> Path:
    """Write ``run_dir/checkpoint/`` atomically; returns its path.

    ``state.json`` records the SHA-256 of the other files, so that a damaged
    checkpoint is found when it is read, not half-way through a resumed run. A
    file that rlaf did not write in ``checkpoint/`` is never deleted: the save
    refuses instead.
    """
    run_dir = Path(run_dir)
    final, tmp, old = (run_dir / n for n in (CHECKPOINT_DIR, TMP_DIR, OLD_DIR))
    foreign = foreign_files(run_dir)
    if foreign:
        raise RlafError(f"{foreign[0]} was not written by rlaf, and rlaf never deletes such "
                        f"files; move it out of {foreign[0].parent}, then resume with "
                        f"`rlaf train --resume {run_dir}`")
    _discard(tmp)
    tmp.mkdir(parents=True)
    buf = io.BytesIO()
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    np.savez(buf, **named)
    blobs = {ARRAYS_FILE: buf.getvalue()}
    if tensors:
        import torch

        buf = io.BytesIO()
        torch.save(dict(tensors), buf)
        blobs[TENSORS_FILE] = buf.getvalue()
    for name, data in blobs.items():
        write_bytes(tmp / name, data)
    files = {name: _sha256(data) for name, data in blobs.items()}
    write_text(tmp / STATE_FILE, json.dumps({**state, _FILES_KEY: files}, indent=1,
                                            sort_keys=True))
    if final.exists():
        _discard(old)
        final.rename(old)
    tmp.rename(final)
    _discard(old)
    return final


def damaged(path: Path, why: str, run_dir: Path) -> RlafError:
    """The error of a checkpoint file ``path`` that cannot be read back."""
    return RlafError(f"{path} is damaged ({why}): the run in {run_dir} cannot be resumed; "
                     f"start it over with `rlaf train --config {run_dir / 'config.json'} "
                     f"--out {run_dir} --overwrite`")


def load_checkpoint(run_dir: str | os.PathLike[str]) -> Checkpoint:
    """Read ``run_dir/checkpoint/``; a missing or damaged one raises an error that says so.

    Every file is checked against the SHA-256 recorded in ``state.json``.
    """
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT_DIR
    if not (path / STATE_FILE).is_file():
        old = run_dir / OLD_DIR
        if (old / STATE_FILE).is_file():  # interrupted between the two renames
            path = old
        elif has_checkpoint(run_dir):
            raise damaged(path / STATE_FILE, "missing", run_dir)
        else:
            raise RlafError(f"no checkpoint in {run_dir} (expected {path / STATE_FILE}); "
                            "resume a folder that `rlaf train --out` wrote")
    state_file = path / STATE_FILE
    try:
        state = json.loads(state_file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise damaged(state_file, f"not readable JSON: {exc}", run_dir) from None
    if not isinstance(state, dict):
        raise damaged(state_file, "not a JSON object", run_dir)
    # Checkpoints written before the checksums were recorded are read unchecked.
    files = state.pop(_FILES_KEY, None)
    if files is None:
        files = {n: None for n in CHECKPOINT_FILES[1:] if (path / n).is_file()}
    if not isinstance(files, dict) or ARRAYS_FILE not in files:
        raise damaged(state_file, "no record of the checkpoint's files", run_dir)
    blobs = {}
    for name in CHECKPOINT_FILES[1:]:
        f = path / name
        if name not in files:
            continue
        try:
            blobs[name] = f.read_bytes()
        except OSError as exc:
            raise damaged(f, exc.strerror or str(exc), run_dir) from None
        if files[name] is not None and _sha256(blobs[name]) != files[name]:
            raise damaged(f, "its content does not match the checksum in state.json", run_dir)
    try:
        with np.load(io.BytesIO(blobs[ARRAYS_FILE]), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise damaged(path / ARRAYS_FILE, str(exc), run_dir) from None
    tensors: dict[str, Any] = {}
    if TENSORS_FILE in blobs:
        import torch

        try:
            tensors = torch.load(io.BytesIO(blobs[TENSORS_FILE]), weights_only=True)
        except (RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
            raise damaged(path / TENSORS_FILE, str(exc).splitlines()[0], run_dir) from None
    return Checkpoint(state, arrays, tensors)
