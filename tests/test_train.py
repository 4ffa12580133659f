"""`rlaf train` end to end, the way a user runs it: the run folder, determinism, resume
after an interrupt, bad input, and a short run that has to learn."""

from __future__ import annotations

import csv
import json
import os
import signal
from pathlib import Path
from typing import Any

import pytest

import rlaf_learn.cli.train as cli_train
from rlaf_learn.cli import main

IRON = "rlaf/IronSword-v0"
# A small dynamic run: two reward fits, a few thousand agent steps.
TINY_DYNAMIC = ["--env", IRON, "--method", "dynamic", "--steps", "30000", "--envs", "16",
                "--round-segments", "40", "--round-steps", "4096", "--eval-every", "2048"]


def _summary(d: Path) -> dict[str, Any]:
    return dict(json.loads((d / "summary.json").read_text()))


def _timeless(summary: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in summary.items() if not k.endswith("_s") and k != "steps_per_s"}


def test_run_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["train", "--env", IRON, "--method", "known", "--steps", "30000",
                 "--envs", "16", "--out", str(out)]) == 0
    for name in ("config.json", "metrics.csv", "eval.csv", "summary.json",
                 "learning_curve.png", "checkpoint/state.json", "checkpoint/arrays.npz"):
        assert (out / name).is_file(), name
    s = _summary(out)
    for key in ("success_rate", "mean_length", "mean_true_return", "env_steps", "wall_s",
                "optimal_steps", "method", "env", "seed", "reward_model_s"):
        assert key in s, key
    assert s["optimal_steps"] == 23 and s["env_steps"] >= 30000
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["env_steps", "episode", "length", "success", "true_return"]
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    config = json.loads((out / "config.json").read_text())
    assert config["agent"]["n_envs"] == 16 and config["agent"]["max_episode_steps"] == 100
    err = capsys.readouterr().err
    assert "env steps" in err and "\r" not in err  # plain log lines, not a bar
    assert (out / "learning_curve.png").stat().st_size > 1000


def test_same_seed_same_metrics(tmp_path: Path) -> None:
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        assert main(["train", *TINY_DYNAMIC, "--seed", seed, "--out", str(tmp_path / name)]) == 0
    a, b, c = ((tmp_path / n / "metrics.csv").read_bytes() for n in "abc")
    assert a == b and a != c
    assert _timeless(_summary(tmp_path / "a")) == _timeless(_summary(tmp_path / "b"))


