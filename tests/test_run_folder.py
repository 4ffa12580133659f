"""Run folders never lose or mix work: claims, --overwrite, the lock, damaged files, and
SIGKILL at random moments (and aimed at the checkpoint renames and the metrics.csv rewrite)
followed by a rerun that gives the byte-identical result of an uninterrupted run."""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import rlaf_learn.cli.train as cli_train
from rlaf_learn.cli import main
from rlaf_learn.experiments.checkpoint import load_checkpoint, save_checkpoint
from rlaf_learn.experiments.run_files import LOCK_FILE, lock_folder
from rlaf_spec.errors import RlafError

IRON = "rlaf/IronSword-v0"
CRM = ["--env", IRON, "--method", "crm", "--steps", "20000", "--envs", "16",
       "--eval-every", "1024"]
# A learned reward (so the checkpoint has tensors.pt), two reward fits, a few seconds.
DYNAMIC = ["--env", IRON, "--method", "dynamic", "--steps", "12000", "--envs", "16",
           "--round-segments", "20", "--round-steps", "2048", "--eval-every", "1024"]
ROOT = Path(__file__).resolve().parents[1]


def _train(out: Path, *flags: str) -> int:
    return main(["train", *flags, "--out", str(out)])


def _snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _timeless(d: Path) -> dict[str, Any]:
    s = json.loads((d / "summary.json").read_text())
    return {k: v for k, v in s.items() if not k.endswith("_s") and k != "steps_per_s"}


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _interrupt_after(monkeypatch: pytest.MonkeyPatch, n: int) -> None:
    """Make the n-th stop check of `rlaf train` ask for a stop (as Ctrl-C would)."""
    calls = [0]

    def stop(self: object) -> bool:
        calls[0] += 1
        return calls[0] == n

    monkeypatch.setattr(cli_train.StopFlag, "__call__", stop)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted crm run."""
    out = tmp_path_factory.mktemp("ref") / "run"
    assert _train(out, *CRM) == 0
    return out


# ---- claims


def test_rerunning_a_finished_run_says_so_and_changes_nothing(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    before = _snapshot(out)
    capsys.readouterr()
    assert _train(out, *CRM) == 0
    assert "already holds this run, finished; nothing to do" in capsys.readouterr().err
    assert _snapshot(out) == before
    assert main(["train", "--resume", str(out)]) == 0
    assert _snapshot(out) == before


@pytest.mark.parametrize(("flags", "difference"), [
    (["--seed", "1"], "seed 0 there, 1 here"),
    (["--method", "known"], 'method "crm" there, "known" here'),
    (["--steps", "30000"], "steps 20000 there, 30000 here"),
])
def test_another_run_is_refused_without_overwrite(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        flags: list[str], difference: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    before = _snapshot(out)
    capsys.readouterr()
    assert _train(out, *CRM, *flags) == 2
    line = _one_line(capsys.readouterr().err)
    assert "holds another run" in line and difference in line and "--overwrite" in line
    assert _snapshot(out) == before
    assert _train(out, *CRM, *flags, "--overwrite") == 0
    config = json.loads((out / "config.json").read_text())
    assert (config["seed"], config["method"], config["steps"]) != (0, "crm", 20000)
    fresh = tmp_path / "fresh"
    assert _train(fresh, *CRM, *flags) == 0
    assert (out / "metrics.csv").read_bytes() == (fresh / "metrics.csv").read_bytes()


def test_foreign_files_are_refused_and_never_deleted(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes\n")
    assert _train(out, *CRM) == 2
    assert "not part of an rlaf run (notes.txt)" in _one_line(capsys.readouterr().err)
    assert sorted(os.listdir(out)) == ["notes.txt"]  # not even a lock file
    assert _train(out, *CRM, "--overwrite") == 0
    assert (out / "notes.txt").read_text() == "my notes\n"
    assert (out / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()
    # beside a run, the notes no longer stop its own command, which finds it finished
    before = _snapshot(out)
    assert _train(out, *CRM) == 0
    assert _snapshot(out) == before
    assert _train(out, *CRM, "--seed", "5") == 2  # another run still needs --overwrite
    assert _train(out, *CRM, "--seed", "5", "--overwrite") == 0
    assert (out / "notes.txt").read_text() == "my notes\n"


def test_a_foreign_file_in_the_checkpoint_is_never_deleted(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    (out / "checkpoint" / "keep.txt").write_text("mine\n")
    for extra in ([], ["--overwrite"]):
        assert _train(out, *CRM, *extra) == 2
        line = _one_line(capsys.readouterr().err)
        assert "checkpoint/keep.txt was not written by rlaf" in line and "move it out" in line
    assert (out / "checkpoint" / "keep.txt").read_text() == "mine\n"
    assert (out / "checkpoint" / "state.json").is_file()
    # the checkpoint writer itself refuses too, keeping both the file and the old checkpoint
    with pytest.raises(RlafError, match="keep.txt was not written by rlaf"):
        save_checkpoint(out, {"x": 1}, {"a": np.arange(3)})
    assert (out / "checkpoint" / "keep.txt").read_text() == "mine\n"
    assert "evals" in load_checkpoint(out).state


def test_rerunning_an_interrupted_run_resumes_it(
        reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    _interrupt_after(monkeypatch, 5)
    assert _train(out, *CRM) == 130
    monkeypatch.undo()
    capsys.readouterr()
    assert _train(out, *CRM) == 0  # the same command: resumed, not started over
    assert "holds an interrupted run of this configuration: resuming it" in \
        capsys.readouterr().err
    assert (out / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()
    assert _timeless(out) == _timeless(reference)


def test_a_run_that_fails_before_its_first_checkpoint_frees_its_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from rlaf_learn.experiments import train as train_module

    def broken(self: object) -> None:
        raise RlafError("the reward fit diverged")

    monkeypatch.setattr(train_module._Run, "start", broken)
    out = tmp_path / "run"
    assert _train(out, *CRM) == 2
    monkeypatch.undo()
    assert sorted(os.listdir(out)) == [LOCK_FILE]
    assert _train(out, *CRM, "--seed", "2") == 0  # the corrected command needs no --overwrite


# ---- damaged files


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dynamic run stopped after its first reward re-fit (its checkpoint has tensors.pt)."""
    out = tmp_path_factory.mktemp("cut") / "run"
    with pytest.MonkeyPatch.context() as mp:
        _interrupt_after(mp, 4)
        assert _train(out, *DYNAMIC) == 130
    assert (out / "checkpoint" / "tensors.pt").is_file()
    return out


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])


