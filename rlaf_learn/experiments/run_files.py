"""The files of a run folder: written atomically, read back with a clear error when damaged.

Every file a run or a comparison writes goes through :func:`write_text`,
:func:`write_bytes` or :func:`write_csv`: into a temporary file beside the
target, flushed, then renamed over it, so a reader (or a resumed run) sees the
old file or the new one, never half of one. :func:`read_json` turns a missing,
truncated or hand-damaged JSON file into an :class:`~rlaf_spec.errors.RlafError`
that names the file and says what to do.

>>> import tempfile, pathlib
>>> with tempfile.TemporaryDirectory() as d:
...     p = write_csv(pathlib.Path(d) / "x.csv", ("a", "b"), [(1, "0.5000")])
...     p.read_text()
'a,b\\n1,0.5000\\n'
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import io
import json
import os
import re
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from rlaf_spec.errors import RlafError

__all__ = ["LOCK_FILE", "is_temp_file", "lock_folder", "make_folder", "read_json",
           "write_bytes", "write_csv", "write_json", "write_text"]

#: The lock file of a run folder; never deleted while a run may hold it.
LOCK_FILE = ".rlaf.lock"

_TEMP = re.compile(r"\.(.+)\.tmp\d+")


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    A failure (disk full, permissions) raises :class:`~rlaf_spec.errors.RlafError`
    naming the file; the old file, if any, is left as it was.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise RlafError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
    return path


def is_temp_file(name: str, of: Iterable[str]) -> bool:
    """Whether ``name`` is a temporary file that :func:`write_bytes` makes for one of the
    files ``of`` (a killed process leaves it behind).

    >>> is_temp_file(".summary.json.tmp4711", ["summary.json"]), is_temp_file("x.tmp1", ["x"])
    (True, False)
    """
    m = _TEMP.fullmatch(name)
    return m is not None and m.group(1) in set(of)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return write_text(path, json.dumps(data, indent=2) + "\n")


def write_csv(path: str | os.PathLike[str], columns: Sequence[str],
              rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV file with a header line atomically; values are written as given."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    w.writerows(rows)
    return write_text(path, buf.getvalue())


def read_json(path: str | os.PathLike[str], what: str = "file",
              fix: str = "restore it or start the run over") -> Any:
    """The JSON content of ``path``; a missing or damaged file raises a clear error.

    ``fix`` says what to do about a damaged file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RlafError(f"{path}: no such {what}") from None
    except UnicodeDecodeError as exc:
        raise RlafError(f"{path}: the {what} is damaged (not UTF-8 text: {exc.reason} at byte "
                        f"{exc.start}); {fix}") from None
    except OSError as exc:
        raise RlafError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise RlafError(f"{path}: the {what} is damaged (not valid JSON: {exc}); "
                        f"{fix}") from None


def make_folder(path: str | os.PathLike[str], what: str = "run folder") -> Path:
    """Create the folder ``path`` (and its parents) unless it exists; a clear error if not.

    A path that is a file, lies below a file, or cannot be created or written
    raises :class:`~rlaf_spec.errors.RlafError` saying which and what to do.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise RlafError(f"{path} is a file, not a folder; give a {what} path that is a new "
                        "or empty folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = ("a part of the path is a file" if isinstance(exc, NotADirectoryError)
                  else "it exists and is not a folder (a broken link?)"
                  if isinstance(exc, FileExistsError) else exc.strerror or str(exc))
        raise RlafError(f"cannot create the {what} {path}: {reason}; give a folder you can "
                        "write") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise RlafError(f"cannot write into the {what} {path}: permission denied; give a "
                        "folder you can write")
    return path


@contextlib.contextmanager
def lock_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold the lock of the folder ``path`` (``fcntl.flock``, non-blocking) while inside.

    A second holder, in this process or another, raises :class:`~rlaf_spec.errors.RlafError`
    at once instead of waiting: two runs must never write one folder. The lock
    file stays (deleting it would let a third run lock a fresh file beside a
    holder of the old one); it holds the pid of the last holder, for messages.
    """
    path = Path(path)
    lock = path / LOCK_FILE
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise RlafError(f"cannot create the lock file {lock}: {exc.strerror or exc}; give "
                        "a folder you can write") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RlafError(f"cannot lock {lock}: {exc.strerror or exc}") from None
            holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise RlafError(f"{path} is in use by another rlaf run{who}; wait until it "
                            "ends, or give another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
