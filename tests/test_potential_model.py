"""The neural route's reward model: the MLP potential fitted to the DFA's preferences.

A point on a line, ``x`` in [-1, 1], with the task ``seq(a, b)``: ``a`` holds
near ``x = -0.8``, ``b`` near ``x = 0.8``, and the distance to a proposition is
``|x - centre| / 0.1`` steps. Segments are drawn as coverage segments are (a
random start and DFA state, a random end); the DFA's score ranks them, the
potential is fitted, and what it learned is compared with the true distances.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces

import rlaf_spec
from rlaf_learn.agents.observations import obs_parts
from rlaf_learn.agents.replay import DfaStepper, ReplayBuffer, encode_letter
from rlaf_learn.feedback.potential import PotentialReward
from rlaf_learn.feedback.potential_model import (
    EndpointSegments,
    PotentialNet,
    fit_potential,
    relative_scores,
    steps_potential,
)
from rlaf_learn.feedback.preferences import preferences
from rlaf_learn.feedback.reward_config import PotentialConfig, RewardConfig

DFA = rlaf_spec.compile("seq(a, b)")
CENTRE = {"a": -0.8, "b": 0.8}
PARTS = obs_parts(spaces.Box(-1.0, 1.0, (1,), np.float32))


def _letter(x: float) -> frozenset[str]:
    return frozenset(p for p, c in CENTRE.items() if abs(x - c) <= 0.05)


def _distance(x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Steps from ``x`` to the next subgoal of ``q`` (0 in the accepting state)."""
    goal = {0: "a", 1: "b"}
    out = np.zeros(x.size)
    for k, p in goal.items():
        at = q == k
        out[at] = np.maximum(np.abs(x[at] - CENTRE[p]) - 0.05, 0.0) / 0.1
    return out


def _segments(n: int, rng: np.random.Generator) -> EndpointSegments:
    x0 = rng.uniform(-1, 1, n)
    q0 = rng.integers(0, 2, n)
    x1 = np.clip(x0 + rng.uniform(-0.6, 0.6, n), -1, 1)
    # The DFA's run along the straight move from x0 to x1 (fine steps).
    q1 = q0.copy()
    for i in range(n):
        for x in np.linspace(x0[i], x1[i], 60):
            q1[i] = DFA.step(int(q1[i]), _letter(float(x)))
    obs0 = {"": x0[:, None].astype(np.float32)}
    obs1 = {"": x1[:, None].astype(np.float32)}
    return EndpointSegments(obs0, q0, _distance(x0, q0), obs1, q1, _distance(x1, q1), 6)


def test_the_score_ranks_progress_within_a_segment_above_any_distance() -> None:
    rng = np.random.default_rng(0)
    segs = _segments(400, rng)
    sc = relative_scores(DFA, segs)
    progressed = segs.end_q > segs.start_q
    # One more subgoal outranks any change of distance.
    assert sc.score[progressed].min() > sc.score[~progressed].max()
    # Without progress the score is the distance gained.
    same = ~progressed
    assert np.allclose(sc.score[same], segs.start_d[same] - segs.end_d[same])


def test_the_fitted_potential_learns_the_distance_to_the_next_subgoal() -> None:
    rng = np.random.default_rng(1)
    segs = _segments(600, rng)
    prefs = preferences(relative_scores(DFA, segs).score, 6000, rng)
    torch.manual_seed(0)
    net = PotentialNet(PARTS, DFA, (64, 64))
    fit = fit_potential(net, segs, prefs, DFA, RewardConfig(), PotentialConfig(epochs=30),
                        gamma=0.99, seed=0, gap=16.0)
    assert fit.heldout_accuracy > 0.9, fit
    test = _segments(300, np.random.default_rng(2))
    offset = np.asarray(fit.offset)[test.start_q]
    learned = -(fit.scale * net.values(test.start, test.start_q) + offset)
    true = test.start_d
    for q in (0, 1):
        at = test.start_q == q
        assert np.corrcoef(learned[at], true[at])[0, 1] > 0.9, q
    # Steps, of a range of 0-16: 0.2-0.6 with the networks of four seeds.
    assert np.mean(np.abs(learned - true)) < 1.0, np.mean(np.abs(learned - true))


