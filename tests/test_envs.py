"""The rlaf environments: gymnasium contract, labels, distances, dynamics, seeding."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rlaf_learn  # noqa: F401  (registers the environments)
from rlaf_learn.envs import (
    ENVS,
    ContinuousGridWorld,
    GridWorld,
    MountainCarCollection,
    TabularEnv,
    WarehouseRobotics,
    env_ids,
    graph_distances,
)
from rlaf_learn.envs.layouts import LAYOUTS, Layout, parse_layout

ALL = env_ids()


def test_fourteen_registered_with_step_limits() -> None:
    assert len(ALL) == 14
    for env_id in ALL:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == ENVS[env_id].max_episode_steps > 0


@pytest.mark.parametrize("env_id", ALL)
@pytest.mark.parametrize("mode", ["ansi", "rgb_array"])
def test_check_env(env_id: str, mode: str) -> None:
    env = gym.make(env_id, render_mode=mode)
    check_env(env.unwrapped)
    env.reset(seed=0)
    frame = env.render()
    if mode == "ansi":
        assert isinstance(frame, str) and frame.endswith("\n")
    else:
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.shape[2] == 3


@pytest.mark.parametrize("env_id", ALL)
def test_seeded_runs_reproduce(env_id: str) -> None:
    def run(seed: int) -> list:
        env = gym.make(env_id)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed, options={"random_start": True})
        out = [np.asarray(obs).tolist(), sorted(info["labels"])]
        for _ in range(50):
            obs, _, _, _, info = env.step(env.action_space.sample())
            out.append((np.asarray(obs).tolist(), sorted(info["labels"])))
        return out

    assert run(3) == run(3)
    assert run(3) != run(4) or ENVS[env_id].discrete  # random starts differ in the plane


@pytest.mark.parametrize("env_id", ALL)
def test_at_most_one_label_and_labels_declared(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    assert isinstance(env, rlaf_learn.envs.LabelledEnv)
    if isinstance(env, TabularEnv):
        sets = env.model.label_sets
        assert all(len(s) <= 1 and s <= set(env.props) for s in sets)
        return
    env.action_space.seed(0)
    env.reset(seed=0, options={"random_start": True})
    for _ in range(300):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert len(info["labels"]) <= 1 and info["labels"] <= set(env.props)


def test_layouts_parse_and_every_prop_reachable() -> None:
    for name in LAYOUTS:
        layout = parse_layout(name)
        if layout.task == "warehouse_robotics":
            continue
        env = GridWorld(name)
        for p in env.props:
            assert np.isfinite(env.model.distances[p][env.model.initial]), (name, p)


def test_iron_sword_hand_checked_cells() -> None:
    env = GridWorld("iron_sword")  # start (2, 1); layout in rlaf_learn/envs/layouts.py
    env.reset(seed=0)
    assert env.cell() == (2, 1)
    assert env.render_text() == "w.#.s\n..#..\n.At..\n##...\ni...#\n"
    assert env.model.labels(0) == {"wood"}          # (0, 0)
    assert env.model.labels(2 * 5 + 2) == {"table"}  # (2, 2)
    assert env.model.labels(4 * 5 + 0) == {"iron"}   # (4, 0)
    assert env.model.labels(1 * 5 + 1) == frozenset()
    assert (env.distance("wood"), env.distance("table")) == (3.0, 1.0)
    # iron: the row below is rock, so the way goes round through the table's column
    assert env.distance("iron") == 5.0
    assert env.distance("stone") == 5.0
    s, *_ = env.step(1)  # down into rock: blocked
    assert s == 2 * 5 + 1
    s, *_, info = env.step(2)  # right onto the table
    assert env.cell() == (2, 2) and info["labels"] == {"table"}
    assert env.distance("table") == 0.0
    np.testing.assert_allclose(info["features"], [0.5, 0.5])
    with pytest.raises(KeyError, match="expected one of"):
        env.distance("dragon")


def test_grid_distance_is_bfs_around_obstacles(
        layout_bfs: Callable[[Layout, str], dict[tuple[int, int], int]]) -> None:
    t = np.array([[0, 0, 1, 0], [0, 1, 2, 1], [1, 2, 2, 2]])  # a 1 x 3 corridor
    assert graph_distances(t, np.array([True, False, False])).tolist() == [0.0, 1.0, 2.0]
    for name in ("iron_sword", "building_bridge", "dungeon_quest_student"):
        env = GridWorld(name)
        lay = env.layout
        for p in env.props:  # an independent BFS on the layout itself
            dist = layout_bfs(lay, p)
            assert dist, (name, p)
            for (r, c), d in dist.items():
                assert env.model.distances[p][r * lay.width + c] == d, (name, p, r, c)
            unreached = [s for s in range(lay.height * lay.width)
                         if divmod(s, lay.width) not in dist]
            assert np.isinf(env.model.distances[p][unreached]).all(), (name, p)


def test_reset_options() -> None:
    env = GridWorld("dungeon_quest")
    s, info = env.reset(options={"state": 0})
    assert s == 0 and info["labels"] == {"key"}
    starts = {env.reset(seed=k, options={"random_start": True})[0] for k in range(40)}
    assert len(starts) > 5 and starts <= set(env.model.valid_states.tolist())
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"state": 10**6})


def test_continuous_collisions_labels_distance() -> None:
    env = ContinuousGridWorld("iron_sword")  # start cell (2, 1): centre (1.5, 2.5)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs, [1.5, 2.5])
    assert env.render_text() == "w.#.s\n..#..\n.At..\n##...\ni...#\nposition (1.50, 2.50)\n"
    # wood disc at (0.5, 0.5), radius 0.4
    assert env.distance("wood") == pytest.approx(np.hypot(1, 2) - 0.4)
    for _ in range(10):  # down: the cell (3, 1) is rock, so y stops at its edge
        obs, *_ = env.step([0.0, 1.0])
    assert obs[1] == pytest.approx(3.0, abs=1e-5) and obs[0] == pytest.approx(1.5)
    env.reset(options={"position": (0.6, 0.6)})
    assert env.labels() == {"wood"} and env.distance("wood") == 0.0
    env.reset(options={"position": (0.95, 0.95)})  # 0.64 from the centre: outside the disc
    assert env.labels() == frozenset()
    for _ in range(20):  # left and up into the corner: clipped at the border
        obs, *_ = env.step([-1.0, -1.0])
    np.testing.assert_allclose(obs, [0.0, 0.0])
    with pytest.raises(ValueError, match="not a free point"):
        env.reset(options={"position": (2.5, 0.5)})  # rock


def test_subgoal_gap_mean_and_longest() -> None:
    env = ContinuousGridWorld("dungeon_quest")
    # the key (0, 0) to the shield (6, 0): 10 cell moves around the walls at 4 steps a
    # cell (speed 0.25), less the shield disc's radius (0.4 cells, 1.6 steps)
    key_to_shield = float(env.obs_distances(np.array([[0.5, 0.5]]))["shield"][0])
    assert key_to_shield == pytest.approx(38.4)
    mean, longest = env.subgoal_gap(), env.subgoal_gap(statistic="max")
    assert mean < key_to_shield <= longest  # the mean makes this leg cost more than a level
    legs = [float(env.obs_distances(xy[None])[p2][0]) for p, a in env.objects.items()
            for xy in a for p2 in env.objects if p2 != p]
    assert longest == pytest.approx(max(legs)) and mean == pytest.approx(np.mean(legs))
    with pytest.raises(ValueError, match="statistic"):
        env.subgoal_gap(statistic="median")


def test_mountain_car_energy() -> None:
    env = MountainCarCollection()
    env.reset(seed=0)
    assert (env.position, env.energy) == (11, 4)
    env.step(0)  # left onto the rock at 10, climbing 2 -> 1 (+1) plus the rock (+2)
    assert (env.position, env.energy) == (10, 1)
    env.step(0)  # to 9: same height, free
    assert (env.position, env.energy) == (9, 1)
    env.step(0)  # to 8: downhill, free
    env.step(1)  # back to 9: climbs 1
    assert (env.position, env.energy) == (9, 0)
    env.step(1)  # onto the rock at 10 needs 2: fails
    assert (env.position, env.energy) == (9, 0)
    env.step(2)
    env.step(2)
    assert env.energy == 2
    s, *_, info = env.step(1)
    assert env.position == 10 and info["features"].shape == (9,)
    env.reset(options={"state": int(np.flatnonzero(env.model.label_ids ==
                                                   env.model.label_sets.index(
                                                       frozenset({"data_crystal"})))[0])})
    assert env.labels() == {"data_crystal"} and env.position == 7
    assert env.distance("data_crystal") == 0.0


def test_warehouse_job_flags() -> None:
    env = WarehouseRobotics()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (12,) and obs[3] == 1.0
    env.pos = np.array([0.5, 2.5])  # the station
    obs, *_, info = env.step([0.0, 0.0])
    assert info["labels"] == {"station"} and obs[2] == 1.0 and obs[4] == 1.0
    env.pos = np.array([0.5, 5.5])  # the zone, holding the scanner
    obs, *_ = env.step([0.0, 0.0])
    assert obs[5] == 1.0
    env.pos = np.array([0.5, 2.5])
    obs, *_ = env.step([0.0, 0.0])
    assert obs[2] == 0.0 and obs[6] == 1.0
    env.pos = np.array([7.5, 5.5])
    obs, *_, info = env.step([0.0, 0.0])
    assert info["labels"] == {"item"} and obs[7] == 1.0 and obs[8] == 1.0
    battery = info["battery"]
    env.step([1.0, 1.0])
    assert env.battery < battery


def test_an_empty_battery_ends_the_warehouse_episode_but_the_station_recharges() -> None:
    """A robot whose battery runs out away from the station can never move again, so the
    episode terminates there; at the station the same step recharges it and goes on."""
    env = WarehouseRobotics()
    env.reset(seed=0)
    env.battery = 0.001
    *_, terminated, truncated, info = env.step([1.0, 0.0])
    assert terminated and not truncated and info["battery"] == 0.0
    env.reset(seed=0)
    env.pos = np.array([0.5, 2.5])  # the station
    env.battery = 0.001
    *_, terminated, _, info = env.step([0.0, 0.0])
    assert not terminated and info["battery"] == 1.0
    env.reset(seed=0)
    steps, terminated = 0, False
    while not terminated:  # full speed back and forth, off the station
        *_, terminated, truncated, _ = env.step([1.0, 0.0] if steps % 20 < 10 else [-1.0, 0.0])
        assert not truncated
        steps += 1
    assert env.battery == 0.0 and 100 < steps < env.max_steps


def test_a_warehouse_coverage_start_has_the_flags_of_a_robot_that_got_there() -> None:
    """A coverage start in a later DFA state of the shipped spec (``subgoals_done``, as
    :func:`coverage_start` gives it) sees the job flags the robot would have after doing
    those steps itself, so that a policy trained from such starts meets the same
    observations from the start state (before, every start had no flags set)."""
    from rlaf_learn.tasks.product import coverage_start
    from rlaf_learn.tasks.task import neural_product

    product = neural_product("rlaf/WarehouseRobotics-v0", None, None, None, None, None, None)
    played = WarehouseRobotics()
    played.reset(seed=0)
    stops = [(0.5, 2.5), (0.5, 5.5), (0.5, 2.5), (7.5, 5.5)]  # station, zone, station, item
    q = product.reset(seed=0)[0]["dfa"]
    for done in range(5):
        obs, info = product.reset(seed=done, options=coverage_start(product.dfa, int(q)))
        assert info["dfa_state"] == q
        # the flags, held and progress features: those of the robot that played the job
        np.testing.assert_array_equal(obs["env"][[2, 4, 5, 6, 7, 8]],
                                      played._obs()[[2, 4, 5, 6, 7, 8]])
        if done < 4:
            played.pos = np.array(stops[done])
            played.step([0.0, 0.0])
            q = product.dfa.step(int(q), frozenset(played.labels()))
    with pytest.raises(ValueError, match="subgoals_done"):
        played.reset(options={"subgoals_done": -1})
