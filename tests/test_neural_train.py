"""The neural route of ``rlaf train`` (--agent dqn / td3), end to end as a user runs it.

A user's env module is written into an empty folder (as docs/your-environment.md
does): a corridor with a Box observation and two actions (DQN) and a point on a
line with a Box action (TD3), each labelled ``goal`` at its end, with the spec
``F goal``. Their optima are known in closed form.
"""

from __future__ import annotations

import csv
import json
import logging
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from rlaf_learn.agents.q_learning import QConfig
from rlaf_learn.cli import main
from rlaf_learn.experiments.config import TrainConfig, resolve
from rlaf_learn.experiments.run_folder import read_run_config
from rlaf_learn.experiments.train import TrainingInterrupted, resume, train
from rlaf_learn.feedback.reward_config import PotentialConfig
from rlaf_learn.methods.base import NoSettings
from rlaf_learn.methods.rlaf import DynamicSettings, StaticSettings
from tests.interrupt import stop_at_second_check

TOYS = '''
import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Corridor(gym.Env):
    """Cells 0..5 seen as x / 5 in a Box; actions left, right; goal at 5; start at 0."""

    observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0
        return np.array([self.x / 5], np.float32), {}

    def step(self, action):
        self.x = min(5, max(0, self.x + (1 if int(action) == 1 else -1)))
        return np.array([self.x / 5], np.float32), 0.0, False, False, {}


class Line(gym.Env):
    """A point on [-1, 1] starting at 0.9, moving up to 0.2 a step; goal within 0.1 of 0."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = 0.9
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x = float(np.clip(self.x + 0.2 * float(np.clip(action[0], -1, 1)), -1, 1))
        return np.array([self.x], np.float32), 0.0, False, False, {}


def corridor_goal(env, obs, info):
    return {"goal"} if env.x == 5 else set()


def line_goal(env, obs, info):
    return {"goal"} if abs(env.x) <= 0.1 else set()


def corridor_distance(env, prop):
    return float(5 - env.x)
'''

CORRIDOR = ["--env", "toys:Corridor", "--labeller", "toys:corridor_goal", "--spec",
            "goal.ltl", "--max-episode-steps", "20"]
LINE = ["--env", "toys:Line", "--labeller", "toys:line_goal", "--spec", "goal.ltl",
        "--max-episode-steps", "20"]

#: Episodes of at most 20 steps (the toys are not registered with a step limit).
STEPS_20 = QConfig(max_episode_steps=20)


@pytest.fixture
def folder(user_folder: Callable[[dict[str, str]], Path]) -> Path:
    return user_folder({"toys.py": TOYS, "goal.ltl": "task reach\nprops goal\nformula F goal\n"})


def _summary(run: Path) -> dict[str, object]:
    return json.loads((run / "summary.json").read_text())


