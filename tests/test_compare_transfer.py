"""Transfer grids in ``rlaf compare``: students get a teacher, each teacher is trained once
into the comparison folder and distilled there, and the student runs exactly what
``rlaf train`` runs with that table; the transfer study's pair tests; the shared checks
of the transfer settings."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rlaf_learn.cli import main
from rlaf_learn.cli.transfer_report import main as transfer_report_main
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.grid import Job, grid, job_key, teacher_job
from rlaf_learn.experiments.report import HEADLINE, Row
from rlaf_learn.experiments.stats import holm, interval, mann_whitney_u
from rlaf_learn.experiments.teacher import teacher_env
from rlaf_learn.experiments.transfer_report import transfer_markdown, transfer_tests
from rlaf_learn.feedback.transition_values import TransitionValues
from rlaf_learn.methods import METHODS
from rlaf_learn.methods.online import OnlineSettings
from rlaf_learn.methods.rlaf import DynamicSettings, StaticSettings
from rlaf_learn.methods.transfer import TRANSFER_METHODS, PlanFields
from rlaf_learn.settings import SettingError
from rlaf_spec.errors import RlafError

DQ, DQS = "rlaf/DungeonQuest-v0", "rlaf/DungeonQuestStudent-v0"


def test_every_student_env_has_its_small_grid_as_teacher_env() -> None:
    for name in ("IronSword", "DungeonQuest", "BlindCraftsman", "BuildingBridge"):
        assert teacher_env(f"rlaf/{name}Student-v0") == f"rlaf/{name}-v0"
    with pytest.raises(RlafError, match="not a student env"):
        teacher_env(DQ)


def test_grid_gives_transfer_jobs_their_teacher() -> None:
    jobs = grid(TrainConfig(DQS), methods=["online-pref", "online"], seeds=2)
    pref = [j for j in jobs if j.method == "online-pref"]
    assert [(j.teacher.env, j.teacher.method, j.teacher.seed) for j in pref if j.teacher] == \
        [(DQ, "static", 0), (DQ, "static", 1)]
    assert all(j.teacher is None for j in jobs if j.method == "online")
    [own] = grid(TrainConfig(DQS), methods=["static-pref-plan"], seeds=[3],
                 teacher_method="crm", teacher_steps=5000)
    assert own.teacher == TrainConfig(DQ, method="crm", seed=3, steps=5000)
    assert teacher_job(own) == Job(own.teacher, distil=True)
    assert Job.from_json(json.loads(json.dumps(own.to_json()))).to_json() == own.to_json()
    # A table given by hand needs no teacher; a transfer method on a small grid has none.
    settings = METHODS["online-pref"].Settings(transition_values="t.json")
    [given] = grid(TrainConfig(DQS), methods=["online-pref"], seeds=1,
                   settings={"online-pref": settings})
    assert given.teacher is None
    with pytest.raises(RlafError, match="DungeonQuest-v0 is not a student env"):
        grid(TrainConfig(DQ), methods=["online-pref"], seeds=1)


def test_a_students_key_holds_its_teacher_not_the_tables_path() -> None:
    [job] = grid(TrainConfig(DQS), methods=["online-pref"], seeds=1)
    key = job_key(job)
    assert key["teacher"]["env"] == DQ and "transition_values" not in key["settings"]
    placed = dataclasses.replace(job, config=dataclasses.replace(
        job.config, settings=job.config.method_settings.__class__(transition_values="/a/t.json")))
    assert job_key(placed) == key
    assert job_key(dataclasses.replace(job, teacher=dataclasses.replace(job.teacher, seed=7))) \
        != key


def _compare(out: Path, *extra: str) -> list[str]:
    return ["compare", "--env", DQS, "--methods", "online-pref,online", "--seeds", "1",
            "--steps", "20000", "--envs", "16", "--eval-every", "2048", "--workers", "1",
            "--no-plots", "--out", str(out), *extra]


def test_compare_trains_the_teacher_once_and_the_student_with_its_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    assert main(_compare(out, "--teacher-steps", "100000")) == 0
    assert "teacher rlaf_DungeonQuest-v0/static/seed0 done" in capsys.readouterr().err
    teacher = out / "teachers" / "rlaf_DungeonQuest-v0" / "static" / "seed0"
    table = teacher / "transition_values.json"
    assert json.loads((teacher / "job.json").read_text())["distil"] is True
    student = out / "rlaf_DungeonQuestStudent-v0" / "online-pref" / "seed0"
    config = json.loads((student / "config.json").read_text())
    assert config["settings"]["transition_values"] == str(table.resolve())
    assert json.loads((student / "job.json").read_text())["teacher"]["steps"] == 100_000
    assert "`online-pref`" in (out / "report.md").read_text()

    # The student is what `rlaf train` computes with that table, from its own config.json
    # and from the flags.
    for i, argv in enumerate((["--config", str(student / "config.json")],
                              ["--env", DQS, "--method", "online-pref", "--transition-values",
                               str(table), "--steps", "20000", "--envs", "16", "--eval-every",
                               "2048"])):
        alone = tmp_path / f"alone{i}"
        assert main(["train", *argv, "--out", str(alone)]) == 0
        assert (alone / "metrics.csv").read_bytes() == (student / "metrics.csv").read_bytes()

    # The teacher and its table are those `rlaf transfer` trains and distils.
    tx = tmp_path / "tx"
    assert main(["transfer", "--teacher", DQ, "--teacher-steps", "100000", "--student", DQS,
                 "--method", "online-pref", "--steps", "20000", "--envs", "16",
                 "--eval-every", "2048", "--out", str(tx)]) == 0
    ours, theirs = (TransitionValues.from_json(json.loads(p.read_text()))
                    for p in (table, tx / "transition_values.json"))
    assert np.array_equal(ours.value, theirs.value, equal_nan=True)
    assert np.array_equal(ours.count, theirs.count) and ours.count.sum() > 0
    capsys.readouterr()

    # Rerun: nothing to do; another teacher budget is another grid.
    assert main(_compare(out, "--teacher-steps", "100000")) == 0
    assert "0 jobs run, 2 already finished, 0 failed" in capsys.readouterr().err
    assert main(_compare(out, "--teacher-steps", "110000")) == 2
    err = capsys.readouterr().err
    assert "teacher.steps is 100000 there, 110000 in this grid" in err and err.count("\n") == 1


def test_a_failed_teacher_fails_its_students_only(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    assert main(_compare(out, "--teacher-steps", "1000")) == 1
    err = capsys.readouterr().err
    assert "teacher rlaf_DungeonQuest-v0/static/seed0 failed: --steps 1000 is too small" in err
    assert "failed rlaf_DungeonQuestStudent-v0/online-pref/seed0: its teacher " \
           "teachers/rlaf_DungeonQuest-v0/static/seed0 failed" in err
    assert "1 jobs run, 0 already finished, 1 failed" in err
    assert (out / "failed" / "rlaf_DungeonQuestStudent-v0__online-pref__seed0.txt").is_file()


@pytest.mark.parametrize("argv, message", [
    (["--methods", "online", "--teacher-method", "crm"],
     "--teacher-method and --teacher-steps train the teachers of transfer methods"),
    (["--methods", "online-pref", "--teacher-steps", "0"], "--teacher-steps 0 must be in"),
    (["--methods", "online-pref", "--teacher-method", "nope"],
     "the teacher (--teacher-method): unknown method 'nope'"),
    (["--env", DQ, "--methods", "online-pref"], "rlaf/DungeonQuest-v0 is not a student env"),
])
def test_compare_transfer_errors_are_one_line(tmp_path: Path, argv: list[str], message: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--env", DQS, "--seeds", "1", "--out", str(tmp_path / "c"),
                 *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("method", TRANSFER_METHODS)
def test_every_transfer_settings_class_runs_its_methods_checks_and_its_own(method: str) -> None:
    cls = METHODS[method].Settings
    base = next(b for b in (StaticSettings, DynamicSettings, OnlineSettings) if issubclass(cls, b))
    # The RLAF method's own check, as the RLAF method's settings give it.
    bad = {StaticSettings: {"segment_length": 0}, DynamicSettings: {"round_length": 0},
           OnlineSettings: {"window": 0}}[base]
    with pytest.raises(SettingError) as want:
        base(**bad)
    with pytest.raises(SettingError) as got:
        cls(**bad)
    assert str(got.value) == str(want.value)
    with pytest.raises(SettingError, match=r"--w-q"):
        cls(w_q=-1.0)
    if issubclass(cls, PlanFields):
        with pytest.raises(SettingError, match=r"--rho"):
            cls(rho=1.0)
    else:
        assert "rho" not in {f.name for f in dataclasses.fields(cls)}


def _row(env: str, method: str, steps: list[float]) -> Row:
    return Row(env, method, tuple(range(len(steps))), 10**6, 0, 0, 10,
               {HEADLINE: interval(steps)}, len(steps), {HEADLINE: tuple(steps)})


def test_transfer_tests_pair_each_method_with_its_own_and_correct_within_the_env() -> None:
    fast, slow, same = [1.0, 2, 3, 4, 5, 6], [11.0, 12, 13, 14, 15, 16], [1.5, 2.5, 3.5, 4, 5, 6]
    rows = [_row("a", "static", fast), _row("a", "static-pref-plan", same),
            _row("a", "online", fast), _row("a", "online-pref", slow),
            _row("a", "online-pref-plan", fast), _row("b", "dynamic", slow),
            _row("b", "dynamic-pref-plan", fast), _row("b", "crm", fast)]
    tests = transfer_tests(rows)
    assert [(t.env, t.method, t.base) for t in tests] == [
        ("a", "static-pref-plan", "static"), ("a", "online-pref-plan", "online"),
        ("a", "online-pref", "online"), ("b", "dynamic-pref-plan", "dynamic")]
    raw = [mann_whitney_u(same, fast)[1], mann_whitney_u(fast, fast)[1],
           mann_whitney_u(slow, fast)[1]]
    assert [t.p for t in tests[:3]] == raw and [t.p_holm for t in tests[:3]] == holm(raw)
    assert [t.verdict for t in tests] == ["n.s.", "n.s.", "more", "fewer"]
    assert tests[2].ratio == pytest.approx(13.5 / 3.5)
    text = "\n".join(transfer_markdown(rows))
    assert "| `dynamic` | 1/1 | 0/1 | - | - |" in text
    assert "| `online` | 0/1 | 0/1 | 0/1 | 1/1 |" in text


def test_transfer_report_without_runs_is_one_line(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert transfer_report_main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds no finished runs of a transfer method" in err and err.count("\n") == 1
