"""A user's env: the Task API, the tabular route by enumeration, labeller errors, resume.

Mirrors ``rlaf_learn/tasks/task.py`` and ``rlaf_learn/tasks/enumerate.py``; the
CLI runs are the commands of docs/your-environment.md with tiny budgets.
"""

from __future__ import annotations

import json
import logging
import sys
import textwrap
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import rlaf_learn
import rlaf_learn.cli.train as cli_train
import rlaf_spec
from rlaf_learn.agents.q_learning import QConfig, QLearner, RewardTable, optimal_q
from rlaf_learn.cli import main
from rlaf_learn.envs.base import TabularModel
from rlaf_learn.tasks.product import ProductWrapper, TabularProduct
from rlaf_learn.tasks.solve import optimal_steps, success_probability
from rlaf_learn.tasks.task import TASKS, Task, register_task
from rlaf_spec.errors import RlafError


class Corridor(gym.Env[Any, int]):
    """Cells 0..4, start 1; action 0 left, 1 right, 2 stay; cell 4 ends the episode."""

    def __init__(self, box: bool = False) -> None:
        self.box = box
        self.observation_space = (spaces.Box(0.0, 4.0, (1,), np.float32) if box
                                  else spaces.Discrete(5))
        self.action_space = spaces.Discrete(3)
        self.pos = 1

    def _obs(self) -> Any:
        return np.array([self.pos], np.float32) if self.box else self.pos

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.pos = 1
        return self._obs(), {}

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self.pos = min(4, max(0, self.pos + (-1, 1, 0)[int(action)]))
        return self._obs(), 0.0, self.pos == 4, False, {}


def corridor_labels(env: Any, obs: Any, info: dict[str, Any]) -> set[str]:
    return {0: {"a"}, 4: {"b"}}.get(env.pos, set())


def _same_model(a: TabularModel, b: TabularModel) -> None:
    assert a.props == b.props and a.initial == b.initial
    np.testing.assert_array_equal(a.transitions, b.transitions)
    assert [a.labels(s) for s in range(a.n_states)] == [b.labels(s) for s in range(b.n_states)]
    np.testing.assert_array_equal(a.valid_states, b.valid_states)
    for p in a.props:
        np.testing.assert_array_equal(a.distances[p], b.distances[p])


def test_enumerated_model_equals_hand_built() -> None:
    task = Task(env=Corridor, labeller=corridor_labels, spec="seq(a, b)", max_episode_steps=20)
    model = task.tabular_model()
    # By hand: left, right, stay clipped to 0..4; cell 4 terminal, so it loops on every action.
    hand = TabularModel.build(
        ("a", "b"),
        np.array([[0, 1, 0], [0, 2, 1], [1, 3, 2], [2, 4, 3], [4, 4, 4]]),
        [frozenset({"a"}), frozenset(), frozenset(), frozenset(), frozenset({"b"})],
        1, np.eye(5))
    _same_model(model, hand)
    assert not model.stochastic
    assert optimal_steps(task.tabular_product()) == 5  # 1 -> 0 (a), then 0 -> 4 (b)


def test_state_key_numbers_states_in_the_order_found() -> None:
    task = Task(env=Corridor, env_kwargs={"box": True}, labeller=corridor_labels,
                spec="seq(a, b)", state_key=lambda env: env.pos, max_episode_steps=20)
    model = task.tabular_model()
    # Breadth-first from cell 1 over actions left, right, stay: 1, 0, 2, 3, 4.
    order = [1, 0, 2, 3, 4]
    cell_next = {0: [0, 1, 0], 1: [0, 2, 1], 2: [1, 3, 2], 3: [2, 4, 3], 4: [4, 4, 4]}
    hand = TabularModel.build(
        ("a", "b"),
        np.array([[order.index(c) for c in cell_next[cell]] for cell in order]),
        [frozenset(corridor_labels(type("E", (), {"pos": c})(), None, {})) for c in order],
        0, np.eye(5))
    _same_model(model, hand)