def test_auto_picks_dqn_and_crm_learns_the_corridor(folder: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", *CORRIDOR, "--method", "crm", "--steps", "2500",
                 "--dqn-learning-starts", "500", "--dqn-epsilon-decay-steps", "1000",
                 "--out", "run"]) == 0
    err = capsys.readouterr().err
    assert "agent: dqn (--agent auto: toys:Corridor has a Box observation and Discrete " \
           "actions)" in err
    s = _summary(folder / "run")
    assert s["agent"] == "dqn" and s["counterfactual"] is True
    assert s["success_rate"] == 1.0 and s["mean_length"] == 5.0  # the optimum: 5 moves
    for name in ("config.json", "metrics.csv", "eval.csv", "learning_curve.png"):
        assert (folder / "run" / name).is_file()
    with open(folder / "run" / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    # The fair clock: a point every 640 env steps, taken at the end of the episode past it.
    assert [int(r["env_steps"]) // 640 for r in rows[:3]] == [1, 2, 3]


@pytest.mark.parametrize("method", ["static", "dynamic"])
def test_the_learned_rewards_train_dqn_on_the_corridor(folder: Path, method: str) -> None:
    """static and dynamic on the neural route: their potential (levels alone here: the
    toy gives no distance) on a step cost; the agent reaches the optimum."""
    settings = {"static": ["--segments", "50"],
                "dynamic": ["--round-steps", "800", "--first-round", "600"]}[method]
    settings += ["--potential-epochs", "20"]
    assert main(["train", *CORRIDOR, "--method", method, *settings, "--steps", "3000",
                 "--dqn-learning-starts", "500", "--dqn-epsilon-decay-steps", "1000",
                 "--out", "run"]) == 0
    s = _summary(folder / "run")
    assert s["agent"] == "dqn" and s["reward_fits"] >= 1, s
    assert s["success_rate"] == 1.0 and s["mean_length"] == 5.0, s
    if method == "static":  # its coverage segments count on the clock
        assert 0 < s["reward_env_steps"] <= 50 * 30 and s["env_steps"] >= 3000
    else:  # the first round: 600 env steps of coverage segments (60 of 10 steps, fewer
        # where one reaches the goal), fitted before the agent starts; then a round every
        # 800 agent steps, at the end of the episode past it
        data = s["reward_env_steps"]
        assert 0 < data <= 600 and s["rounds"] == s["reward_fits"] >= 3, s
        with open(folder / "run" / "eval.csv") as f:
            ends = [int(r["env_steps"]) - data for r in csv.DictReader(f)
                    if r["round_end"] == "1"]
        assert [e // 800 for e in ends[:2]] == [1, 2], (data, ends)


def test_static_scores_its_segments_with_the_users_distance(folder: Path) -> None:
    """A user's distance function reaches the learned reward's score on the neural route:
    each coverage segment's ends carry the distance the function gave there."""
    from rlaf_learn.experiments.neural import NeuralRun

    config = resolve(TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal",
                                 spec="goal.ltl", distance_function="toys:corridor_distance",
                                 method="static", agent_type="dqn", agent=STEPS_20,
                                 settings=StaticSettings(n_segments=30, potential=QUICK)))
    run = NeuralRun(config)
    assert run.learner is not None
    run.learner.start(run.rng)
    segs = run.learner.segments
    x = np.rint(segs.end[""][:, 0] * 5)  # the observation is x / 5
    live = segs.end_q == 0
    assert live.any() and np.array_equal(segs.end_d[live], 5 - x[live])
    assert np.all(segs.end_d[~live] == 0)  # accepted: no subgoal left


@pytest.mark.parametrize("gap", ["mean", "max"])
def test_the_level_gap_of_a_users_env_comes_from_its_segments_distances(folder: Path,
                                                                         gap: str) -> None:
    """Without the env's subgoal_gap, a further progress level costs the mean or the
    longest finite distance to the next subgoal at the segments' ends."""
    from rlaf_learn.experiments.neural import NeuralRun

    config = resolve(TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal",
                                 spec="goal.ltl", distance_function="toys:corridor_distance",
                                 method="static", agent_type="dqn", agent=STEPS_20,
                                 settings=StaticSettings(n_segments=30,
                                                         potential=replace(QUICK, gap=gap))))
    run = NeuralRun(config)
    assert run.learner is not None
    run.learner.start(run.rng)
    segs, fit = run.learner.segments, run.learner.fit
    assert segs is not None and fit is not None
    d = np.concatenate([segs.start_d, segs.end_d])
    d = d[np.isfinite(d) & (d > 0)]
    assert d.min() < d.max() and fit.gap == pytest.approx(d.max() if gap == "max" else d.mean())


@pytest.mark.parametrize("replay", [True, False])
def test_statics_segments_go_into_the_agents_replay_buffer(folder: Path, replay: bool) -> None:
    """On the neural route static's coverage moves are the agent's first replay data (with
    the user's distances and the fitted reward), unless replay_segments is off."""
    from rlaf_learn.experiments.neural import NeuralRun

    config = resolve(TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal",
                                 spec="goal.ltl", distance_function="toys:corridor_distance",
                                 method="static", agent_type="dqn", agent=STEPS_20,
                                 settings=StaticSettings(n_segments=30, potential=QUICK,
                                                         replay_segments=replay)))
    run = NeuralRun(config)
    run.start()
    assert run.agent is not None and run.learner is not None
    buf = run.agent.buffer
    if not replay:
        assert len(buf) == 0
        return
    assert 0 < len(buf) == run.learner.env_steps <= 30 * 10
    t = buf.stored(np.arange(len(buf)))
    assert np.allclose(t.reward, run.learner.reward()(t), atol=1e-5)  # float32 nets
    x, x2 = np.rint(t.obs[""][:, 0] * 5), np.rint(t.next_obs[""][:, 0] * 5)
    assert np.all(np.abs(x2 - x) <= 1)  # moves of the corridor, one cell at most
    assert t.dist is not None and np.array_equal(t.dist[:, 0], 5 - x)
    # the first move of each segment starts where a segment starts
    starts = run.learner.segments.start[""][:, 0]
    assert set(np.rint(starts * 5)) <= set(x)


