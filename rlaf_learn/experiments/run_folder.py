"""Which run a folder holds, and whether a new run may take it (the run folder's claims).

A folder is only ever used for one run: :func:`claim` lets the run of a
config into a folder that is new, empty or holds that same run (to continue,
or finished), and refuses another run, a damaged one, or files rlaf did not
write unless ``overwrite``, which deletes rlaf's own files and nothing else
(docs/training.md has the table). The callers hold the folder lock
(:func:`rlaf_learn.experiments.run_files.lock_folder`).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from rlaf_learn.experiments.checkpoint import CHECKPOINT_DIRS, foreign_files, remove_checkpoint
from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.run_files import LOCK_FILE, is_temp_file, read_json
from rlaf_spec.errors import RlafError

__all__ = ["CONFIG_FILE", "CURVE_FILE", "EVAL_FILE", "METRICS_FILE", "RUN_FILES", "SUMMARY_FILE",
           "claim", "read_config", "read_run_config", "read_summary", "refuse_foreign", "sweep"]

log = logging.getLogger(__name__)

CONFIG_FILE = "config.json"
SUMMARY_FILE = "summary.json"
METRICS_FILE = "metrics.csv"
EVAL_FILE = "eval.csv"
CURVE_FILE = "learning_curve.png"

#: The files a run writes at the top of its folder, besides ``checkpoint/`` and the lock
#: file; ``overwrite=True`` deletes these (and the checkpoint's files) and nothing else.
RUN_FILES = (CONFIG_FILE, SUMMARY_FILE, METRICS_FILE, EVAL_FILE, CURVE_FILE)


def _foreign(out: Path) -> list[Path]:
    """What ``out`` holds that no rlaf run wrote (its checkpoint directories included)."""
    found = [f for f in sorted(out.iterdir())
             if f.name not in (*RUN_FILES, LOCK_FILE, *CHECKPOINT_DIRS)
             and not is_temp_file(f.name, RUN_FILES)]
    return found + foreign_files(out)


def refuse_foreign(out: Path, overwrite: bool) -> None:
    """Refuse a folder whose files rlaf did not write, unless it may write beside them.

    Beside them means: with ``overwrite``, or when the folder already holds a run
    (whose claim decides). Foreign files inside the checkpoint directories are
    always refused, since a checkpoint could not be written without deleting them.
    """
    foreign = _foreign(out)
    in_checkpoint = [f for f in foreign if f.parent != out or f.name in CHECKPOINT_DIRS]
    if in_checkpoint:
        raise RlafError(f"{in_checkpoint[0]} was not written by rlaf, which never deletes such "
                        f"files; move it out of {in_checkpoint[0].parent} and run again")
    if foreign and not overwrite and not (out / CONFIG_FILE).exists():
        names = ", ".join(str(f.relative_to(out)) for f in foreign[:3]) + \
            (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise RlafError(f"{out} holds files that are not part of an rlaf run ({names}); give "
                        "a new or empty folder, or pass --overwrite to write the run beside "
                        "them (rlaf deletes only its own files)")


def sweep(out: Path) -> None:
    """Delete what killed runs leave behind: temporary files and a half-written checkpoint
    (the folder lock held, so no live run is writing them)."""
    for f in out.iterdir():
        if is_temp_file(f.name, RUN_FILES):
            f.unlink()
    remove_checkpoint(out, only_unfinished=True)


#: A key one side of :func:`_leaves` lacks.
_ABSENT: Any = object()


def _leaves(saved: dict[str, Any], new: dict[str, Any], prefix: str = ""
            ) -> list[tuple[str, Any, Any]]:
    """``(dotted path, saved value, new value)`` of every key of either JSON object (a value
    :data:`_ABSENT` where that side lacks the key), into the objects both have."""
    out = []
    for key in sorted(set(saved) | set(new)):
        a, b = saved.get(key, _ABSENT), new.get(key, _ABSENT)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _leaves(a, b, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", a, b))
    return out


def _differences(saved: dict[str, Any], new: dict[str, Any]) -> list[str]:
    def value(v: Any) -> Any:
        return None if v is _ABSENT else v
    return [f"{path} {json.dumps(value(a))} there, {json.dumps(value(b))} here"
            for path, a, b in _leaves(saved, new) if value(a) != value(b)]


def _load_config(out: Path, fix: str) -> tuple[dict[str, Any], TrainConfig]:
    """``out/config.json`` as read, and the config it holds; a damaged one raises an error
    ending in ``fix``."""
    path = out / CONFIG_FILE
    data = read_json(path, "run configuration", fix)
    try:
        return data, TrainConfig.from_json(data, str(path))
    except RlafError as exc:
        raise RlafError(f"{path} does not hold a valid run configuration ({exc}); "
                        f"{fix}") from None


def read_config(out: Path, fix: str) -> TrainConfig:
    """The config in ``out/config.json``; a damaged one raises an error ending in ``fix``."""
    return _load_config(out, fix)[1]


def read_run_config(out: Path, fix: str) -> TrainConfig:
    """:func:`read_config`, resolved again: what resuming a run folder needs. It was
    resolved when saved; resolving again gives a setting added since (a folder of an
    earlier version) its default instead of failing on it, which
    :func:`_warn_added_settings` says."""
    data, saved = _load_config(out, fix)
    config = resolve(saved)
    _warn_added_settings(out, data, config)
    return config


def _warn_added_settings(out: Path, data: dict[str, Any], config: TrainConfig) -> None:
    """Warn of the settings of ``config`` that ``data``, the ``config.json`` of the unfinished
    run in ``out``, has no value for, added since it was written: the run goes on with
    today's defaults for them, and the run before may have done otherwise. A finished run
    stays as it is, so it gets no warning."""
    if (out / SUMMARY_FILE).exists():
        return
    added = [(path, b) for path, a, b in _leaves(data, config.to_json()) if a is _ABSENT]
    if added:
        log.warning("%s has no %s (added since it was written): the run goes on with "
                    "today's defaults, %s", out / CONFIG_FILE,
                    ", ".join(path for path, _ in added),
                    ", ".join(f"{path}={json.dumps(value)}" for path, value in added))


def read_summary(out: Path) -> dict[str, Any] | None:
    """``summary.json`` of a finished run, or None when it is missing or damaged (the
    checkpoint of the finished run then gives it again)."""
    try:
        summary = read_json(out / SUMMARY_FILE, "run summary", "rewriting it from the checkpoint")
    except RlafError as exc:
        if (out / SUMMARY_FILE).exists():
            log.warning("%s", exc)
        return None
    if not isinstance(summary, dict):
        log.warning("%s: the run summary is damaged (not a JSON object); rewriting it from "
                    "the checkpoint", out / SUMMARY_FILE)
        return None
    return summary


def claim(out: Path, config: TrainConfig, overwrite: bool) -> bool:
    """Make ``out`` ready for the run of ``config`` (the folder lock held); returns whether
    it already holds that run (to continue, or finished) rather than nothing.

    A folder holding another run, a damaged one or foreign files is refused
    unless ``overwrite``, which deletes rlaf's own files and nothing else.
    """
    refuse_foreign(out, overwrite)
    sweep(out)
    if overwrite:
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
        remove_checkpoint(out)
        return False
    if not (out / CONFIG_FILE).exists():
        pieces = [n for n in (*RUN_FILES, *CHECKPOINT_DIRS) if (out / n).exists()]
        if pieces:
            raise RlafError(f"{out} holds parts of an rlaf run ({', '.join(pieces)}) but no "
                            f"{CONFIG_FILE}; pass --overwrite to start over there, or give "
                            "another folder")
        return False
    data, saved = _load_config(out, "pass --overwrite to start over in this folder, or "
                                    "give another folder")
    if saved != config:
        diff = _differences(saved.to_json(), config.to_json())
        shown = "; ".join(diff[:3]) + (f"; {len(diff) - 3} more" if len(diff) > 3 else "")
        raise RlafError(f"{out} holds another run ({shown}); give another folder, or pass "
                        "--overwrite to replace it")
    _warn_added_settings(out, data, config)
    return True
