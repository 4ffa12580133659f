"""Transfer through automaton transition values: distillation, the table file, the annealed
target, the transfer methods, ``rlaf transfer`` and ``rlaf validate-scoring``."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import rlaf_spec
from rlaf_learn.agents.q_learning import QConfig, QLearner, RewardTable, TransitionPrior
from rlaf_learn.cli import main
from rlaf_learn.cli import train as cli_train
from rlaf_learn.envs.registry import spec_path
from rlaf_learn.experiments.config import EvalConfig, TrainConfig
from rlaf_learn.experiments.stats import mann_whitney_u
from rlaf_learn.experiments.teacher import DistilSettings, load_teacher
from rlaf_learn.experiments.train import train
from rlaf_learn.experiments.validate_scoring import fisher_interval, pearson, ranks, spearman
from rlaf_learn.feedback.scoring import combined_scores, subtask_scores
from rlaf_learn.feedback.trajectories import Segments
from rlaf_learn.feedback.transition_values import (
    TransitionValues,
    distil,
    distil_steps,
    edge_values,
    for_dfa,
    letter_values,
    load_transition_values,
)
from rlaf_learn.tasks.product import TabularProduct
from rlaf_spec.errors import RlafError

DQ = "rlaf/DungeonQuest-v0"
IRON = "rlaf/IronSword-v0"


# ---- distillation

def test_distil_steps_gives_the_hand_computed_table() -> None:
    dfa = rlaf_spec.compile("seq(a, b)", props=["a", "b"])  # 0 -a-> 1 -b-> 2
    guards = {q: {g: d for d, g in dfa.successors(q).items()} for q in range(dfa.states)}
    assert guards[0] == {"!a": 0, "a": 1} and guards[1] == {"!b": 1, "b": 2}
    # (src, dst, teacher Q) of seven steps.
    steps = [(0, 0, 1.0), (0, 0, 3.0), (0, 1, 5.0), (1, 1, -2.0), (1, 1, 4.0), (1, 1, 1.0),
             (1, 2, 10.0)]
    tv = distil_steps(dfa, *zip(*steps, strict=True))
    assert (tv.value_of(0, "!a"), tv.count_of(0, "!a")) == (2.0, 2)
    assert (tv.value_of(0, "a"), tv.count_of(0, "a")) == (5.0, 1)
    assert (tv.value_of(1, "!b"), tv.count_of(1, "!b")) == (1.0, 3)
    assert (tv.value_of(1, "b"), tv.count_of(1, "b")) == (10.0, 1)
    assert math.isnan(tv.value_of(2, "true")) and tv.count_of(2, "true") == 0


def test_distil_reads_the_q_of_the_state_action_that_fired_each_edge(
        tabular: Callable[[str], TabularProduct]) -> None:
    p = tabular(DQ)
    n_q, n_a = p.n_dfa_states, p.n_actions
    q_table = np.arange(p.n_env_states * n_q * n_a, dtype=float).reshape(-1, n_a)
    # Find, on the map, a step from the start that reads no proposition, and one onto the key.
    s0, q0 = p.initial
    key = p.model.label_sets.index(frozenset({"key"}))
    key_cell = int(np.flatnonzero(p.label_ids == key)[0])
    before = next((s, a) for s in range(p.n_env_states) for a in range(n_a)
                  if p.env_next[s, a] == key_cell and p.label_ids[s] == p.label_ids[s0])
    s_b, a_b = before
    q_key = int(p.delta[q0, key])
    a_away = next(a for a in range(n_a) if p.label_ids[p.env_next[key_cell, a]] == 0)
    seg = Segments.from_states(p, [[s_b, key_cell, int(p.env_next[key_cell, a_away])]],
                               [[q0, q_key, q_key]], [[a_b, a_away]])
    tv = distil(p, q_table, seg)
    want_key = q_table[s_b * n_q + q0, a_b]
    want_loop = q_table[key_cell * n_q + q_key, a_away]
    assert tv.count[q0, q_key] == 1 and tv.value[q0, q_key] == want_key
    assert tv.count[q_key, q_key] == 1 and tv.value[q_key, q_key] == want_loop
    assert tv.count.sum() == 2


def test_unfired_entries_follow_the_fill_rules(tabular: Callable[[str], TabularProduct]) -> None:
    p = tabular(DQ)
    dfa = p.dfa  # 0 -shield-> 1, 0 -key-> 2, ..., 5 -dragon-> 6 (accepting)
    tv = distil_steps(dfa, [0, 0, 5, 5], [0, 2, 5, 6], [1.0, 4.0, 6.0, 9.0])
    v = edge_values(tv, p)
    assert v[0, 0] == 1.0 and v[0, 2] == 4.0 and v[0, 1] == 1.0  # unfired: the state's worst
    assert v[3, 3] == 1.0  # a state never visited: the table's worst
    assert (v[6] == 9.0).all()  # accepting: the best transition into acceptance
    lv = letter_values(tv, p)
    assert lv.shape == (dfa.states, len(p.model.label_sets))
    assert lv[0, p.model.label_sets.index(frozenset({"key"}))] == 4.0


# ---- the table file

def test_table_round_trips_and_survives_recompiling(tmp_path: Path,
                                                    tabular: Callable[[str], TabularProduct]
                                                    ) -> None:
    p = tabular(DQ)
    tv = distil_steps(p.dfa, [0, 0, 1], [0, 2, 3], [1.0, 2.0, 3.0], {"env": DQ})
    path = tv.save(tmp_path / "tv.json")
    data = json.loads(path.read_text())
    assert {"state": 0, "guard": "key", "dst": 2, "value": 2.0, "count": 1} in data["transitions"]
    again = rlaf_spec.loads_spec(Path(spec_path(DQ)).read_text()).dfa  # compiled afresh
    back = load_transition_values(path, again)
    np.testing.assert_array_equal(back.count, tv.count)
    np.testing.assert_array_equal(np.nan_to_num(back.value, nan=-7), np.nan_to_num(tv.value,
                                                                                   nan=-7))
    assert back.source == {"env": DQ}


def test_a_table_maps_onto_an_equivalent_dfa_over_a_larger_alphabet() -> None:
    # The student's spec declares a proposition the task never mentions: the same
    # language, another automaton (guards over a, b, c); the map follows the runs.
    teacher = rlaf_spec.compile("seq(a, b)", props=["a", "b"])
    tv = distil_steps(teacher, [0, 0, 1], [0, 1, 2], [2.0, 5.0, 7.0])
    student = rlaf_spec.compile("F(a & X F b)", props=["a", "b", "c"])
    assert student != teacher and student.equivalent(teacher)
    mapped = for_dfa(tv, student)
    q1 = student.step(student.initial, {"a", "c"})
    assert mapped.value[student.initial, q1] == 5.0
    assert mapped.value[q1, student.step(q1, {"b"})] == 7.0
    assert mapped.count.sum() == 3


def test_a_mismatched_dfa_is_refused_in_one_line(tmp_path: Path) -> None:
    tv = distil_steps(rlaf_spec.compile("seq(a, b)", props=["a", "b"]), [0], [1], [1.0])
    path = tv.save(tmp_path / "tv.json")
    other = rlaf_spec.compile("seq(b, a)", props=["a", "b"])
    with pytest.raises(RlafError, match="distilled for another task") as err:
        load_transition_values(path, other)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.update(format="nope"), "not a transition-value table"),
    (lambda d: d["transitions"][0].update(guard="a | b"), "is not the guard of an edge"),
    (lambda d: d["transitions"][0].update(state=9), "is not a state"),
    (lambda d: d["transitions"][1].update(value=None), "must be a finite number"),
    (lambda d: d.update(dfa={"states": "x"}), "is not a DFA"),
])
def test_a_damaged_table_is_refused_in_one_line(tmp_path: Path, edit: Callable[[dict], None],
                                                message: str) -> None:
    tv = distil_steps(rlaf_spec.compile("seq(a, b)", props=["a", "b"]), [0, 0], [0, 1],
                      [1.0, 2.0])
    data = tv.to_json()
    edit(data)
    path = tmp_path / "tv.json"
    path.write_text(json.dumps(data))
    with pytest.raises(RlafError, match=message) as err:
        load_transition_values(path)
    assert "\n" not in str(err.value)


# ---- the annealed target

def test_beta_anneals_as_rho_to_the_visits(tabular: Callable[[str], TabularProduct]) -> None:
    p = tabular(DQ)
    values = np.full((p.n_dfa_states, len(p.model.label_sets)), 5.0)
    prior = TransitionPrior.for_product(p, values, rho=0.5)
    pair = np.array([3])
    for n in range(4):
        assert prior.beta(pair)[0] == 0.5 ** n
        assert prior.blend(pair, np.array([1.0]))[0] == 0.5 ** n * 5.0 + (1 - 0.5 ** n) * 1.0
    # Repeats within one batch all see the count before the batch, and all count.
    twice = np.array([3, 3])
    np.testing.assert_array_equal(prior.beta(twice), [0.5 ** 4] * 2)
    prior.blend(twice, np.zeros(2))
    assert prior.beta(pair)[0] == 0.5 ** 6
    # The key is the DFA state and the label of the state reached.
    s, q, a = 3, 1, 2
    flat = (s * p.n_dfa_states + q) * p.n_actions + a
    l2 = p.label_ids[p.env_next[s, a]]
    assert prior.key[flat] == q * len(p.model.label_sets) + l2


def test_the_learner_uses_the_annealed_target(tabular: Callable[[str], TabularProduct]) -> None:
    p = tabular(DQ)
    values = np.random.default_rng(0).normal(size=(p.n_dfa_states, len(p.model.label_sets)))
    prior = TransitionPrior.for_product(p, values, rho=0.9)
    reward = np.full((p.n_env_states * p.n_dfa_states, p.n_actions), -1.0)
    table = RewardTable(reward, np.zeros(reward.shape[0]), prior)
    learner = QLearner(p, QConfig(n_envs=1, lr=1.0, gamma=0.5), table)
    pair = np.array([(p.flat_index(*p.initial)) * p.n_actions + 1])
    learner._update(pair)  # first visit: beta = 1, the teacher's value
    k = prior.key[pair[0]]
    assert learner.q.reshape(-1)[pair[0]] == values.reshape(-1)[k]
    assert prior.count[k] == 1
    before = learner.q.reshape(-1)[pair[0]]
    nxt = learner.q[p.flat_next.reshape(-1)[pair[0]]].max()
    learner._update(pair)  # second: beta = 0.9
    want = 0.9 * values.reshape(-1)[k] + 0.1 * (-1.0 + 0.5 * nxt)
    assert learner.q.reshape(-1)[pair[0]] == pytest.approx(want)
    assert before != want


# ---- the combined score

def test_combined_score_adds_the_weighted_transition_values(
        tabular: Callable[[str], TabularProduct]) -> None:
    from rlaf_learn.feedback.scoring import ScoreWeights
    from rlaf_learn.feedback.trajectories import rollout_segments

    p = tabular(DQ)
    seg = rollout_segments(p, 50, 20, np.random.default_rng(1))
    q_dfa = np.random.default_rng(2).uniform(size=(p.n_dfa_states, len(p.model.label_sets)))
    by_hand = np.array([sum(q_dfa[seg.dfa_states[i, t], seg.label_ids[i, t + 1]]
                            for t in range(seg.length)) for i in range(seg.n)])
    absolute = ScoreWeights(w_q=0.5, relative=False)
    np.testing.assert_allclose(combined_scores(p, seg, q_dfa, absolute),
                               subtask_scores(p, seg, absolute) + 0.5 * by_hand)
    # Relative (the default): minus T times the value of the start state's self-loop.
    stay = [max(q_dfa[q, lab] for lab in range(q_dfa.shape[1]) if p.delta[q, lab] == q)
            for q in range(p.n_dfa_states)]
    relative = ScoreWeights(w_q=0.5)
    start = seg.dfa_states[:, 0]
    np.testing.assert_allclose(combined_scores(p, seg, q_dfa, relative),
                               subtask_scores(p, seg, relative)
                               + 0.5 * (by_hand - seg.length * np.array(stay)[start]))


# ---- statistics of the validation study (scipy is not installed: values by hand, the
#      same scipy.stats.pearsonr / spearmanr / mannwhitneyu give)

def test_validation_statistics_on_fixed_data() -> None:
    x, y = [1, 2, 3, 4, 5], [2, 1, 4, 3, 5]
    assert pearson(x, y) == pytest.approx(0.8)  # sum dx dy 8 / sqrt(10 * 10)
    assert spearman(x, y) == pytest.approx(0.8)
    assert ranks([1, 2, 2, 3]).tolist() == [1.0, 2.5, 2.5, 4.0]
    assert spearman([1, 2, 2, 3], [1, 2, 3, 4]) == pytest.approx(3 / math.sqrt(10))
    assert spearman([1, 2, 3], [1, 4, 9]) == pytest.approx(1.0)  # monotone, not linear
    assert pearson([1, 2, 3], [1, 4, 9]) == pytest.approx(0.9897433186107869)
    assert math.isnan(pearson([1, 1, 1], [1, 2, 3]))
    assert mann_whitney_u([1, 2, 3], [4, 5, 6]) == (0.0, 0.1)  # exact, two-sided
    lo, hi = fisher_interval(0.8, 28)  # z = atanh(0.8) +- 1.96 / 5
    assert (lo, hi) == pytest.approx((math.tanh(math.atanh(0.8) - 0.3919928),
                                      math.tanh(math.atanh(0.8) + 0.3919928)))


# ---- methods and commands

@pytest.fixture(scope="module")
def teacher_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("teacher") / "run"
    train(TrainConfig(env=DQ, method="crm", steps=60_000,
                      agent=QConfig(epsilon_decay_steps=40_000)), out)
    return out


def test_load_teacher_reads_the_q_table(teacher_run: Path) -> None:
    t = load_teacher(teacher_run)
    assert t.config.method == "crm" and t.q.shape == (t.product.n_env_states
                                                      * t.product.n_dfa_states, 4)
    assert np.abs(t.q).max() > 0


def _tiny_student(method: str) -> list[str]:
    return ["--student", DQ, "--method", method, "--steps", "20000", "--envs", "16",
            "--eval-every", "2048", "--segments", "300", "--experience-rollouts", "100"]


def test_transfer_writes_the_table_and_the_student_run(tmp_path: Path, teacher_run: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    out = tmp_path / "tx"
    assert main(["transfer", "--teacher-run", str(teacher_run), *_tiny_student("static-pref"),
                 "--out", str(out)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["transition_values"] == str(out / "transition_values.json")
    tv = TransitionValues.from_json(json.loads((out / "transition_values.json").read_text()))
    assert tv.count.sum() > 0 and tv.source["method"] == "crm"
    config = json.loads((out / "student" / "config.json").read_text())
    assert config["method"] == "static-pref"
    assert config["settings"]["transition_values"] == str((out / "transition_values.json")
                                                          .resolve())
    for name in ("metrics.csv", "eval.csv", "summary.json"):
        assert (out / "student" / name).is_file()


def test_a_pref_plan_transfer_resumes_exactly(tmp_path: Path, teacher_run: Path,
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["transfer", "--teacher-run", str(teacher_run), *_tiny_student("static-pref-plan")]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert main([*argv, "--out", str(whole)]) == 0
    calls = [0]

    def stop_on_third(self: object) -> bool:
        calls[0] += 1
        return calls[0] == 3

    monkeypatch.setattr(cli_train.StopFlag, "__call__", stop_on_third)
    assert main([*argv, "--out", str(cut)]) == 130
    assert "run the same `rlaf transfer` command" in capsys.readouterr().err
    monkeypatch.undo()
    assert main([*argv, "--out", str(cut)]) == 0
    assert ((cut / "student" / "metrics.csv").read_bytes()
            == (whole / "student" / "metrics.csv").read_bytes())


def test_every_transfer_method_trains(tmp_path: Path, teacher_run: Path) -> None:
    from rlaf_learn.experiments.teacher import distil_teacher
    from rlaf_learn.methods.transfer import TRANSFER_METHODS

    path = distil_teacher(load_teacher(teacher_run), DistilSettings(100), 0).save(
        tmp_path / "tv.json")
    for method in TRANSFER_METHODS:
        kind_settings = TrainConfig(env=DQ, method=method).method_settings
        fields = {"transition_values": str(path)}
        if hasattr(kind_settings, "n_segments"):
            fields["n_segments"] = 300
        if hasattr(kind_settings, "round_segments"):
            fields.update(round_segments=50, round_steps=4096)
        from dataclasses import replace

        cfg = TrainConfig(env=DQ, method=method, steps=30_000, settings=replace(
            kind_settings, **fields), agent=QConfig(n_envs=16),
            evaluation=EvalConfig(eval_every=4096, final_eval_episodes=5))
        summary = train(cfg, tmp_path / method)
        assert summary["method"] == method and summary["env_steps"] >= 30_000


def test_validate_scoring_writes_the_report(tmp_path: Path, teacher_run: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "val"
    assert main(["validate-scoring", "--env", DQ, "--out", str(out), "--teacher-run",
                 str(teacher_run), "--n-trajectories", "24", "--future-rollouts", "4",
                 "--experience-rollouts", "100"]) == 0
    printed = json.loads(capsys.readouterr().out)
    results = json.loads((out / "results.json").read_text())
    tv = results["scores"]["transition_value_score"]
    assert printed["pearson_true_return"] == tv["pearson_true_return"]
    with (out / "trajectories.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 24
    col = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    assert tv["pearson_true_return"] == pytest.approx(
        pearson(col["transition_value_score"], col["true_return"]), abs=1e-4)
    assert tv["spearman_subgoals"] == pytest.approx(
        spearman(col["transition_value_score"], col["subgoals"]), abs=1e-4)
    report = (out / "report.md").read_text()
    assert "| Pearson r, score vs true return |" in report and "0.87" in report
    for name in ("scatter.png", "scatter.svg", "transition_values.json"):
        assert (out / name).is_file()


@pytest.mark.parametrize(("argv", "message"), [
    (["validate-scoring", "--env", DQ], "needs --env ENV_ID and --out DIR"),
    (["validate-scoring", "--env", "rlaf/DungeonQuestContinuous-v0", "--out", "x"],
     "continuous"),
    (["validate-scoring", "--env", DQ, "--out", "x", "--n-trajectories", "2"],
     "n_trajectories=2 (--n-trajectories) must be in"),
    (["validate-scoring", "--env", DQ, "--out", "x", "--teacher-run", "nowhere"],
     "teacher run nowhere is not a folder"),
    (["transfer", "--student", DQ, "--method", "crm", "--out", "x", "--teacher", DQ],
     "`rlaf transfer` trains a transfer method"),
    (["transfer", "--student", DQ, "--method", "static-pref", "--out", "x"],
     "needs --teacher (or --teacher-run)"),
    (["transfer", "--student", DQ, "--method", "static-pref", "--out", "x", "--teacher", DQ,
      "--transition-values", "t.json"], "distils the teacher's table itself"),
    (["transfer", "--student", DQ, "--method", "static-pref", "--out", "x", "--teacher", DQ,
      "--teacher-steps", "-5"], "--teacher-steps -5 must be in"),
    (["transfer", "--student", DQ, "--method", "static-pref", "--out", "x", "--teacher", DQ,
      "--teacher-method", "nope"], "the teacher (--teacher-method): unknown method 'nope'"),
    (["train", "--env", DQ, "--method", "static-pref", "--out", "x"],
     "needs the teacher's table: --transition-values FILE"),
    (["train", "--env", DQ, "--method", "dynamic-pref-plan", "--rho", "1.5",
      "--transition-values", "t.json", "--out", "x"], "rho=1.5 (--rho) must be in [0, 1)"),
])
def test_cli_errors_are_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str], argv: list[str],
                                        message: str) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_teacher_of_another_task_is_refused(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    iron = tmp_path / "iron"
    train(TrainConfig(env=IRON, method="crm", steps=20_000), iron)
    assert main(["transfer", "--teacher-run", str(iron), *_tiny_student("static-pref"),
                 "--out", str(tmp_path / "tx")]) == 2
    err = capsys.readouterr().err
    assert "distilled for another task" in err and err.count("\n") == 1


def test_online_pref_ranks_windows_by_the_combined_score(tmp_path: Path,
                                                         tabular: Callable[[str], TabularProduct]
                                                         ) -> None:
    from rlaf_learn.feedback.trajectories import rollout_segments
    from rlaf_learn.methods.transfer import OnlinePref, OnlinePrefSettings

    p = tabular(DQ)
    tv = distil_steps(p.dfa, [0, 0, 2, 5], [0, 2, 2, 6], [-9.0, -7.0, -6.0, -1.0])
    path = tv.save(tmp_path / "tv.json")
    seg = rollout_segments(p, 40, 10, np.random.default_rng(3))
    scores = {}
    for w_q in (0.0, 2.0):
        m = OnlinePref(p, OnlinePrefSettings(transition_values=str(path), w_q=w_q), gamma=0.99,
                       seed=0)
        scores[w_q] = m.window_scores(seg.states, seg.dfa_states)
    np.testing.assert_allclose(scores[0.0], subtask_scores(p, seg))
    from rlaf_learn.feedback.scoring import ScoreWeights

    np.testing.assert_allclose(scores[2.0], combined_scores(p, seg, m.q_dfa,
                                                            ScoreWeights(w_q=2.0)))
    assert m.q_dfa.min() == 0.0 and m.q_dfa.max() == 1.0  # the values mapped onto [0, 1]