def test_td3_learns_the_line(folder: Path) -> None:
    config = resolve(TrainConfig(env="toys:Line", labeller="toys:line_goal", spec="goal.ltl",
                                 method="known", steps=3000, agent_type="td3",
                                 agent=STEPS_20))
    assert config.td3.max_episode_steps == 20 == config.agent.max_episode_steps
    s = train(config, folder / "run")
    # From 0.9 the goal (|x| <= 0.1) is 4 full-speed steps away.
    assert s["success_rate"] == 1.0 and s["mean_length"] <= 5.0, s


#: Settings of the learned rewards small enough for a test: static's 20 coverage segments,
#: dynamic's first round of 10 segments and rounds of 600 agent steps (so the interrupt
#: falls between fits).
QUICK = PotentialConfig(epochs=10)
LEARNED = {"rm": NoSettings(), "static": StaticSettings(n_segments=20, potential=QUICK),
           "dynamic": DynamicSettings(round_steps=600, round_length=10, first_round=100,
                                      potential=QUICK)}


@pytest.mark.parametrize("method", list(LEARNED))
def test_an_interrupted_neural_run_resumes_to_the_uninterrupted_one(folder: Path,
                                                                    method: str) -> None:
    config = TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal", spec="goal.ltl",
                         method=method, steps=2600, agent_type="dqn", agent=STEPS_20,
                         checkpoint_seconds=1e9, settings=LEARNED[method])
    train(config, folder / "whole")
    stop = stop_at_second_check()
    with pytest.raises(TrainingInterrupted):
        train(config, folder / "part", should_stop=stop)
    assert not (folder / "part" / "summary.json").exists()
    resume(folder / "part")
    for name in ("metrics.csv", "eval.csv"):
        whole = (folder / "whole" / name).read_text()
        part = (folder / "part" / name).read_text()
        if name == "eval.csv":  # wall times differ
            whole, part = ([row.split(",")[:1] + row.split(",")[2:] for row in t.splitlines()]
                           for t in (whole, part))
        assert whole == part, name
    a, b = _summary(folder / "whole"), _summary(folder / "part")
    if method == "dynamic":
        assert a["reward_fits"] >= 2 and a["rounds"] == a["reward_fits"], a
    timed = {k for k in a if k.endswith("_s") or k == "steps_per_s"}
    assert {k: v for k, v in a.items() if k not in timed} == \
        {k: v for k, v in b.items() if k not in timed}