def test_slippery_lake_keeps_the_probabilities_of_its_table() -> None:
    task = Task(env="FrozenLake-v1", labeller=lambda env, obs, info: set(), spec="F goal")
    model = task.tabular_model()
    lake = gym.make("FrozenLake-v1").unwrapped
    assert model.stochastic and model.probs is not None
    for s in range(16):
        for a in range(4):
            want: dict[int, float] = {}
            for prob, s2, _, _ in lake.P[s][a]:  # type: ignore[attr-defined]
                want[s2] = want.get(s2, 0.0) + prob
            if lake.desc.flat[s] in b"GH":  # type: ignore[attr-defined]
                want = {s: 1.0}  # terminal: absorbing
            got: dict[int, float] = {}
            for s2, p in zip(model.transitions[s, a], model.probs[s, a], strict=True):
                got[int(s2)] = got.get(int(s2), 0.0) + float(p)
            assert {k: v for k, v in got.items() if v > 0} == pytest.approx(want), (s, a)


class Coin(gym.Env[int, int]):
    """A stochastic env without a P table: action 0 flips a coin between cells 1 and 2."""

    observation_space = spaces.Discrete(3)
    action_space = spaces.Discrete(1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        return int(1 + self.np_random.integers(2)), 0.0, True, False, {}


def test_stochastic_env_without_a_table_is_refused() -> None:
    task = Task(env=Coin, labeller=lambda env, obs, info: set(), spec="F a",
                max_episode_steps=5)
    with pytest.raises(RlafError, match="is stochastic.*no transition table P"):
        task.tabular_model()


def test_success_probability_of_a_slippery_lake_matches_rollouts() -> None:
    task = Task(env="FrozenLake-v1", labeller=_lake_labels, spec="F goal")
    product = task.tabular_product()
    q = optimal_q(product, RewardTable.ending(product.flat_reward), 0.99)
    exact = success_probability(product, 100, q)
    best = success_probability(product, 100)
    assert 0 < exact <= best < 1
    # The same greedy policy, rolled out in gymnasium's own env.
    env = gym.make("FrozenLake-v1")
    n_q = product.n_dfa_states
    wins = 0
    for ep in range(2000):
        obs, _ = env.reset(seed=ep)
        for _ in range(100):
            p = product.flat_index(int(obs), int(product.delta[product.dfa.initial, 0]))
            obs, _, term, trunc, _ = env.step(int(q[p].argmax()))
            if obs == 15:
                wins += 1
            if term or trunc:
                break
    assert n_q == 2 and abs(wins / 2000 - exact) < 0.035


def _lake_labels(env: Any, obs: Any, info: dict[str, Any]) -> set[str]:
    return {"goal"} if env.desc.flat[obs] == b"G" else set()


def test_q_learning_reaches_the_known_optimum_of_a_slippery_lake() -> None:
    task = Task(env="FrozenLake-v1", labeller=_lake_labels, spec="F goal")
    product = task.tabular_product()
    table = RewardTable.ending(product.flat_reward)
    target = success_probability(product, 100, optimal_q(product, table, 0.99))
    agent = QLearner(product, QConfig(lr=0.1, epsilon_decay_steps=100_000), table)
    agent.run(400_000, np.random.default_rng(0))
    assert success_probability(product, 100, agent.q) == pytest.approx(target, abs=0.02)


def test_text_part_is_dropped_with_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    class Mission(Corridor):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = spaces.Dict(
                {"pos": spaces.Discrete(5), "mission": spaces.Text(30)})

        def _obs(self) -> Any:
            return {"pos": self.pos, "mission": "reach the end"}

    with caplog.at_level(logging.WARNING, logger="rlaf_learn"):
        env = ProductWrapper(Mission(), rlaf_spec.compile("F b"),
                             lambda obs, info: {"b"} if obs["pos"] == 4 else set())
        obs, _ = env.reset(seed=0)
        obs, *_ = env.step(1)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "mission (Text)" in warnings[0]
    assert env.observation_space.shape == (5 + 2,) and obs[2] == 1.0  # pos 2, then DFA one-hot


def test_product_env_of_a_task_checks_its_labeller() -> None:
    task = Task(env="FrozenLake-v1", labeller=lambda env, obs, info: ["goal"], spec="F goal")
    env = task.product_env()
    with pytest.raises(RlafError, match="returned \\['goal'\\] \\(of type list\\)"):
        env.reset(seed=0)


# ---- the command line, as docs/your-environment.md runs it

LABELS = '''
def label(env, obs, info):
    cell = env.desc.flat[obs]
    return {"goal"} if cell == b"G" else ({"gift"} if obs == 3 else set())

def cliff(env, obs, info):
    return {"flag"} if obs == 0 else ({"goal"} if obs == 47 else set())

def as_list(env, obs, info):
    return ["goal"]

def not_strings(env, obs, info):
    return {15}

def misspelt(env, obs, info):
    return {"gaol"} if obs == 15 else set()

def never_gift(env, obs, info):
    return {"goal"} if obs == 15 else set()

def broken(env, obs, info):
    return 1 / 0

def negative(env, prop):
    return -1.0

NOT_CALLABLE = 3
'''


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty folder with a labeller module and two specs, as the current folder."""
    (tmp_path / "my_labels.py").write_text(textwrap.dedent(LABELS))
    (tmp_path / "gift.ltl").write_text("task frozen_gift\nprops gift, goal\n"
                                       "exclusive gift, goal\nformula seq(gift, goal)\n")
    (tmp_path / "flag.ltl").write_text("task cliff_flag\nprops flag, goal\n"
                                       "exclusive flag, goal\nformula seq(flag, goal)\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "my_labels", raising=False)
    return tmp_path


LAKE = ["--env", "FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--spec",
        "gift.ltl"]
CLIFF = ["--env", "CliffWalking-v1", "--labeller", "my_labels:cliff", "--spec", "flag.ltl",
         "--max-episode-steps", "200"]


@pytest.mark.parametrize(("labeller", "message"), [
    ("nowhere:label", "no module named 'nowhere'"),
    ("my_labels", "expected package.module:function"),
    ("my_labels:lable", "my_labels has no 'lable'; did you mean my_labels:label?"),
    ("my_labels:NOT_CALLABLE", "NOT_CALLABLE is of type int, not a function"),
    ("my_labels:as_list", "returned ['goal'] (of type list); it must return a set"),
    ("my_labels:not_strings", "returned 15 (of type int) in its set"),
    ("my_labels:misspelt", "returned 'gaol', which the spec does not declare (it declares "
                           "gift, goal); did you mean 'goal'?"),
    ("my_labels:broken", "raised ZeroDivisionError"),
])
def test_labeller_errors_are_one_line(folder: Path, capsys: pytest.CaptureFixture[str],
                                      labeller: str, message: str) -> None:
    assert main(["train", *LAKE, "--labeller", labeller, "--out", "run"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rlaf: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not (folder / "run" / "config.json").exists()


def test_a_proposition_never_labelled_is_a_warning(folder: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "FrozenLake-v1", *LAKE[2:], "--labeller", "my_labels:never_gift"]) == 1
    err = capsys.readouterr().err
    assert "warning: labeller my_labels:never_gift never made gift true in any of the 16 " \
           "reachable states" in err


def test_no_tabular_model_points_to_the_neural_route(folder: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--env", "CartPole-v1", "--labeller", "my_labels:label", "--spec",
                 "gift.ltl", "--method", "static-pref", "--out", "run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ("--method static-pref runs on the tabular route only "
                                      "(it needs the product's tables); with --agent dqn") in err


def test_lake_and_cliff_train_to_the_product_optimum(folder: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solve", "FrozenLake-v1", *LAKE[2:], "--labeller", "my_labels:label",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["optimal_steps"] == 8
    assert main(["solve", "CliffWalking-v1", *CLIFF[2:], "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["optimal_steps"] == 17
    for name, args, optimum in (("lake", [*LAKE, "--labeller", "my_labels:label"], 8),
                                ("cliff", CLIFF, 17)):
        assert main(["train", *args, "--method", "crm", "--steps", "60000", "--out",
                     name]) == 0
        s = json.loads((folder / name / "summary.json").read_text())
        assert s["optimal_steps"] == optimum
        assert s["success_rate"] == 1.0 and s["mean_length"] == optimum


def test_config_reruns_and_resume_equals_uninterrupted(
        folder: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [*CLIFF, "--method", "crm", "--steps", "40000", "--envs", "16", "--eval-every",
            "4096"]
    assert main(["train", *args, "--out", "whole"]) == 0
    config = json.loads((folder / "whole" / "config.json").read_text())
    assert config["labeller"] == "my_labels:cliff" and config["env"] == "CliffWalking-v1"
    assert main(["train", "--config", "whole/config.json", "--out", "again"]) == 0
    assert (folder / "again" / "metrics.csv").read_bytes() == \
        (folder / "whole" / "metrics.csv").read_bytes()
    calls = [0]

    def stop_on_third(self: object) -> bool:
        calls[0] += 1
        return calls[0] == 3

    with monkeypatch.context() as patch:
        patch.setattr(cli_train.StopFlag, "__call__", stop_on_third)
        assert main(["train", *args, "--out", "cut"]) == 130
    assert not (folder / "cut" / "summary.json").exists()
    monkeypatch.delitem(sys.modules, "my_labels")  # a fresh process would import it again
    assert main(["train", "--resume", "cut"]) == 0
    assert (folder / "cut" / "metrics.csv").read_bytes() == \
        (folder / "whole" / "metrics.csv").read_bytes()


def test_stochastic_lake_refuses_online_and_trains_crm(
        folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lake = ["--env", "FrozenLake-v1", "--labeller", "my_labels:label", "--spec", "gift.ltl"]
    assert main(["train", *lake, "--method", "online", "--out", "o"]) == 2
    assert "stochastic and --method online needs a deterministic model" in \
        capsys.readouterr().err
    assert main(["solve", "FrozenLake-v1", *lake[2:], "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)
    assert solved["stochastic"] and 0 < solved["known_reward_success_probability"] \
        <= solved["max_success_probability"] < 1


def test_flags_of_a_user_env_are_refused_for_rlaf_envs(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["train", "--env", "rlaf/IronSword-v0", "--labeller", "x:y", "--out",
                 str(tmp_path / "r")]) == 2
    assert "--labeller is for your own env" in capsys.readouterr().err


def test_registered_task_trains_from_python(tmp_path: Path) -> None:
    try:
        register_task("corridor", env=Corridor, labeller=corridor_labels, spec="seq(a, b)",
                      max_episode_steps=20)
        config = rlaf_learn.TrainConfig(env="corridor", method="crm", steps=20_000)
        summary = rlaf_learn.train(config, tmp_path / "run")
        assert summary["optimal_steps"] == 5 and summary["mean_length"] == 5.0
        with pytest.raises(RlafError, match="rlaf environment"):
            register_task("rlaf/IronSword-v0", env=Corridor, labeller=corridor_labels,
                          spec="F a")
    finally:
        TASKS.pop("corridor", None)


def test_tabular_product_of_a_task_steps_like_the_env() -> None:
    task = Task(env="CliffWalking-v1", labeller=lambda env, obs, info: set(), spec="F goal",
                max_episode_steps=50)
    product = task.tabular_product()
    assert isinstance(product, TabularProduct) and product.n_env_states == 48
    env = gym.make("CliffWalking-v1")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    s = product.initial[0]
    for a in rng.integers(4, size=200):
        obs, *_ = env.step(int(a))
        s = int(product.env_next[s, a])
        assert s == obs


def test_config_of_a_registered_task_names_its_parts(folder: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(folder))
    import my_labels  # the fixture's module

    try:
        register_task("lake-gift", env="FrozenLake-v1", env_kwargs={"is_slippery": False},
                      labeller=my_labels.label, spec="gift.ltl")
        config = rlaf_learn.TrainConfig(env="lake-gift", method="known", steps=30_000)
        rlaf_learn.train(config, folder / "run")
    finally:
        TASKS.pop("lake-gift", None)
    saved = json.loads((folder / "run" / "config.json").read_text())
    assert (saved["env"], saved["labeller"], saved["spec"]) == \
        ("FrozenLake-v1", "my_labels:label", "gift.ltl")
    assert json.loads(saved["env_kwargs"]) == {"is_slippery": False}
    assert main(["train", "--config", str(folder / "run" / "config.json"), "--out",
                 str(folder / "again")]) == 0  # no registration in sight
    assert (folder / "again" / "metrics.csv").read_bytes() == \
        (folder / "run" / "metrics.csv").read_bytes()


EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples" / "your_environment"


def test_the_docs_examples_solve_as_the_doc_says(monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(EXAMPLES)
    for args, want in (
            (["FrozenLake-v1", "--env-kwargs", '{"is_slippery": false}', "--labeller",
              "lake_labels:label", "--spec", "lake_gift.ltl"], {"optimal_steps": 8}),
            (["FrozenLake-v1", "--labeller", "lake_labels:label", "--spec", "lake_gift.ltl"],
             {"optimal_steps": 8, "max_success_probability": 0.606,
              "known_reward_success_probability": 0.4685}),
            (["CliffWalking-v1", "--labeller", "cliff_labels:label", "--spec",
              "cliff_flag.ltl"], {"optimal_steps": 17})):
        assert main(["solve", *args, "--json"]) == 0
        got = json.loads(capsys.readouterr().out)
        assert {k: got[k] for k in want} == want


def test_product_env_warns_once_about_a_proposition_never_seen(
        caplog: pytest.LogCaptureFixture) -> None:
    task = Task(env="FrozenLake-v1", labeller=_lake_labels, spec="seq(gift, goal)")
    env = task.product_env()
    rng = np.random.default_rng(0)
    with caplog.at_level(logging.WARNING, logger="rlaf_learn"):
        for ep in range(30):
            env.reset(seed=ep)
            for _ in range(100):
                *_, term, trunc, _ = env.step(int(rng.integers(4)))
                if term or trunc:
                    break
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1 and "never made gift" in warnings[0]
    assert "in the first 20 episodes" in warnings[0]


def test_a_distance_function_replaces_the_graph_distances() -> None:
    task = Task(env=Corridor, labeller=corridor_labels, spec="seq(a, b)", max_episode_steps=20,
                distance=lambda env, prop: float(abs(env.pos - (0 if prop == "a" else 4))) / 2)
    model = task.tabular_model()
    assert model.distances["a"].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    bad = Task(env=Corridor, labeller=corridor_labels, spec="seq(a, b)", max_episode_steps=20,
               distance=lambda env, prop: -1.0)
    with pytest.raises(RlafError, match="returned -1.0 for 'a'; distances are >= 0"):
        bad.tabular_model()


def test_enumeration_limits_are_clear_errors() -> None:
    small = Task(env=Corridor, labeller=corridor_labels, spec="seq(a, b)", max_episode_steps=20,
                 max_states=3)
    with pytest.raises(RlafError, match="more than 3 reachable states"):
        small.tabular_model()
    coarse = Task(env=Corridor, labeller=corridor_labels, spec="seq(a, b)",
                  max_episode_steps=20, state_key=lambda env: 0)
    with pytest.raises(RlafError, match="two label sets, \\{\\} and \\{a\\} after action 0 "
                                        "from state 0"):
        coarse.tabular_model()
    with pytest.raises(RlafError, match="Taxi-v4 starts in different states"):
        Task(env="Taxi-v4", labeller=lambda env, obs, info: set(), spec="F a").tabular_model()


def test_distance_function_flag_reaches_the_enumeration(
        folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", *LAKE, "--labeller", "my_labels:label", "--distance-function",
                 "my_labels:negative", "--method", "known", "--out", "run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "returned -1.0 for 'gift'; distances are >= 0" in err