def _garbage(p: Path) -> None:
    p.write_bytes(b"\x00garbage\xff" * 10)


def _rehash(d: Path, name: str) -> None:
    """Damage ``name`` and record the damaged file's checksum (past the checksum check)."""
    _garbage(d / "checkpoint" / name)
    state_path = d / "checkpoint" / "state.json"
    state = json.loads(state_path.read_text())
    state["checkpoint_files"][name] = hashlib.sha256((d / "checkpoint" / name).read_bytes()
                                                     ).hexdigest()
    state_path.write_text(json.dumps(state))


def _edit_arrays(d: Path, key: str, value: np.ndarray) -> None:
    """Change one array of the checkpoint and record the new checksum, as a hand edit might."""
    path = d / "checkpoint" / "arrays.npz"
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[key] = value
    np.savez(path, **arrays)  # type: ignore[arg-type]
    state_path = d / "checkpoint" / "state.json"
    state = json.loads(state_path.read_text())
    state["checkpoint_files"]["arrays.npz"] = hashlib.sha256(path.read_bytes()).hexdigest()
    state_path.write_text(json.dumps(state))


def _edit_state(d: Path, key: str, value: Any) -> None:
    path = d / "checkpoint" / "state.json"
    state = json.loads(path.read_text())
    if value is None:
        del state[key]
    else:
        state[key] = value
    path.write_text(json.dumps(state))