@pytest.mark.parametrize("method", ["dynamic", "crm"])
def test_how_often_a_run_is_evaluated_changes_nothing_it_learns(
        folder: Path, method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not the episodes alone (the toy's networks may give the same bits either way) but
    the calls in which the stored rewards are computed: a network's output for a row can
    differ in its last bits with the rows beside it (it did on the warehouse), so a
    learned potential must see the same rows together however often the run stops to
    evaluate."""
    from rlaf_learn.agents.replay import ReplayBuffer
    from rlaf_learn.experiments.config import EvalConfig

    calls: list[tuple[int, int]] = []
    compute = ReplayBuffer._compute

    def recording(self: ReplayBuffer, idx: np.ndarray) -> None:
        calls.append((int(idx[0]) if idx.size else -1, int(idx.size)))
        compute(self, idx)

    monkeypatch.setattr(ReplayBuffer, "_compute", recording)

    def run(every: int) -> tuple[list[list[str]], list[tuple[int, int]]]:
        calls.clear()
        config = TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal",
                             spec="goal.ltl", method=method, steps=2600, agent_type="dqn",
                             agent=STEPS_20, settings=LEARNED.get(method),
                             evaluation=EvalConfig(eval_every=every))
        train(config, folder / f"every{every}")
        rows = list(csv.reader((folder / f"every{every}" / "metrics.csv").open()))[1:]
        return [r[2:] for r in rows], list(calls)  # length, success, return of each episode

    often, seldom = run(130), run(370)
    assert len(often[1]) > 100 and often == seldom


def test_a_run_delivers_its_checked_policy_and_counts_the_checks(folder: Path) -> None:
    from rlaf_learn.agents.dqn import DQNConfig

    def config(check_every: int) -> TrainConfig:
        return TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal",
                           spec="goal.ltl", method="crm", steps=2600, agent_type="dqn",
                           agent=STEPS_20, checkpoint_seconds=1e9,
                           dqn=DQNConfig(check_every=check_every, max_episode_steps=20))

    plain = train(config(0), folder / "plain")
    checked = train(config(300), folder / "whole")
    assert "check_env_steps" not in plain
    assert checked["env_steps"] == (checked["agent_env_steps"] + checked["reward_env_steps"]
                                    + checked["check_env_steps"])
    assert checked["checks"] == checked["agent_env_steps"] // 300 >= 5
    assert checked["check_env_steps"] > 0 and checked["success_rate"] == 1.0
    kept = checked["kept_policy_agent_steps"]
    assert kept is not None and 300 <= kept <= checked["agent_env_steps"]
    # The agent's episodes are those of the run without checks (fewer of them: the
    # checks' steps count on the same budget).

    def episodes(run: str) -> list[list[str]]:
        rows = list(csv.reader((folder / run / "metrics.csv").open()))[1:]
        return [r[2:] for r in rows]
    a, b = episodes("plain"), episodes("whole")
    assert len(b) < len(a) and a[:len(b)] == b
    # Interrupted and resumed, it is the uninterrupted run.
    stop = stop_at_second_check()
    with pytest.raises(TrainingInterrupted):
        train(config(300), folder / "part", should_stop=stop)
    resume(folder / "part")
    assert (folder / "whole" / "metrics.csv").read_text() == \
        (folder / "part" / "metrics.csv").read_text()
    c, d = _summary(folder / "whole"), _summary(folder / "part")
    timed = {k for k in c if k.endswith("_s") or k == "steps_per_s"}
    assert {k: v for k, v in c.items() if k not in timed} == \
        {k: v for k, v in d.items() if k not in timed}


@pytest.mark.parametrize(("argv", "message"), [
    (["--method", "static-pref"], "--method static-pref runs on the tabular route only (it "
                                  "needs the product's tables); with --agent dqn choose one "
                                  "of known, shaping, rm, crm, lpopl, static, dynamic, online"),
    (["--method", "dynamic", "--collect", "rollouts"],
     "--collect rollouts is the tabular route's; on the neural route dynamic learns from "
     "the agent's own episodes (--collect own)"),
    (["--method", "crm", "--agent", "td3"], "--agent td3 needs bounded Box actions; "
                                            "toys:Corridor has Discrete(2): use --agent dqn"),
    (["--method", "crm", "--dqn-batch-size", "0"], "batch_size=0 (--dqn-batch-size) must be"),
    (["--method", "static", "--segments", "40", "--steps", "300"],
     "--steps 300 is too small to train and evaluate static: it spends 400 env steps on "
     "reward data before the agent's first step; use --steps 401 or more"),
])
def test_neural_route_errors_are_one_line(folder: Path, capsys: pytest.CaptureFixture[str],
                                          argv: list[str], message: str) -> None:
    assert main(["train", *CORRIDOR, *argv, "--out", "run"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not (folder / "run" / "config.json").exists()


def test_a_bad_width_list_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", "rlaf/IronSword-v0", "--dqn-hidden", "64,x", "--out", "r"])
    assert exc.value.code == 2
    assert "argument --dqn-hidden: invalid comma-separated integers value: '64,x'" in \
        capsys.readouterr().err


def test_line_td3_is_picked_for_box_actions(folder: Path) -> None:
    config = resolve(TrainConfig(env="toys:Line", labeller="toys:line_goal", spec="goal.ltl",
                                 method="crm", agent=STEPS_20))
    assert config.agent_type == "td3" and config.steps == 100_000


MINIGRID = Path(__file__).resolve().parents[1] / "docs" / "examples" / "minigrid"


@pytest.fixture
def minigrid_folder(user_folder: Callable[[dict[str, str]], Path]) -> Path:
    """The worked example's files (docs/examples/minigrid) in an empty folder."""
    try:
        import minigrid  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"minigrid is not installed (the minigrid extra; make test installs it): "
                    f"{exc}")
    return user_folder({name: (MINIGRID / name).read_text()
                        for name in ("minigrid_labels.py", "doorkey.ltl", "goal.ltl")})


def test_the_minigrid_labeller_names_key_door_and_goal(minigrid_folder: Path) -> None:
    import gymnasium as gym
    import minigrid_labels  # type: ignore[import-not-found]

    env = gym.make("MiniGrid-DoorKey-5x5-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert minigrid_labels.doorkey(u, None, {}) == set()
    cells = {c.type: c for c in u.grid.grid if c is not None}
    u.carrying = cells["key"]
    assert minigrid_labels.doorkey(u, None, {}) == {"key"}
    cells["door"].is_open = True
    assert minigrid_labels.doorkey(u, None, {}) == {"key", "door"}
    u.agent_pos = next((i % u.width, i // u.width) for i, c in enumerate(u.grid.grid)
                       if c is not None and c.type == "goal")
    assert minigrid_labels.doorkey(u, None, {}) == {"key", "door", "goal"}


def test_minigrid_trains_on_the_neural_route_without_its_text_mission(
        minigrid_folder: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["train", "--env", "minigrid:MiniGrid-DoorKey-5x5-v0", "--labeller",
            "minigrid_labels:doorkey", "--spec", "doorkey.ltl", "--max-episode-steps", "50",
            "--method", "crm", "--steps", "700", "--dqn-learning-starts", "200",
            "--dqn-batch-size", "32", "--final-eval-episodes", "5", "--out", "run"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    # The text mission is dropped with one warning, in the CLI's own words.
    assert err.count("rlaf: warning: observation parts dropped (no fixed-size encoding): "
                     "mission (MissionSpace)") == 1, err
    assert "agent: dqn (--agent auto: minigrid:MiniGrid-DoorKey-5x5-v0 has a Dict " \
           "observation and Discrete actions)" in err
    s = _summary(minigrid_folder / "run")
    assert s["agent"] == "dqn" and s["episodes"] >= 14 and s["updates"] > 0


def test_a_dqn_teacher_on_a_grid_distils_like_a_tabular_one(tmp_path: Path) -> None:
    from rlaf_learn.agents.dqn import DQNConfig
    from rlaf_learn.experiments.checkpoint import load_checkpoint
    from rlaf_learn.experiments.teacher import DistilSettings, distil_teacher, load_teacher
    from rlaf_learn.experiments.train import make_run

    config = TrainConfig(env="rlaf/IronSword-v0", method="crm", steps=1500, agent_type="dqn",
                         dqn=DQNConfig(hidden=(16,), batch_size=16, learning_starts=200))
    train(config, tmp_path / "teacher")
    teacher = load_teacher(tmp_path / "teacher")
    p = teacher.product
    assert teacher.q.shape == (p.n_env_states * p.n_dfa_states, p.n_actions)
    # The table is the network: at the start product state its greedy action is the agent's.
    run = make_run(resolve(config))
    run.load(load_checkpoint(tmp_path / "teacher"))
    product = run.eval_products[0]
    obs, _ = product.reset(seed=0)
    s0, q0 = p.initial
    assert int(obs["env"]) == s0 and int(obs["dfa"]) == q0
    row = teacher.q[s0 * p.n_dfa_states + q0]
    assert run.agent is not None and run.agent.act(obs) == int(row.argmax())
    tv = distil_teacher(teacher, DistilSettings(experience_rollouts=20, experience_levels=2), 0)
    assert tv.to_json()["source"]["method"] == "crm"


@pytest.mark.parametrize("how", ["resume", "train"])
def test_a_run_folder_saved_before_a_setting_existed_resumes(
        folder: Path, caplog: pytest.LogCaptureFixture, how: str) -> None:
    """A config.json without a setting added since resumes with that setting's default,
    not an error, and says so: by --resume (dynamic's first_round, 100 in the run, today's
    default when resumed) or by the same `rlaf train` command (the DQN's
    train_episode_steps, whose default the command has, so the run is the same one)."""
    config = TrainConfig(env="toys:Corridor", labeller="toys:corridor_goal", spec="goal.ltl",
                         method="dynamic", steps=1200, agent_type="dqn", agent=STEPS_20,
                         checkpoint_seconds=1e9, settings=LEARNED["dynamic"])
    stop = stop_at_second_check()
    with pytest.raises(TrainingInterrupted):
        train(config, folder / "run", should_stop=stop)
    path = folder / "run" / "config.json"
    saved = json.loads(path.read_text())
    if how == "resume":
        del saved["settings"]["first_round"]
    else:
        del saved["dqn"]["train_episode_steps"]
    path.write_text(json.dumps(saved))
    with caplog.at_level(logging.WARNING, "rlaf_learn"):
        if how == "resume":
            resume(folder / "run")
        else:
            train(config, folder / "run")
    assert _summary(folder / "run")["env_steps"] >= 1200
    warned = [r.getMessage() for r in caplog.records if "added since" in r.getMessage()]
    assert len(warned) == 1
    if how == "resume":
        default = read_run_config(folder / "run", "").method_settings.first_round  # type: ignore
        assert default != LEARNED["dynamic"].first_round
        assert warned[0].endswith(f"today's defaults, settings.first_round={default}"), warned
    else:
        assert warned[0].endswith("today's defaults, dqn.train_episode_steps=null"), warned


@pytest.mark.parametrize("first_round", [0, 100])
def test_dynamics_first_round_is_coverage_segments_fitted_before_the_agent(
        folder: Path, first_round: int) -> None:
    """dynamic's first round on the neural route: first_round / round_length coverage
    segments of random steps, counted as its own env steps, fitted at the start and kept for
    the agent's replay buffer; with first_round 0, no data and no fit (the flat reward)."""
    from rlaf_learn.experiments.neural import NeuralRun

    config = resolve(TrainConfig(
        env="toys:Corridor", labeller="toys:corridor_goal", spec="goal.ltl", method="dynamic",
        agent_type="dqn", agent=STEPS_20,
        settings=DynamicSettings(first_round=first_round, round_length=10, potential=QUICK)))
    run = NeuralRun(config)
    run.start()
    learner, agent = run.learner, run.agent
    assert learner is not None and agent is not None
    steps = learner.env_steps
    if first_round == 0:
        assert steps == 0 and learner.fits == 0 and len(agent.buffer) == 0
    else:  # 10 segments of at most 10 steps (one that reaches the goal stops there)
        assert 10 <= steps <= 100 and learner.fits == learner.rounds == 1
        assert learner.segments is not None and learner.segments.n == 10
        assert len(agent.buffer) == steps and agent.env_steps == 0
