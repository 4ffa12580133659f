"""Checkpoints: exact round trips without pickles, the half-done save, damage found by the
checksums, and files rlaf did not write left alone."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from rlaf_learn.experiments.checkpoint import (
    foreign_files,
    has_checkpoint,
    load_checkpoint,
    remove_checkpoint,
    restore_rng,
    rng_state,
    save_checkpoint,
)
from rlaf_spec.errors import RlafError


def _save(d: Path, step: int) -> None:
    rng = np.random.default_rng(step)
    save_checkpoint(d, {"step": step, "rng": rng_state(rng)},
                    {"q": np.full((3, 2), float(step)), "flags": np.array([True, False])},
                    {"w": torch.arange(4, dtype=torch.float32) * step})


def test_round_trip(tmp_path: Path) -> None:
    _save(tmp_path, 7)
    ck = load_checkpoint(tmp_path)
    assert ck.state["step"] == 7 and "checkpoint_files" not in ck.state
    assert ck.arrays["q"].tolist() == [[7.0, 7.0]] * 3 and ck.arrays["flags"].dtype == bool
    assert ck.tensors["w"].tolist() == [0.0, 7.0, 14.0, 21.0]
    assert restore_rng(ck.state["rng"]).random() == np.random.default_rng(7).random()
    assert sorted(os.listdir(tmp_path)) == ["checkpoint"]  # no .tmp or .old left


def test_a_save_killed_between_its_renames_loads_the_previous_one(tmp_path: Path) -> None:
    _save(tmp_path, 1)
    _save(tmp_path, 2)
    # what a kill between `checkpoint -> checkpoint.old` and `checkpoint.tmp -> checkpoint`
    # leaves: the old one aside, the new one complete but not in place
    (tmp_path / "checkpoint").rename(tmp_path / "checkpoint.old")
    (tmp_path / "checkpoint.tmp").mkdir()
    assert has_checkpoint(tmp_path)
    assert load_checkpoint(tmp_path).state["step"] == 2
    _save(tmp_path, 3)  # the next save tidies up
    assert sorted(os.listdir(tmp_path)) == ["checkpoint"]
    assert load_checkpoint(tmp_path).state["step"] == 3


def test_an_unfinished_first_save_is_no_checkpoint(tmp_path: Path) -> None:
    (tmp_path / "checkpoint.tmp").mkdir()
    (tmp_path / "checkpoint.tmp" / "arrays.npz").write_bytes(b"half")
    assert not has_checkpoint(tmp_path)
    with pytest.raises(RlafError, match="no checkpoint in"):
        load_checkpoint(tmp_path)
    remove_checkpoint(tmp_path, only_unfinished=True)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("name", ["arrays.npz", "tensors.pt"])
def test_any_changed_byte_is_found(tmp_path: Path, name: str) -> None:
    _save(tmp_path, 5)
    path = tmp_path / "checkpoint" / name
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(RlafError, match=f"{name} is damaged .*checksum.* cannot be resumed"):
        load_checkpoint(tmp_path)


def test_a_checkpoint_without_checksums_still_loads(tmp_path: Path) -> None:
    """Checkpoints written before the checksums were recorded."""
    _save(tmp_path, 4)
    state_path = tmp_path / "checkpoint" / "state.json"
    state = json.loads(state_path.read_text())
    del state["checkpoint_files"]
    state_path.write_text(json.dumps(state))
    ck = load_checkpoint(tmp_path)
    assert ck.state["step"] == 4 and ck.tensors["w"].tolist()[1] == 4.0


def test_pickles_are_refused(tmp_path: Path) -> None:
    _save(tmp_path, 1)
    path = tmp_path / "checkpoint" / "arrays.npz"
    np.savez(path, q=np.array([{"a": 1}], dtype=object))
    state_path = tmp_path / "checkpoint" / "state.json"
    state = json.loads(state_path.read_text())
    import hashlib

    state["checkpoint_files"]["arrays.npz"] = hashlib.sha256(path.read_bytes()).hexdigest()
    state_path.write_text(json.dumps(state))
    with pytest.raises(RlafError, match="arrays.npz is damaged .*allow_pickle"):
        load_checkpoint(tmp_path)


def test_files_rlaf_did_not_write_are_kept(tmp_path: Path) -> None:
    _save(tmp_path, 1)
    mine = tmp_path / "checkpoint" / "notes.txt"
    mine.write_text("mine")
    assert foreign_files(tmp_path) == [mine]
    with pytest.raises(RlafError, match="notes.txt was not written by rlaf"):
        _save(tmp_path, 2)
    remove_checkpoint(tmp_path)
    assert mine.read_text() == "mine" and os.listdir(tmp_path / "checkpoint") == ["notes.txt"]