def test_the_potential_reward_is_zero_sum_shaping_on_a_step_cost() -> None:
    """``r = -c + gamma phi(s') - phi(s)``, phi 0 in the accepting state, and relabelling a
    buffer with it changes exactly the stored rewards."""
    rng = np.random.default_rng(3)
    segs = _segments(300, rng)
    prefs = preferences(relative_scores(DFA, segs).score, 3000, rng)
    torch.manual_seed(0)
    net = PotentialNet(PARTS, DFA, (32,))
    fit = fit_potential(net, segs, prefs, DFA, RewardConfig(), PotentialConfig(epochs=5),
                        gamma=0.9, seed=0, gap=16.0)
    phi = steps_potential(net, fit, DFA, 1.0, 0.9)
    fn = PotentialReward(DFA, phi, 1.0, 0.9)
    steps = DfaStepper(DFA)
    flat = PotentialReward(DFA, lambda obs, q, stored: np.zeros(q.size), 1.0, 0.9)
    buf = ReplayBuffer(50, PARTS, (1,), np.float32, steps, flat)
    xs = np.linspace(-0.9, 0.9, 20)
    q = 0
    for x, x2 in zip(xs[:-1], xs[1:], strict=True):
        letter = encode_letter(DFA, _letter(float(x2)))
        q2 = steps.step_one(q, letter)
        buf.add({"": np.array([x], np.float32)}, q, np.zeros(1, np.float32),
                {"": np.array([x2], np.float32)}, q2, letter, False)
        q = q2
    assert np.all(buf.reward[:len(buf)] == -1.0)
    buf.relabel(fn)
    t = buf.stored(np.arange(len(buf)))
    p0 = np.where(t.q == 2, 0.0, phi(t.obs, t.q))
    p1 = np.where(t.next_q == 2, 0.0, phi(t.next_obs, t.next_q))
    assert np.allclose(buf.reward[:len(buf)], -1.0 + 0.9 * p1 - p0)
    assert (p0 <= 0).all() and (p0 >= -1.0 / (1 - 0.9) - 1e-9).all()


