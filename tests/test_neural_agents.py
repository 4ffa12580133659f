"""The neural agents: replay relabelling, counterfactual replay, encoders, DQN, TD3, resume.

The learning tests use two toys whose optimum is known in closed form: a point
on a line that must reach the disc ``|x| <= 0.1`` (``F goal``) moving at most
0.2 a step, and a 5x5 grid seen only as a uint8 image. Both start anywhere, so
the greedy policy is judged from every kind of start.
"""

from __future__ import annotations

import logging
import math
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch import nn

import rlaf_spec
from rlaf_learn.agents.dqn import DQN, DQNConfig
from rlaf_learn.agents.encoders import Encoder
from rlaf_learn.agents.observations import DroppedPartsWarning, obs_parts
from rlaf_learn.agents.replay import (
    DfaStepper,
    ReplayBuffer,
    RewardFn,
    Transitions,
    encode_letter,
    letter_reward,
)
from rlaf_learn.agents.td3 import TD3, TD3Config, flush_denormals, fused_adam_step
from rlaf_learn.experiments.checkpoint import load_checkpoint, save_checkpoint
from rlaf_learn.settings import SettingError
from rlaf_learn.tasks.product import ProductWrapper, takes_random_start
from rlaf_spec.errors import RlafError


# -- toys ---------------------------------------------------------------------------
class Line(gym.Env[np.ndarray, np.ndarray]):
    """A point on [-1, 1]; the action moves it by up to ``SPEED``; ``goal`` within ``RADIUS``
    of 0. Starts uniformly anywhere."""

    SPEED, RADIUS = 0.2, 0.1
    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.x = self.x0 = float(self.np_random.uniform(-1.0, 1.0))
        return np.array([self.x], np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        move = self.SPEED * float(np.clip(action[0], -1.0, 1.0))
        self.x = float(np.clip(self.x + move, -1.0, 1.0))
        return np.array([self.x], np.float32), 0.0, False, False, {}

    def optimum(self) -> int:
        """Fewest steps from the start to the goal."""
        return math.ceil(max(0.0, abs(self.x0) - self.RADIUS) / self.SPEED - 1e-9)


class ImageGrid(gym.Env[np.ndarray, int]):
    """A 5x5 grid seen as a (5, 5, 2) uint8 image (agent, goal); the goal is the corner
    (4, 4); starts anywhere else; 4 moves."""

    observation_space = spaces.Box(0, 255, (5, 5, 2), np.uint8)
    action_space = spaces.Discrete(4)
    MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        cell = int(self.np_random.integers(24))  # every cell but the goal (24)
        self.pos = self.start = (cell // 5, cell % 5)
        return self._obs(), {}

    def _obs(self) -> np.ndarray:
        img = np.zeros((5, 5, 2), np.uint8)
        img[self.pos[0], self.pos[1], 0] = 255
        img[4, 4, 1] = 255
        return img

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        dr, dc = self.MOVES[int(action)]
        self.pos = (min(4, max(0, self.pos[0] + dr)), min(4, max(0, self.pos[1] + dc)))
        return self._obs(), 0.0, False, False, {}

    def optimum(self) -> int:
        return 8 - self.start[0] - self.start[1]


class MissionLine(Line):
    """The line with a text mission beside the position (a Dict observation)."""

    observation_space = spaces.Dict(  # type: ignore[assignment]
        {"pos": spaces.Box(-1.0, 1.0, (1,), np.float32), "mission": spaces.Text(20)})

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        obs, info = super().reset(seed=seed)
        return {"pos": obs, "mission": "reach zero"}, info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, *rest = super().step(action)
        return ({"pos": obs, "mission": "reach zero"}, *rest)  # type: ignore[return-value]


F_GOAL = rlaf_spec.compile("F goal")


def line_product(env: Line | None = None) -> ProductWrapper:
    def labels(obs: Any, info: dict[str, Any]) -> set[str]:
        x = obs["pos"] if isinstance(obs, dict) else obs
        return {"goal"} if abs(float(x[0])) <= Line.RADIUS else set()
    return ProductWrapper(env or Line(), F_GOAL, labels, observation="dict")


def grid_product() -> ProductWrapper:
    return ProductWrapper(ImageGrid(), F_GOAL,
                          lambda obs, info: {"goal"} if obs[4, 4, 0] == 255 else set(),
                          observation="dict")


def sparse(dfa: rlaf_spec.DFA) -> RewardFn:
    """+10 on acceptance, -0.1 a step (the reward machine's acceptance and step terms)."""
    return letter_reward(dfa, lambda q, letter, q2: 10.0 if q2 in dfa.accepting else -0.1)


def optimal_lengths(product: ProductWrapper, n: int, seed: int) -> np.ndarray:
    """The optimum of each start that ``evaluate(product, n, default_rng(seed))`` sees."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        product.reset(seed=int(rng.integers(2**31)))
        out.append(product.unwrapped.optimum())  # type: ignore[attr-defined]
    return np.array(out)


# -- replay: relabelling and counterfactual expansion ----------------------------
SEQ_AB = rlaf_spec.compile("seq(a, b)")  # 0 --a--> 1 --b--> 2 (accepting)


def seq_reward(q: int, letter: frozenset[str], q2: int) -> float:
    """A hand-checkable automaton reward: +10 accepting, +1 any other move forward, -0.1."""
    return 10.0 * (q2 == 2) + 1.0 * (q2 - q > 0) * (q2 != 2) - 0.1


def seq_buffer(reward_fn: RewardFn | None = None, capacity: int = 16) -> ReplayBuffer:
    steps = DfaStepper(SEQ_AB)
    return ReplayBuffer(capacity, obs_parts(spaces.Box(-5.0, 5.0, (2,), np.float32)), (),
                        np.int64, steps, reward_fn or letter_reward(SEQ_AB, seq_reward))


def test_dfa_stepper_matches_dfa_step() -> None:
    steps = DfaStepper(SEQ_AB)
    assert SEQ_AB.states == 3 and steps.live.tolist() == [0, 1]
    assert steps.done.tolist() == [False, False, True]
    letters = [set(), {"a"}, {"b"}, {"a", "b"}]
    q = np.repeat(np.arange(3), 4)
    masks = np.tile([encode_letter(SEQ_AB, x) for x in letters], 3)
    expected = [SEQ_AB.step(int(a), letters[i % 4]) for i, a in enumerate(q)]
    assert steps.step(q, masks).tolist() == expected


def test_counterfactual_expansion_is_the_hand_computed_transitions() -> None:
    buf = seq_buffer()
    steps = buf.automaton
    assert isinstance(steps, DfaStepper)
    moves = [({"a"}, 0, False), ({"b"}, 1, True), (set(), 0, False), ({"a", "b"}, 1, False)]
    for i, (letter, q, term) in enumerate(moves):
        m = encode_letter(SEQ_AB, letter)
        buf.add({"": np.array([i, -i], np.float32)}, q, i % 4,
                {"": np.array([i + 1, -i - 1], np.float32)}, steps.step_one(q, m), m, term)
    ex = buf.expand(np.array([0, 1, 2, 3]))
    # For each stored move (idx major), the live states 0 and 1 in turn:
    #   {a}:    0 -> 1 (+1),  1 -> 1
    #   {b}:    0 -> 0,       1 -> 2 (accept, +10)       the env ended here: done both
    #   {}:     0 -> 0,       1 -> 1
    #   {a,b}:  0 -> 1 (+1),  1 -> 2 (accept, +10)
    assert ex.q.tolist() == [0, 1, 0, 1, 0, 1, 0, 1]
    assert ex.next_q.tolist() == [1, 1, 0, 2, 0, 1, 1, 2]
    assert np.allclose(ex.reward, [0.9, -0.1, -0.1, 9.9, -0.1, -0.1, 0.9, 9.9])
    assert ex.done.tolist() == [False, False, True, True, False, False, False, True]
    assert ex.action.tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert ex.obs[""][:, 0].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert ex.next_obs[""][:, 1].tolist() == [-1, -1, -2, -2, -3, -3, -4, -4]
    # The stored copies are the real DFA states, untouched.
    st = buf.stored(np.arange(4))
    assert st.q.tolist() == [0, 1, 0, 1] and st.next_q.tolist() == [1, 2, 0, 2]
    assert np.allclose(st.reward, [0.9, 9.9, -0.1, 9.9])


def test_counterfactual_sample_draws_live_states_with_their_relabelled_reward() -> None:
    buf = seq_buffer()
    m = encode_letter(SEQ_AB, {"b"})
    buf.add({"": np.zeros(2, np.float32)}, 0, 0, {"": np.zeros(2, np.float32)}, 0, m, False)
    b = buf.sample(400, np.random.default_rng(0), counterfactual=True)
    assert set(b.q.tolist()) == {0, 1}  # both live states, never the accepting one
    assert np.array_equal(b.next_q, np.where(b.q == 1, 2, 0))
    assert np.allclose(b.reward, np.where(b.q == 1, 9.9, -0.1))
    assert np.array_equal(b.done, b.q == 1)


def _fill(buf: ReplayBuffer, n: int, rng: np.random.Generator) -> None:
    letters = [set(), {"a"}, {"b"}]
    for _ in range(n):
        q = int(rng.integers(2))
        m = encode_letter(SEQ_AB, letters[int(rng.integers(3))])
        buf.add({"": rng.normal(size=2).astype(np.float32)}, q, int(rng.integers(4)),
                {"": rng.normal(size=2).astype(np.float32)},
                int(SEQ_AB.step(q, letters[0] if m == 0 else {"a"} if m == 1 else {"b"})),
                m, bool(rng.random() < 0.1))


def test_relabel_changes_exactly_the_stored_rewards() -> None:
    buf = seq_buffer(capacity=64)
    _fill(buf, 80, np.random.default_rng(1))  # wraps around: 64 stored, pos 16
    assert not np.isnan(buf.reward[:len(buf)]).any()  # reading them computes them
    before = {k: v.copy() for k, v in buf.arrays().items()}

    def learned(t: Transitions) -> np.ndarray:  # reads obs, action and both DFA states
        return (t.obs[""][:, 0] * 2 + t.next_obs[""][:, 1] + t.action + 10 * t.q
                - t.next_q).astype(np.float64)

    buf.relabel(learned)
    after = buf.arrays()
    assert set(after) == set(before)
    for k in before:
        if k != "reward":
            assert np.array_equal(after[k], before[k]), k
    expected = (before["obs[]"][:, 0] * 2 + before["next_obs[]"][:, 1] + before["action"]
                + 10 * before["q"] - before["next_q"])
    assert np.array_equal(after["reward"], expected)
    assert not np.array_equal(before["reward"], expected)
    # New transitions get the new reward too.
    _fill(buf, 1, np.random.default_rng(2))
    i = (buf.pos - 1) % buf.capacity
    assert buf.reward[i] == learned(buf.stored(np.array([i])))[0]


def test_rewards_are_computed_when_first_read_in_one_call() -> None:
    calls: list[int] = []

    def counted(t: Transitions) -> np.ndarray:
        calls.append(len(t))
        return (t.obs[""][:, 0] + 10 * t.q + t.next_q).astype(np.float64)

    buf = seq_buffer(counted, capacity=8)
    _fill(buf, 11, np.random.default_rng(3))  # wraps: the 8 newest are stored, none rewarded
    assert calls == []
    saved = {k: v.copy() for k, v in buf.arrays().items()}
    assert int(saved["pending"]) == 8 and np.isnan(saved["reward"]).all()
    b = buf.sample(5, np.random.default_rng(4), counterfactual=True)
    assert calls == [8, 5]  # the stored ones in one call, then the batch
    assert np.array_equal(b.reward, counted(b))
    every = buf.stored(np.arange(8))
    assert np.array_equal(every.reward, counted(every))
    # A checkpoint taken before the rewards were read computes them after a resume.
    again = seq_buffer(counted, capacity=8)
    again.load_arrays(saved)
    assert np.array_equal(again.reward, buf.reward)
    # Reading a slot whose reward is computed computes nothing; reading the newest does.
    _fill(buf, 1, np.random.default_rng(5))
    n = len(calls)
    buf.stored(np.array([(buf.pos - 2) % buf.capacity]))
    assert len(calls) == n
    buf.stored(np.array([(buf.pos - 1) % buf.capacity]))
    assert calls[n:] == [1]


# -- observations and encoders --------------------------------------------------------
def test_text_part_is_dropped_with_one_warning_naming_it() -> None:
    space = spaces.Dict({"pos": spaces.Box(-1.0, 1.0, (1,), np.float32),
                         "mission": spaces.Text(20),
                         "extra": spaces.Tuple((spaces.Discrete(3), spaces.Text(5)))})
    with pytest.warns(DroppedPartsWarning) as record:
        parts = obs_parts(space)
    assert len(record) == 1
    message = str(record[0].message)
    assert "mission (Text)" in message and "extra/1 (Text)" in message
    assert [p.path for p in parts.parts] == ["extra/0", "pos"]
    with pytest.raises(ValueError, match="mission"):
        obs_parts(spaces.Dict({"mission": spaces.Text(20)}))


def test_agent_on_env_with_text_mission_warns_once_and_acts() -> None:
    product = line_product(MissionLine())
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        agent = TD3(product, TD3Config(max_episode_steps=10, learning_starts=20, batch_size=8,
                                       hidden=(16,)), sparse(F_GOAL), np.random.default_rng(0))
        episodes = agent.run(product, 40)
    dropped = [w for w in record if issubclass(w.category, DroppedPartsWarning)]
    assert len(dropped) == 1 and "mission (Text)" in str(dropped[0].message)
    assert episodes.length.sum() >= 40 and agent.n_updates > 0


class EdgeLine(Line):
    """The line starting at its edge, -1, but for the coverage start option random_start
    (which Line ignores: it always starts anywhere)."""

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = super().reset(seed=seed)
        if not (options or {}).get("random_start"):
            self.x = self.x0 = -1.0
        return np.array([self.x], np.float32), info


class NaNLine(Line):
    """Line with a part of its observation not known at the start (NaN)."""

    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = super().reset(seed=seed, options=options)
        return np.array([obs[0], np.nan], np.float32), info


def test_takes_random_start_tells_an_env_that_takes_the_option_from_one_that_ignores_it(
) -> None:
    assert takes_random_start(EdgeLine())
    assert takes_random_start(gym.make("rlaf/BuildingBridgeContinuous-v0"))
    assert not takes_random_start(Line())  # random starts of its own, the same either way
    assert not takes_random_start(gym.make("MountainCarContinuous-v0"))
    assert not takes_random_start(MissionLine())  # a Dict observation with a text part
    assert not takes_random_start(NaNLine())  # NaN in the same place either way is the same


@pytest.mark.parametrize(("env", "coverage", "train_length"),
                         [(EdgeLine, True, 6), (Line, True, 20), (EdgeLine, False, 20)])
def test_training_episodes_end_at_their_own_limit_from_random_starts_only(
        env: type[Line], coverage: bool, train_length: int,
        caplog: pytest.LogCaptureFixture) -> None:
    """train_episode_steps cuts training episodes that begin at coverage starts the env
    takes (truncation: their moves are stored as not terminal); from the env's own start
    (coverage starts off, or an env that ignores random_start, which is logged) they run
    to max_episode_steps, as evaluations always do."""
    product = ProductWrapper(env(), F_GOAL, lambda o, i: set(), observation="dict")
    agent = TD3(product, TD3Config(max_episode_steps=20, train_episode_steps=6,
                                   coverage_starts=coverage, learning_starts=1_000,
                                   hidden=(8,)),
                sparse(F_GOAL), np.random.default_rng(0))
    with caplog.at_level(logging.WARNING, "rlaf_learn"):
        episodes = agent.run(product, 60)
    assert episodes.length.tolist() == [train_length] * (60 // train_length)
    assert not agent.buffer.env_terminated[:60].any()
    assert agent.evaluate(product, 3, np.random.default_rng(1)).length.tolist() == [20] * 3
    warned = [r.getMessage() for r in caplog.records if "random_start" in r.getMessage()]
    assert len(warned) == (env is Line)
    with pytest.raises(SettingError, match="train_episode_steps"):
        TD3Config(train_episode_steps=0)


def test_encoder_features() -> None:
    space = spaces.Dict({"b": spaces.Box(np.array([0.0, -np.inf], np.float32),
                                         np.array([4.0, np.inf], np.float32)),
                         "d": spaces.Discrete(3, start=1),
                         "m": spaces.MultiDiscrete([2, 3]),
                         "img": spaces.Box(0, 255, (6, 6, 3), np.uint8)})
    parts = obs_parts(space)
    obs = {"b": np.array([[4.0, 7.0], [2.0, -1.0]], np.float32), "d": np.array([3, 1]),
           "m": np.array([[1, 2], [0, 0]]), "img": np.zeros((2, 6, 6, 3), np.uint8)}
    x = parts.features(obs, np.array([2, 0]), 4)
    # The non-image parts in the space's (sorted) key order, b (scaled where bounded),
    # d, m; then q.
    assert x.dtype == np.float32 and x.shape == (2, parts.flat_width(4)) == (2, 2 + 3 + 5 + 4)
    assert x[0].tolist() == [1, 7, 0, 0, 1, 0, 1, 0, 0, 1, 0, 0, 1, 0]
    assert x[1].tolist() == [0, -1, 1, 0, 0, 1, 0, 1, 0, 0, 1, 0, 0, 0]
    enc = Encoder(parts, n_dfa_states=4)
    out = enc(torch.from_numpy(x), {"img": torch.from_numpy(obs["img"])})
    assert out.shape == (2, enc.out_dim) and enc.out_dim == x.shape[1] + 128
    assert torch.equal(out[:, :x.shape[1]], torch.from_numpy(x))
    assert Encoder(obs_parts(spaces.Discrete(5)), 3).out_dim == 8


def test_fused_adam_step_is_the_step_of_torch_adam() -> None:
    torch.manual_seed(0)
    nets = [nn.Sequential(nn.Linear(3, 8), nn.ReLU(), nn.Linear(8, 2)) for _ in range(2)]
    nets[1].load_state_dict(nets[0].state_dict())
    opts = [torch.optim.Adam(n.parameters(), lr=1e-2, fused=True) for n in nets]
    for _ in range(6):
        x = torch.randn(16, 3)
        loss = nets[0](x).pow(2).mean()
        opts[0].zero_grad()
        loss.backward()
        opts[0].step()
        loss = nets[1](x).pow(2).mean()
        fused_adam_step(opts[1], torch.autograd.grad(loss, list(nets[1].parameters())))
    for p, q in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(p, q)
    states = [o.state_dict()["state"] for o in opts]
    assert states[0].keys() == states[1].keys() and len(states[0]) == 4
    for i in states[0]:
        for k in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(states[0][i][k], states[1][i][k]), (i, k)


def test_flush_denormals_holds_inside_only() -> None:
    if not torch.set_flush_denormal(False):
        pytest.skip("this CPU cannot flush denormals")
    tiny = torch.tensor([1e-39])  # a denormal float32
    assert (tiny * 1.0).item() > 0.0
    with flush_denormals():
        assert (tiny * 1.0).item() == 0.0
    assert (tiny * 1.0).item() > 0.0


def test_settings_are_checked() -> None:
    with pytest.raises(SettingError, match=r"policy_delay=0 \(--policy-delay\)"):
        TD3Config(policy_delay=0)
    with pytest.raises(SettingError, match="epsilon_end"):
        DQNConfig(epsilon_end=2.0)
    with pytest.raises(RlafError, match="Discrete action space"):
        DQN(line_product(), DQNConfig(max_episode_steps=5), sparse(F_GOAL),
            np.random.default_rng(0))
    big = ProductWrapper(ImageGrid(), F_GOAL, lambda o, i: set(), observation="dict")
    with pytest.raises(RlafError, match=r"buffer_size=100000000 \(--buffer-size\) would take"):
        DQN(big, DQNConfig(max_episode_steps=5, buffer_size=100_000_000), sparse(F_GOAL),
            np.random.default_rng(0))
    with pytest.raises(RlafError, match="observation='dict'"):
        TD3(ProductWrapper(Line(), F_GOAL, lambda o, i: set()), TD3Config(max_episode_steps=5),
            sparse(F_GOAL), np.random.default_rng(0))


# -- learning -----------------------------------------------------------------------
def test_td3_reaches_the_goal_on_the_line_in_near_optimal_steps() -> None:
    product = line_product()
    # The paper's TD3 but for the actor's pre-activation penalty, at the 0.03 that suits
    # this toy: with it 5 of seeds 0-5 reach this bar in 3000 steps, 2 of 6 with the
    # default 0.003, tuned on the grid worlds (TD3Config.pre_activation_weight); so seed 1
    # is not a lucky seed out of many.
    config = TD3Config(max_episode_steps=30, learning_starts=500, batch_size=64,
                       hidden=(64, 64), coverage_starts=False, pre_activation_weight=0.03)
    agent = TD3(product, config, sparse(F_GOAL), np.random.default_rng(1))
    agent.run(product, 3_000)
    result = agent.evaluate(product, 50, np.random.default_rng(1))
    optimum = optimal_lengths(product, 50, 1)
    assert result.success_rate == 1.0
    # Full speed towards 0 is optimal: at most one step more than the optimum anywhere.
    assert np.all(result.length <= optimum + 1), (result.length, optimum)
    assert result.mean_length <= optimum.mean() + 0.25


def test_dqn_learns_the_image_grid() -> None:
    product = grid_product()
    config = DQNConfig(max_episode_steps=40, learning_starts=500, batch_size=128, train_freq=4,
                       gradient_steps=2, hidden=(64,), epsilon_decay_steps=2_000)
    agent = DQN(product, config, sparse(F_GOAL), np.random.default_rng(0))
    agent.run(product, 2_500)
    result = agent.evaluate(product, 40, np.random.default_rng(1))
    assert result.success_rate == 1.0
    assert np.array_equal(result.length, optimal_lengths(product, 40, 1))


def test_replay_and_observations_do_not_import_torch() -> None:
    code = ("import sys, rlaf_learn.agents.replay, rlaf_learn.agents.observations; "
            "print(any(m == 'torch' or m.startswith('torch.') for m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "False"


# -- resume -----------------------------------------------------------------------
def _snapshot(agent: TD3 | DQN) -> dict[str, np.ndarray]:
    out = {k: v.copy() for k, v in agent.arrays().items()}
    out |= {k: v.numpy().copy() for k, v in agent.tensors().items()}
    return out


def test_td3_learning_rates_fall_linearly_then_stay() -> None:
    product = line_product()
    config = TD3Config(max_episode_steps=10, learning_starts=20, batch_size=8, hidden=(16,),
                       lr=2e-3, lr_decay_steps=100, lr_end_fraction=0.25)
    agent = TD3(product, config, sparse(F_GOAL), np.random.default_rng(0))
    assert agent.lr_scale() == 1.0
    agent.run(product, 50)  # whole episodes: the last update was at agent.env_steps
    scale = 1.0 - 0.75 * agent.env_steps / 100
    assert 50 <= agent.env_steps < 100 and agent.lr_scale() == pytest.approx(scale)
    assert agent.critic_opt.param_groups[0]["lr"] == pytest.approx(2e-3 * scale)
    assert agent.actor_opt.param_groups[0]["lr"] == pytest.approx(config.actor_lr * scale)
    agent.run(product, 100)
    assert agent.critic_opt.param_groups[0]["lr"] == pytest.approx(2e-3 * 0.25)
    assert agent.actor_opt.param_groups[0]["lr"] == pytest.approx(config.actor_lr * 0.25)


def test_td3_averaged_actor_is_the_greedy_policy_and_leaves_training_alone() -> None:
    def make(average_tau: float) -> tuple[TD3, ProductWrapper]:
        p = line_product()
        return TD3(p, TD3Config(max_episode_steps=10, learning_starts=20, batch_size=8,
                                hidden=(16,), average_tau=average_tau), sparse(F_GOAL),
                   np.random.default_rng(3)), p

    plain, p0 = make(0.0)
    averaged, p1 = make(0.05)
    copied, p2 = make(1.0)  # a weight of 1 copies the actor at each actor update
    assert plain.actor_average is None and plain.greedy_actor is plain.actor
    # The first average copies the actor, then spans the last tenth until that is 1/tau.
    assert averaged.average_weight(0) == 1.0
    assert averaged.average_weight(90) == pytest.approx(0.1)
    assert averaged.average_weight(10_000) == 0.05
    for agent, p in ((plain, p0), (averaged, p1), (copied, p2)):
        agent.run(p, 200)
    # The average draws no random numbers and feeds no update: training is the same.
    for name in ("actor", "critic", "actor_target", "critic_target"):
        for a, b in zip(plain._modules()[name].parameters(),
                        averaged._modules()[name].parameters(), strict=True):
            assert torch.equal(a, b), name
    for a, b in zip(copied.actor.parameters(), copied.greedy_actor.parameters(), strict=True):
        assert torch.equal(a, b)
    assert averaged.actor_average is not None and averaged.greedy_actor is averaged.actor_average
    assert not all(torch.equal(a, b) for a, b in zip(
        averaged.actor.parameters(), averaged.actor_average.parameters(), strict=True))
    obs = {"": np.linspace(-1.0, 1.0, 5, dtype=np.float32)[:, None]}
    q = np.full(5, p1.dfa.initial, np.int64)
    with torch.no_grad():
        want = averaged.actor_average(*averaged._inputs(obs, q)).numpy()
        online = averaged.actor(*averaged._inputs(obs, q)).numpy()
    got = averaged.policy(obs, q)
    assert np.allclose(got, averaged._mid + averaged._half * want)
    assert not np.allclose(got, averaged._mid + averaged._half * online)
    one = {"env": obs[""][1], "dfa": p1.dfa.initial}  # act() without exploration: the same
    assert np.allclose(averaged.act(one), got[1])
    assert any(k.startswith("actor_average.") for k in averaged.tensors())
    assert not any(k.startswith("actor_average.") for k in plain.tensors())


def test_td3_averaged_actor_is_the_weighted_average_of_the_actors_so_far() -> None:
    p = line_product()
    agent = TD3(p, TD3Config(max_episode_steps=10, learning_starts=20, batch_size=8,
                             hidden=(8,), average_tau=0.05), sparse(F_GOAL),
                np.random.default_rng(5))
    assert agent.actor_average is not None
    mean = [t.detach().clone() for t in agent.actor.parameters()]
    actor_updates = 0
    update = agent._update_batch

    def recording() -> None:  # the average by hand after each actor update
        nonlocal actor_updates
        update()
        if (agent.n_updates + 1) % agent.config.policy_delay == 0:
            w = max(0.05, 10 / (actor_updates + 10))
            for m, a in zip(mean, agent.actor.parameters(), strict=True):
                m.mul_(1 - w).add_(a.detach(), alpha=w)
            actor_updates += 1

    agent._update_batch = recording  # type: ignore[method-assign]
    agent.run(p, 600)
    assert actor_updates > 10 / 0.05  # past the warm-up, into the constant weight
    for m, a in zip(mean, agent.actor_average.parameters(), strict=True):
        assert torch.allclose(m, a, atol=1e-6)


def test_checked_policy_is_kept_until_a_newer_one_passes_as_well(tmp_path: Path) -> None:
    p = line_product()
    agent = TD3(p, TD3Config(max_episode_steps=10, learning_starts=20, batch_size=8,
                             hidden=(16,), check_every=50, check_episodes=3),
                sparse(F_GOAL), np.random.default_rng(4))
    assert agent.kept is None and agent.greedy_net is agent.actor and not agent.check_due()
    rates = iter([0.0, 2 / 3, 1 / 3, 2 / 3, 0.0])
    seen: list[nn.Module] = []
    evaluate = agent.evaluate

    def judged(product: Any, n: int, rng: np.random.Generator) -> Any:
        seen.append(agent.greedy_net)  # what a check evaluates: the learned policy
        ev = evaluate(product, n, rng)
        r = next(rates)
        return type(ev)(np.arange(n) < round(r * n), ev.length, ev.true_return)

    agent.evaluate = judged  # type: ignore[method-assign]
    eval_rng = np.random.default_rng(0)
    kept_when: list[int] = []
    for _ in range(5):
        agent.run(p, 50)
        assert agent.check_due()
        used = agent.check_steps
        before = [t.detach().clone() for t in agent.actor.parameters()]
        kept_before = agent.kept_at
        ev = agent.check(line_product(), eval_rng)
        assert agent.check_steps - used == int(ev.length.sum()) > 0  # counted
        assert not agent.check_due() and agent.checks == agent.env_steps // 50
        if agent.kept_at != kept_before:  # newly kept: a copy of the actor as it was
            kept_when.append(agent.checks)
            assert agent.kept is not None and agent.kept is not agent.actor
            for a, b in zip(before, agent.kept.parameters(), strict=True):
                assert torch.equal(a, b)
    assert all(net is agent.actor for net in seen)
    # 0 is never kept; 2/3 is; 1/3 is below it; 2/3 again replaces it; 0 never.
    assert kept_when == [2, 4] and agent.kept_success == pytest.approx(2 / 3)
    assert agent.kept is not None and agent.greedy_net is agent.kept
    obs = {"": np.linspace(-1.0, 1.0, 5, dtype=np.float32)[:, None]}
    q = np.full(5, p.dfa.initial, np.int64)
    with torch.no_grad():
        want = agent.kept(*agent._inputs(obs, q)).numpy()
        learned = agent.actor(*agent._inputs(obs, q)).numpy()
    assert np.allclose(agent.policy(obs, q), agent._mid + agent._half * want)
    assert not np.allclose(want, learned)  # the actor trained on after it was kept
    assert np.allclose(agent.act({"env": obs[""][1], "dfa": p.dfa.initial}),
                       agent._mid + agent._half * want[1])
    # Saved and restored with the run; a checkpoint without one restores none.
    save_checkpoint(tmp_path, agent.state(), agent.arrays(), agent.tensors())
    ck = load_checkpoint(tmp_path)
    back = TD3(p, agent.config, sparse(F_GOAL), np.random.default_rng(9))
    back.load(ck.state, ck.arrays, ck.tensors)
    assert back.kept is not None and (back.kept_success, back.kept_at, back.checks,
                                      back.check_steps) == (agent.kept_success, agent.kept_at,
                                                            agent.checks, agent.check_steps)
    for a, b in zip(agent.kept.parameters(), back.kept.parameters(), strict=True):
        assert torch.equal(a, b)
    old = {k: v for k, v in ck.tensors.items() if not k.startswith("kept.")}
    state = {k: v for k, v in ck.state.items()
             if k not in ("checks", "check_steps", "kept_success", "kept_at")}
    back.load(state, ck.arrays, old)
    assert back.kept is None and back.checks == back.check_steps == 0
    assert back.greedy_net is back.actor


def test_checks_change_nothing_in_training() -> None:
    def make(check_every: int) -> tuple[DQN, ProductWrapper]:
        p = grid_product()
        return DQN(p, DQNConfig(max_episode_steps=12, learning_starts=50, batch_size=16,
                                hidden=(16,), check_every=check_every), sparse(F_GOAL),
                   np.random.default_rng(2)), p

    plain, p0 = make(0)
    checked, p1 = make(60)
    eval_rng = np.random.default_rng(1)
    for _ in range(8):
        plain.run(p0, 60)
        checked.run(p1, 60)
        if checked.check_due():
            checked.check(grid_product(), eval_rng)
    assert checked.checks == 8 and checked.check_steps > 0 and plain.checks == 0
    for name in ("q", "q_target"):
        for a, b in zip(plain._modules()[name].parameters(),
                        checked._modules()[name].parameters(), strict=True):
            assert torch.equal(a, b), name
    assert plain.rng.random() == checked.rng.random()


@pytest.mark.parametrize("kind", ["td3", "td3-lr-decay", "td3-average", "dqn"])
def test_resume_from_checkpoint_continues_bit_for_bit(kind: str, tmp_path: Path) -> None:
    def make(seed: int) -> tuple[TD3 | DQN, ProductWrapper]:
        if kind.startswith("td3"):
            p = line_product()
            # with the decay, the rates change across the interrupt (at 200 of 400 steps)
            decay = 400 if kind == "td3-lr-decay" else 0
            average = 0.01 if kind == "td3-average" else 0.0
            return TD3(p, TD3Config(max_episode_steps=30, learning_starts=100, batch_size=32,
                                    hidden=(32, 32), lr_decay_steps=decay,
                                    average_tau=average), sparse(F_GOAL),
                       np.random.default_rng(seed)), p
        p = grid_product()
        return DQN(p, DQNConfig(max_episode_steps=30, learning_starts=100, batch_size=32,
                                hidden=(32,), counterfactual=True, tau=1.0,
                                target_update_interval=50),
                   sparse(F_GOAL), np.random.default_rng(seed)), p

    straight, p1 = make(7)
    straight.run(p1, 200)
    first = straight.run(p1, 200)

    interrupted, p2 = make(7)
    interrupted.run(p2, 200)
    save_checkpoint(tmp_path, interrupted.state(), interrupted.arrays(), interrupted.tensors())
    del interrupted
    ck = load_checkpoint(tmp_path)  # torch.load(weights_only=True) inside
    resumed, p3 = make(99)  # other seeds: everything must come from the checkpoint
    resumed.load(ck.state, ck.arrays, ck.tensors)
    second = resumed.run(p3, 200)

    assert resumed.n_updates == straight.n_updates > 0
    for field in ("env_steps", "length", "success", "true_return"):
        assert np.array_equal(getattr(first, field), getattr(second, field)), field
    a, b = _snapshot(straight), _snapshot(resumed)
    assert a.keys() == b.keys()
    for k in a:  # NaN: a stored reward not computed yet, in both
        assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k
    assert straight.rng.random() == resumed.rng.random()


def test_td3_checkpoint_without_an_average_resumes_with_one(tmp_path: Path) -> None:
    p = line_product()
    config = TD3Config(max_episode_steps=30, learning_starts=50, batch_size=16, hidden=(16,),
                       average_tau=0.0)
    old = TD3(p, config, sparse(F_GOAL), np.random.default_rng(1))
    old.run(p, 100)
    save_checkpoint(tmp_path, old.state(), old.arrays(), old.tensors())
    ck = load_checkpoint(tmp_path)
    new = TD3(p, TD3Config(max_episode_steps=30, learning_starts=50, batch_size=16,
                           hidden=(16,), average_tau=0.01), sparse(F_GOAL),
              np.random.default_rng(2))
    new.load(ck.state, ck.arrays, ck.tensors)
    assert new.actor_average is not None
    for a, b in zip(old.actor.parameters(), new.actor_average.parameters(), strict=True):
        assert torch.equal(a, b)
    new.run(p, 50)  # and trains on from there
    assert new.env_steps >= 150


@pytest.mark.parametrize("kind", ["dqn", "td3"])
def test_evaluating_in_several_copies_is_evaluating_one_episode_after_another(kind: str) -> None:
    make, cls, config = ((grid_product, DQN, DQNConfig(max_episode_steps=12, learning_starts=50,
                                                       batch_size=16, hidden=(16,)))
                         if kind == "dqn" else
                         (line_product, TD3, TD3Config(max_episode_steps=12, learning_starts=50,
                                                       batch_size=16, hidden=(16,))))
    product = make()
    agent = cls(product, config, sparse(F_GOAL), np.random.default_rng(0))  # type: ignore[arg-type]
    agent.run(product, 300)  # half-trained: some episodes succeed, some time out
    one = agent.evaluate(make(), 17, np.random.default_rng(5))
    side_by_side = agent.evaluate([make() for _ in range(4)], 17, np.random.default_rng(5))
    for a, b in ((one.success, side_by_side.success), (one.length, side_by_side.length),
                 (one.true_return, side_by_side.true_return)):
        assert np.array_equal(a, b)
    assert len(set(one.length.tolist())) > 1  # episodes of different lengths interleave
