"""Run-folder files: atomic writes with errors that name the file, damaged JSON read back
as one clear error, the folder lock, and folder creation."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from rlaf_learn.experiments.run_files import (
    LOCK_FILE,
    is_temp_file,
    lock_folder,
    make_folder,
    read_json,
    write_json,
    write_text,
)
from rlaf_spec.errors import RlafError


def test_write_replaces_whole_files_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    write_json(path, {"a": 1})
    write_json(path, {"a": 2})
    assert read_json(path) == {"a": 2} and os.listdir(tmp_path) == ["summary.json"]


def test_a_failed_write_names_the_file_and_keeps_the_old_one(tmp_path: Path) -> None:
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(RlafError, match="cannot write .*dir.csv: Is a directory"):
        write_text(tmp_path / "dir.csv", "x")
    with pytest.raises(RlafError, match="cannot write .*nowhere/x.csv: No such file"):
        write_text(tmp_path / "nowhere" / "x.csv", "x")
    assert os.listdir(tmp_path) == ["dir.csv"]


@pytest.mark.parametrize(("text", "message"), [
    ('{"a": ', "is damaged (not valid JSON"),
    ("", "is damaged (not valid JSON"),
    (b"\xff\xfe{}", "is damaged (not UTF-8 text"),
])
def test_damaged_json_is_one_clear_error(tmp_path: Path, text: str | bytes,
                                         message: str) -> None:
    path = tmp_path / "config.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(RlafError, match=re.escape(message)) as exc:
        read_json(path, "run configuration", "do this")
    assert str(exc.value).startswith(str(path)) and str(exc.value).endswith("do this")
    with pytest.raises(RlafError, match="no such run configuration"):
        read_json(tmp_path / "missing.json", "run configuration")


def test_the_lock_keeps_a_second_holder_out(tmp_path: Path) -> None:
    with lock_folder(tmp_path):
        assert (tmp_path / LOCK_FILE).read_text() == f"{os.getpid()}\n"
        with pytest.raises(RlafError, match=f"in use by another rlaf run \\(pid {os.getpid()}"), \
                lock_folder(tmp_path):
            pass
    with lock_folder(tmp_path):  # released on leaving
        pass


def test_make_folder(tmp_path: Path) -> None:
    assert make_folder(tmp_path / "a" / "b").is_dir()
    (tmp_path / "f").write_text("")
    with pytest.raises(RlafError, match="is a file, not a folder"):
        make_folder(tmp_path / "f")
    with pytest.raises(RlafError, match="a part of the path is a file"):
        make_folder(tmp_path / "f" / "sub")


def test_temporary_files_are_told_apart() -> None:
    assert is_temp_file(".metrics.csv.tmp123", ["metrics.csv"])
    assert not is_temp_file(".metrics.csv.tmp123", ["eval.csv"])
    assert not is_temp_file(".notes.tmp1", ["metrics.csv"])
    assert not is_temp_file("metrics.csv", ["metrics.csv"])