def test_resume_after_interrupt_equals_uninterrupted(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main(["train", *TINY_DYNAMIC, "--out", str(whole)]) == 0
    calls = [0]

    def stop_on_fourth(self: object) -> bool:  # after a round boundary has gone by
        calls[0] += 1
        return calls[0] == 4

    monkeypatch.setattr(cli_train.StopFlag, "__call__", stop_on_fourth)
    assert main(["train", *TINY_DYNAMIC, "--out", str(cut)]) == 130
    assert f"rlaf train --resume {cut}" in capsys.readouterr().err
    assert not (cut / "summary.json").exists()
    monkeypatch.undo()
    assert main(["train", "--resume", str(cut)]) == 0
    assert (cut / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
    assert _timeless(_summary(cut)) == _timeless(_summary(whole))


def test_sigterm_writes_a_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    real = cli_train.train_progress

    def killing_reporter(desc: str) -> Any:
        show, close = real(desc)
        seen = [0]

        def show_and_kill(p: Any) -> None:
            seen[0] += 1
            if seen[0] == 2:
                os.kill(os.getpid(), signal.SIGTERM)
            show(p)

        return show_and_kill, close

    monkeypatch.setattr(cli_train, "train_progress", killing_reporter)
    before = signal.getsignal(signal.SIGTERM)  # not always SIG_DFL: Ray, say, sets its own
    out = tmp_path / "run"
    assert main(["train", "--env", IRON, "--method", "crm", "--steps", "40000", "--envs", "16",
                 "--eval-every", "4096", "--out", str(out)]) == 130
    assert "SIGTERM" in capsys.readouterr().err
    assert (out / "checkpoint" / "state.json").is_file()
    assert signal.getsignal(signal.SIGTERM) is before  # handlers restored
    monkeypatch.undo()
    assert main(["train", "--resume", str(out)]) == 0
    assert _summary(out)["env_steps"] >= 40000


def _spec(tmp_path: Path, props: str, formula: str) -> str:
    path = tmp_path / "task.ltl"
    path.write_text(f"task t\nprops {props}\nformula\n    {formula}\n")
    return str(path)


@pytest.mark.parametrize(("extra", "message"), [
    (["--env", "rlaf/Nope-v0"], "unknown environment 'rlaf/Nope-v0'"),
    (["--env", IRON, "--method", "statc"], "did you mean 'static'"),
    (["--env", "rlaf/IronSwordContinuous-v0", "--agent", "tabular"],
     "is continuous: it has no tabular model; train it with --agent td3"),
    (["--env", "rlaf/IronSwordContinuous-v0", "--method", "static-pref"],
     "--method static-pref runs on the tabular route only"),
    (["--env", IRON, "--agent", "td3", "--method", "crm"], "--agent td3 needs bounded Box"),
    (["--env", IRON, "--method", "static", "--steps", "5000"], "use --steps 90064 or more"),
    (["--env", IRON, "--method", "known", "--steps", "10"], "use --steps 64 or more"),
    (["--env", IRON, "--envs", "0"], "n_envs=0 (--envs) must be in [1, 1000000]"),
    (["--env", IRON, "--method", "static", "--segments", "200", "--reward-lr", "1e38"],
     "smaller --reward-lr"),
    (["--env", IRON], "needs --out DIR"),
])
def test_bad_input_exits_2_with_a_message(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          extra: list[str], message: str) -> None:
    args = ["train", *extra]
    if extra != ["--env", IRON]:
        args += ["--out", str(tmp_path / "run")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_spec_propositions_the_env_never_labels(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    spec = _spec(tmp_path, "wood, gold", "seq(wood, gold)")
    assert main(["train", "--env", IRON, "--spec", spec, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "gold, which rlaf/IronSword-v0 never labels" in err
    assert not (tmp_path / "r").exists()


def test_env_propositions_the_spec_ignores_warn(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    spec = _spec(tmp_path, "wood, table", "seq(wood, table)")
    assert main(["train", "--env", IRON, "--spec", spec, "--method", "known", "--steps", "20000",
                 "--envs", "16", "--out", str(tmp_path / "r")]) == 0
    assert "labels iron, stone, which" in capsys.readouterr().err
    assert _summary(tmp_path / "r")["success_rate"] == 1.0


def test_resume_needs_a_run_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "--resume takes the --out folder" in capsys.readouterr().err


def test_a_short_dynamic_run_learns_the_optimal_policy(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["train", "--env", IRON, "--method", "dynamic", "--steps", "400000",
                 "--out", str(out)]) == 0
    s = _summary(out)
    assert s["success_rate"] == 1.0 and s["mean_length"] == 23
    # collect=own: the rounds learn from the agent's own episodes, no env step of their own
    assert s["reward_env_steps"] == 0 and s["rounds"] >= 2 and s["heldout_accuracy"] > 0.8


def test_every_method_is_evaluated_at_the_same_env_step_points(tmp_path: Path) -> None:
    """The fair clock (DESIGN 5.2): evaluations at the first batch at or past each point of
    the schedule, in env steps of any kind; static's reward data moves its first one."""
    from rlaf_learn import EvalConfig, QConfig, TrainConfig, train
    from rlaf_learn.methods.rlaf import StaticSettings

    ev = EvalConfig(eval_every=640, dense_until=3200, sparse_every=1600)
    points = [640 * k for k in range(1, 6)] + [3200 + 1600 * k for k in range(1, 5)]
    got = {}
    for method, settings in (("known", None), ("static", StaticSettings(n_segments=50))):
        config = TrainConfig(env=IRON, method=method, steps=9600, agent=QConfig(n_envs=48),
                             evaluation=ev, settings=settings)
        train(config, tmp_path / method)
        with open(tmp_path / method / "eval.csv") as f:
            got[method] = [int(r["env_steps"]) for r in csv.DictReader(f)]
    for method, steps in got.items():
        first = 50 * 30 if method == "static" else 0  # the reward data's env steps
        due = [p for p in points if p > first]
        assert len(steps) == len(due), (method, steps)
        for p, s in zip(due, steps, strict=True):
            assert p <= s < p + 48, (method, p, s)  # the first whole batch at or past it