def test_the_buffer_reads_a_potential_reward_off_its_table() -> None:
    """A potential-shaped reward's phi is computed once per stored move and live DFA state
    (both sides, one call per batch of new moves), and every reward read off the table is
    the one the reward computes itself: stored, counterfactual, after a relabel, after a
    checkpoint's round trip."""
    calls: list[int] = []

    def phi(obs: dict[str, np.ndarray], q: np.ndarray, stored: np.ndarray | None
            ) -> np.ndarray:
        calls.append(q.size)
        return -np.abs(obs[""][:, 0].astype(np.float64) - 0.3 * q) * 5.0

    fn = PotentialReward(DFA, phi, 1.0, 0.9)
    steps = DfaStepper(DFA)
    live = steps.live.size  # seq(a, b): 2 live states
    rng = np.random.default_rng(5)

    def fill(buf: ReplayBuffer, n: int) -> None:
        for _ in range(n):
            x, x2 = rng.uniform(-1, 1, 2)
            q = int(rng.integers(live))
            letter = encode_letter(DFA, _letter(float(x2)))
            buf.add({"": np.array([x], np.float32)}, q, np.zeros(1, np.float32),
                    {"": np.array([x2], np.float32)}, steps.step_one(q, letter), letter, False)

    buf = ReplayBuffer(40, PARTS, (1,), np.float32, steps, fn)
    fill(buf, 30)
    assert calls == []
    b = buf.sample(64, rng, counterfactual=True)
    assert calls == [2 * live * 30]  # the table's new rows; the batch is read off it
    assert np.allclose(b.reward, fn(b), rtol=0, atol=1e-12)
    calls.clear()
    stored = buf.sample(64, rng)
    every = buf.expand(np.arange(30))
    assert calls == []  # neither needs the potential again
    assert np.allclose(stored.reward, fn(stored), rtol=0, atol=1e-12)
    assert np.allclose(every.reward, fn(every), rtol=0, atol=1e-12)
    # A relabel with another potential rebuilds the table.
    fn2 = PotentialReward(DFA, lambda obs, q, stored: 0.5 * phi(obs, q, stored), 1.0, 0.9)
    buf.relabel(fn2)
    t = buf.stored(np.arange(30))
    assert np.allclose(t.reward, fn2(t), rtol=0, atol=1e-12)
    # The table is in the checkpoint, with the rewards not computed yet.
    fill(buf, 15)  # wraps
    saved = buf.arrays()
    again = ReplayBuffer(40, PARTS, (1,), np.float32, steps, fn2)
    again.load_arrays(saved)
    c = again.sample(32, np.random.default_rng(6), counterfactual=True)
    assert np.array_equal(c.reward, buf.sample(32, np.random.default_rng(6),
                                               counterfactual=True).reward)
    assert np.allclose(c.reward, fn2(c), rtol=0, atol=1e-12)
    # The table grows with the buffer (it starts at 1,024 rows): rows beyond it are right.
    big = ReplayBuffer(5000, PARTS, (1,), np.float32, steps, fn)
    fill(big, 1500)
    big.sample(8, rng, counterfactual=True)
    fill(big, 1500)
    late = big.expand(np.arange(1000, 3000))
    assert np.allclose(late.reward, fn(late), rtol=0, atol=1e-12)


@pytest.mark.parametrize("field", ["start", "end"])
def test_segments_round_trip_through_their_arrays(field: str) -> None:
    segs = _segments(10, np.random.default_rng(4))
    back = EndpointSegments.from_arrays(segs.arrays())
    assert back.length == segs.length
    assert np.array_equal(getattr(back, field)[""], getattr(segs, field)[""])
    for f in EndpointSegments.FIELDS:
        assert np.array_equal(getattr(back, f), getattr(segs, f))


def test_a_fit_of_n_batches_makes_n_adam_steps_and_whole_passes_match_epochs() -> None:
    """``batches`` counts Adam steps (dynamic's later rounds, ``refit="new"``): as many
    as ``epochs`` whole passes is the same fit bit for bit; fewer stop inside a pass."""
    rng = np.random.default_rng(5)
    segs = _segments(200, rng)
    prefs = preferences(relative_scores(DFA, segs).score, 1000, rng)
    config = PotentialConfig(epochs=3, batch_size=128)

    def fitted(batches: int | None) -> tuple[PotentialNet, int]:
        torch.manual_seed(0)
        net = PotentialNet(PARTS, DFA, (16,))
        calls = [0]
        net.register_forward_hook(lambda *_: calls.__setitem__(0, calls[0] + 1))
        fit_potential(net, segs, prefs, DFA, RewardConfig(), config, gamma=0.9, seed=0,
                      gap=16.0, batches=batches)
        return net, calls[0]

    whole, whole_calls = fitted(None)
    per_pass = whole_calls // 3  # the training pairs (the strict ones, less the hold-out)
    assert per_pass >= 4 and whole_calls == 3 * per_pass
    same, _ = fitted(3 * per_pass)
    for k, v in whole.state_dict().items():
        assert torch.equal(v, same.state_dict()[k]), k
    short, short_calls = fitted(per_pass + 2)  # one pass and two batches of the next
    assert short_calls == per_pass + 2
    assert not torch.equal(short.state_dict()["head.0.weight"], whole.state_dict()["head.0.weight"])
