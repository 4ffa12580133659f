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

import csv
import io
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from rlaf_spec.errors import RlafError

__all__ = ["read_json", "write_bytes", "write_csv", "write_json", "write_text"]


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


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


def read_json(path: str | os.PathLike[str], what: str = "file") -> Any:
    """The JSON content of ``path``; a missing or damaged file raises a clear error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RlafError(f"{path}: no such {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RlafError(f"{path}: cannot read the {what}: "
                        f"{getattr(exc, 'strerror', None) or exc}") from None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise RlafError(f"{path}: the {what} is damaged (not valid JSON: {exc}); "
                        "restore it or start the run over") from None