DAMAGES = {
    "state.json truncated": ("checkpoint/state.json", lambda d: _truncate(
        d / "checkpoint" / "state.json")),
    "state.json garbage": ("checkpoint/state.json", lambda d: _garbage(
        d / "checkpoint" / "state.json")),
    "state.json deleted": ("checkpoint/state.json", lambda d: (
        d / "checkpoint" / "state.json").unlink()),
    "state.json a list": ("checkpoint/state.json", lambda d: (
        d / "checkpoint" / "state.json").write_text("[]")),
    "state.json without rng": ("checkpoint", lambda d: _edit_state(d, "rng", None)),
    "state.json wrong rng": ("checkpoint", lambda d: _edit_state(d, "rng", {"a": 1})),
    "state.json wall a string": ("checkpoint", lambda d: _edit_state(d, "wall", "x")),
    "arrays.npz truncated": ("checkpoint/arrays.npz", lambda d: _truncate(
        d / "checkpoint" / "arrays.npz")),
    "arrays.npz deleted": ("checkpoint/arrays.npz", lambda d: (
        d / "checkpoint" / "arrays.npz").unlink()),
    "arrays.npz garbage, rehashed": ("checkpoint/arrays.npz", lambda d: _rehash(
        d, "arrays.npz")),
    "arrays.npz: a position off the board": ("checkpoint", lambda d: _edit_arrays(
        d, "learner.pos", np.full(16, 10**6))),
    "arrays.npz: a NaN in the Q table": ("checkpoint", lambda d: _edit_arrays(
        d, "learner.q", np.full_like(np.load(d / "checkpoint" / "arrays.npz")["learner.q"],
                                     np.nan))),
    "arrays.npz: log columns of different lengths": ("checkpoint", lambda d: _edit_arrays(
        d, "log.length", np.zeros(1, np.int64))),
    "arrays.npz: a Q table of another task": ("checkpoint", lambda d: _edit_arrays(
        d, "learner.q", np.zeros((3, 4)))),
    "tensors.pt truncated": ("checkpoint/tensors.pt", lambda d: _truncate(
        d / "checkpoint" / "tensors.pt")),
    "tensors.pt garbage, rehashed": ("checkpoint/tensors.pt", lambda d: _rehash(
        d, "tensors.pt")),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
@pytest.mark.parametrize("how", ["--resume", "the same command"])
def test_a_damaged_checkpoint_is_one_line_naming_it(
        interrupted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        damage: str, how: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(interrupted, out)
    name, spoil = DAMAGES[damage]
    spoil(out)
    before = _snapshot(out)
    capsys.readouterr()
    argv = ["train", "--resume", str(out)] if how == "--resume" else \
        ["train", *DYNAMIC, "--out", str(out)]
    assert main(argv) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"{out / name} is damaged" in line and "cannot be resumed" in line
    assert f"--out {out} --overwrite" in line
    assert _snapshot(out) == before


@pytest.mark.parametrize("damage", ["truncated", "garbage", "unknown key", "wrong type",
                                    "not an object"])
def test_a_damaged_config_is_one_line_naming_it(
        interrupted: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        damage: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(interrupted, out)
    path = out / "config.json"
    config = json.loads(path.read_text())
    if damage == "truncated":
        _truncate(path)
    elif damage == "garbage":
        _garbage(path)
    elif damage == "unknown key":
        path.write_text(json.dumps({**config, "colour": "red"}))
    elif damage == "wrong type":
        path.write_text(json.dumps({**config, "seed": "zero"}))
    else:
        path.write_text("null")
    capsys.readouterr()
    assert main(["train", "--resume", str(out)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert str(path) in line and "cannot be resumed" in line and "--overwrite" in line
    assert _train(out, *DYNAMIC) == 2  # the same command: refused, it cannot tell the run
    line = _one_line(capsys.readouterr().err)
    assert str(path) in line and "--overwrite" in line


def test_start_over_after_damage(interrupted: Path, tmp_path: Path) -> None:
    out, whole = tmp_path / "run", tmp_path / "whole"
    shutil.copytree(interrupted, out)
    _truncate(out / "checkpoint" / "arrays.npz")
    assert main(["train", "--config", str(out / "config.json"), "--out", str(out),
                 "--overwrite"]) == 0
    assert _train(whole, *DYNAMIC) == 0
    assert (out / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "a list"])
def test_a_damaged_summary_is_rewritten_from_the_checkpoint(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        damage: str) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    path = out / "summary.json"
    {"truncated": _truncate, "garbage": _garbage,
     "a list": lambda p: p.write_text("[1]")}[damage](path)
    capsys.readouterr()
    for argv in (["train", "--resume", str(out)], ["train", *CRM, "--out", str(out)]):
        assert main(argv) == 0
        assert f"{path}: the run summary is damaged" in capsys.readouterr().err
        assert _timeless(out) == _timeless(reference)
        path.write_text("{")
    assert (out / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()


# ---- the lock


def test_a_second_run_into_a_locked_folder_refuses(
        reference: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    # Another process holds the folder, as a running `rlaf train` does.
    holder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys\nfrom rlaf_learn.experiments.run_files import lock_folder\n"
         "with lock_folder(sys.argv[1]):\n    print('locked', flush=True)\n"
         "    sys.stdin.read()\n", str(out)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
        for argv in (["train", *CRM, "--out", str(out)],
                     ["train", *CRM, "--out", str(out), "--overwrite"]):
            assert main(argv) == 2
            line = _one_line(capsys.readouterr().err)
            assert f"{out} is in use by another rlaf run (pid {holder.pid})" in line
        assert sorted(os.listdir(out)) == [LOCK_FILE]
    finally:
        holder.communicate("")
    assert _train(out, *CRM) == 0  # free again once the holder has gone
    capsys.readouterr()
    with lock_folder(out):  # and --resume is kept out the same way
        assert main(["train", "--resume", str(out)]) == 2
        assert "is in use by another rlaf run" in _one_line(capsys.readouterr().err)
    assert (out / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()


def test_two_real_runs_into_one_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "rlaf_learn.cli", "train", "--env", IRON, "--method", "crm",
           "--steps", "50000000", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True)
    try:
        # The first holds the folder once its pid is in the lock file (a run of 50M steps
        # is still going when the second has started).
        lock = out / LOCK_FILE
        deadline = time.monotonic() + 120
        while not (lock.is_file() and lock.read_text().strip() == str(first.pid)):
            assert first.poll() is None and time.monotonic() < deadline
            time.sleep(0.01)
        second = subprocess.run(cmd, env=env, capture_output=True, text=True)
        assert second.returncode == 2
        assert f"is in use by another rlaf run (pid {first.pid})" in _one_line(second.stderr)
        assert first.poll() is None
    finally:
        first.send_signal(signal.SIGTERM)  # checkpoints and exits
        _, err = first.communicate()
    assert first.returncode == 130, err
    assert f"continue with: rlaf train --resume {out}" in err
    assert (out / "checkpoint" / "state.json").is_file()


# ---- SIGKILL at random moments, and aimed


# Runs `rlaf train` with a SIGKILL aimed at the n-th moment of a kind (argv[1], argv[2]).
KILLER = """
import os, pathlib, signal, sys
kind, n = sys.argv[1], int(sys.argv[2])
seen = [0]
def hit():
    seen[0] += 1
    if seen[0] == n:
        os.kill(os.getpid(), signal.SIGKILL)
rename, replace = pathlib.Path.rename, os.replace
def aimed_rename(self, target):
    if kind == "before-checkpoint-rename" and self.name == "checkpoint.tmp":
        hit()
    result = rename(self, target)
    if kind == "between-checkpoint-renames" and self.name == "checkpoint":
        hit()
    return result
def aimed_replace(src, dst, *a, **k):
    if kind == "metrics-rewrite" and os.path.basename(dst) == "metrics.csv":
        hit()
    return replace(src, dst, *a, **k)
pathlib.Path.rename, os.replace = aimed_rename, aimed_replace
from rlaf_learn.cli import main
sys.exit(main(sys.argv[3:]))
"""


def test_sigkill_at_random_and_aimed_moments_then_rerun_gives_the_same_run(
        reference: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    train = ["train", *CRM, "--checkpoint-seconds", "1e-9"]  # a checkpoint every chunk
    whole = tmp_path / "whole"
    assert subprocess.run([sys.executable, "-m", "rlaf_learn.cli", *train, "--out",
                           str(whole)], env=env, capture_output=True).returncode == 0
    assert (whole / "metrics.csv").read_bytes() == (reference / "metrics.csv").read_bytes()

    def finish(out: Path) -> None:
        """Rerun until the run is finished: the same command, or --resume once it exists."""
        for attempt in range(2):
            argv = ["train", "--resume", str(out)] if attempt else [*train, "--out", str(out)]
            r = subprocess.run([sys.executable, "-m", "rlaf_learn.cli", *argv], env=env,
                               capture_output=True, text=True)
            assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
        assert (out / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
        assert _timeless(out) == _timeless(whole)
        leftovers = [p.name for p in out.rglob("*") if ".tmp" in p.name or ".old" in p.name]
        assert not leftovers

    # Aimed: each moment killed once, in a chain of reruns into one folder.
    aimed = tmp_path / "aimed"
    for kind, n in (("before-checkpoint-rename", 3), ("between-checkpoint-renames", 2),
                    ("metrics-rewrite", 2)):
        r = subprocess.run([sys.executable, "-c", KILLER, kind, str(n), *train, "--out",
                            str(aimed)], env=env, capture_output=True, text=True)
        assert r.returncode == -signal.SIGKILL, (kind, r.stderr)
    finish(aimed)

    # Random moments: three runs into one folder, each killed a random time after it has
    # taken the folder (its pid in the lock file: imports take longer than the training),
    # each resuming what the last one left; then reruns that finish.
    rng = random.Random(8)
    wall = json.loads((whole / "summary.json").read_text())["wall_s"]
    shot, kills = tmp_path / "random", 0
    for _ in range(3):
        p = subprocess.Popen([sys.executable, "-m", "rlaf_learn.cli", *train, "--out",
                              str(shot)], env=env, stderr=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL)
        lock = shot / LOCK_FILE
        while p.poll() is None and not (lock.is_file() and lock.read_text().strip() == str(p.pid)):
            time.sleep(0.005)
        try:
            p.wait(timeout=rng.uniform(0.0, wall))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGKILL)
            kills += p.wait() == -signal.SIGKILL
    assert kills >= 1  # the first, killed at 0.23 of the training's wall time, at least
    finish(shot)

    # and a damaged checkpoint through the real command: one line, exit 2
    (shot / "summary.json").unlink()
    _truncate(shot / "checkpoint" / "state.json")
    r = subprocess.run([sys.executable, "-m", "rlaf_learn.cli", "train", "--resume", str(shot)],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert "state.json is damaged" in _one_line(r.stderr)
