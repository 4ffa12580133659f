"""A user's distance function on the neural route: into ``info``, the replay buffer and
``online``'s potential (issue 12).

The toy is a corridor of cells 0..5 seen as ``x / 5``, actions left and right,
starting at 0; ``key`` holds at cell 2 and ``goal`` at cell 5, so the distance
to a proposition is ``|x - cell|``, which the tests read back off the stored
observations (a fact of the toy, not of the code under test).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rlaf_learn.agents.dqn import DQN, DQNConfig
from rlaf_learn.agents.q_learning import QConfig
from rlaf_learn.agents.replay import decode_letter
from rlaf_learn.cli import main
from rlaf_learn.experiments.config import TrainConfig
from rlaf_learn.experiments.train import TrainingInterrupted, resume, train
from rlaf_learn.methods.online import OnlineSettings, neural_potential
from rlaf_learn.tasks.task import DISTANCES_INFO, Task
from rlaf_spec import compile
from rlaf_spec.errors import RlafError
from tests.interrupt import stop_at_second_check

TOYS = '''
import gymnasium as gym
import numpy as np
from gymnasium import spaces

CELLS = {"key": 2, "goal": 5}


class Corridor(gym.Env):
    observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0
        return np.array([self.x / 5], np.float32), {}

    def step(self, action):
        self.x = min(5, max(0, self.x + (1 if int(action) == 1 else -1)))
        return np.array([self.x / 5], np.float32), 0.0, False, False, {}


def label(env, obs, info):
    return {p for p, c in CELLS.items() if env.x == c}


def distance(env, prop):
    return float(abs(env.x - CELLS[prop]))


def broken(env, prop):
    return {"goal": float("nan"), "key": -1.0}[prop] if env.x == 1 else 0.0
'''

GAMMA = 0.99
CELLS = {"key": 2, "goal": 5}


@pytest.fixture
def toys(user_folder: Callable[[dict[str, str]], Path]) -> Any:
    user_folder({"toys.py": TOYS, "seq.ltl": "task t\nprops key, goal\nformula seq(key, goal)\n"})
    import toys  # noqa: PLC0415 (written by the fixture)
    return toys


def _task(toys: Any, distance: Any = None, spec: str = "seq(key, goal)") -> Task:
    return Task(env=toys.Corridor, labeller=toys.label, spec=spec,
                distance=toys.distance if distance is None else distance,
                max_episode_steps=20)


def _agent(toys: Any, reward: Any = None, task: Task | None = None) -> tuple[DQN, Any]:
    product = (task or _task(toys)).product_env(observation="dict")
    fn = reward or neural_potential(product.dfa, product.unwrapped, OnlineSettings(), GAMMA)
    config = DQNConfig(buffer_size=500, learning_starts=50, batch_size=16, max_episode_steps=20,
                       counterfactual=True, gamma=GAMMA)
    return DQN(product, config, fn, np.random.default_rng(0)), product


def _cells(obs: np.ndarray) -> np.ndarray:
    return np.rint(obs[:, 0] * 5).astype(int)


def test_the_distances_reach_info_and_the_buffer(toys: Any) -> None:
    agent, product = _agent(toys)
    _, info = product.reset(seed=0)
    assert product.dfa.props == ("goal", "key")
    assert info[DISTANCES_INFO].tolist() == [5.0, 2.0]  # from cell 0, in dfa.props order
    agent.run(product, 300)
    b, n = agent.buffer, len(agent.buffer)
    for side, dist in (("obs", b.dist), ("next_obs", b.next_dist)):
        assert dist is not None
        x = _cells(getattr(b, side)[""][:n])
        want = np.stack([np.abs(x - CELLS[p]) for p in product.dfa.props], axis=1)
        assert np.array_equal(dist[:n], want), side
    t = b.stored(np.arange(n))
    assert t.dist is not None and np.array_equal(t.dist, b.dist[:n])
    # The arrays of a checkpoint carry them, and load back.
    arrays = b.arrays()
    assert np.array_equal(arrays["next_dist"], b.next_dist[:n])
    other, _ = _agent(toys)
    other.buffer.load_arrays(arrays)
    assert other.buffer.next_dist is not None
    assert np.array_equal(other.buffer.next_dist[:n], b.next_dist[:n])


def test_no_distance_function_stores_no_distances(toys: Any) -> None:
    task = Task(env=toys.Corridor, labeller=toys.label, spec="seq(key, goal)",
                max_episode_steps=20)
    agent, product = _agent(toys, task=task)
    _, info = product.reset(seed=0)
    assert DISTANCES_INFO not in info
    agent.run(product, 60)
    assert agent.buffer.dist is None and "dist" not in agent.buffer.arrays()
    assert agent.buffer.stored(np.arange(3)).dist is None


def _phi_by_hand(dfa: Any, cell: int, q: int) -> float:
    """``online``'s value prior from the corridor's true distances: steps to the next
    subgoal of ``q``, plus for a further level the mean distance to the subgoals."""
    accepting = set(dfa.accepting)
    if q in accepting:
        return 0.0
    need_key = dfa.step(q, {"key"}) != q  # q0 waits for the key, q1 for the goal
    d = {p: abs(cell - c) for p, c in CELLS.items()}
    steps = d["key"] + max(1.0, (d["key"] + d["goal"]) / 2) if need_key else d["goal"]
    return -(1 - GAMMA ** steps) / (1 - GAMMA)


def test_counterfactual_rewards_are_the_potential_of_the_stored_distances(toys: Any) -> None:
    agent, product = _agent(toys)
    agent.run(product, 300)
    dfa, n = product.dfa, len(agent.buffer)
    for t in (agent.buffer.expand(np.arange(n)),
              agent.buffer.sample(200, np.random.default_rng(1), counterfactual=True)):
        x, x2 = _cells(t.obs[""]), _cells(t.next_obs[""])
        assert set(t.q.tolist()) == set(agent.automaton.live.tolist())
        want = [-1.0 + GAMMA * _phi_by_hand(dfa, c2, q2) - _phi_by_hand(dfa, c, q)
                for c, q, c2, q2 in zip(x.tolist(), t.q.tolist(), x2.tolist(),
                                        t.next_q.tolist(), strict=True)]
        assert np.allclose(t.reward, want, atol=1e-9)
        # next_q is the DFA's step on the stored letter from each replayed state.
        assert all(dfa.step(q, decode_letter(dfa, m)) == q2 for q, m, q2 in
                   zip(t.q.tolist(), t.letter.tolist(), t.next_q.tolist(), strict=True))


def test_distance_none_ignores_the_stored_distances(toys: Any) -> None:
    dfa = compile("seq(key, goal)")
    with_d = neural_potential(dfa, None, OnlineSettings(), GAMMA)
    without = neural_potential(dfa, None, OnlineSettings(distance="none"), GAMMA)
    agent, product = _agent(toys, reward=with_d)
    agent.run(product, 100)
    t = agent.buffer.expand(np.arange(len(agent.buffer)))
    levels = without(t)
    assert np.array_equal(levels, without(type(t)(**{**t.__dict__, "dist": None,
                                                     "next_dist": None})))
    assert not np.allclose(levels, with_d(t))


def test_a_distance_kind_the_function_cannot_give_is_an_error(toys: Any) -> None:
    fn = neural_potential(compile("seq(key, goal)"), None,
                          OnlineSettings(distance="euclidean"), GAMMA)
    agent, product = _agent(toys, reward=lambda t: np.zeros(len(t)))
    agent.run(product, 30)
    with pytest.raises(RlafError, match="--distance euclidean needs an env that measures it"):
        fn(agent.buffer.stored(np.arange(3)))


@pytest.mark.parametrize(("fn", "message"), [
    ("broken", "distance function toys:broken returned nan for 'goal' after step 1; on the "
               "neural route a distance is a finite number >= 0"),
    ("inf", "distance function toys:inf returned inf for"),
    ("text", "distance function toys:text returned 'far' for"),
    ("raises", "distance function toys:raises raised KeyError for"),
])
def test_a_bad_distance_is_one_clear_line(toys: Any, fn: str, message: str) -> None:
    toys.inf = lambda env, prop: float("inf")
    toys.text = lambda env, prop: "far"
    toys.raises = lambda env, prop: {}[prop]
    product = _task(toys, distance=f"toys:{fn}").product_env(observation="dict")
    with pytest.raises(RlafError) as err:
        product.reset(seed=0)
        product.step(1)
    assert message in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_a_bad_distance_on_the_command_line_exits_2(toys: Any,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--env", "toys:Corridor", "--labeller", "toys:label", "--spec",
                 "seq.ltl", "--distance-function", "toys:broken", "--max-episode-steps", "20",
                 "--agent", "dqn", "--method", "online", "--steps", "200", "--out", "run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "toys:broken returned nan for 'goal' after step" in err, err


def test_an_online_run_with_distances_resumes_exactly(toys: Any, tmp_path: Path) -> None:
    config = TrainConfig(env="toys:Corridor", labeller="toys:label", spec="seq.ltl",
                         distance_function="toys:distance", method="online", steps=1400,
                         agent_type="dqn", checkpoint_seconds=1e9,
                         agent=QConfig(max_episode_steps=20),
                         dqn=DQNConfig(learning_starts=200, epsilon_decay_steps=600))
    whole = train(config, tmp_path / "whole")
    stop = stop_at_second_check()
    with pytest.raises(TrainingInterrupted):
        train(config, tmp_path / "part", should_stop=stop)
    resume(tmp_path / "part")
    assert (tmp_path / "whole" / "metrics.csv").read_text() == \
        (tmp_path / "part" / "metrics.csv").read_text()
    part = json.loads((tmp_path / "part" / "summary.json").read_text())
    timed = {k for k in whole if k.endswith("_s") or k == "steps_per_s"}
    assert {k: v for k, v in whole.items() if k not in timed} == \
        {k: v for k, v in part.items() if k not in timed}
    # The corridor's optimum: two steps to the key, three more to the goal.
    assert whole["success_rate"] == 1.0 and whole["mean_length"] == 5.0, whole
