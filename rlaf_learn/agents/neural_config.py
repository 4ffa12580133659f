"""The settings of the neural agents, without torch (the CLI and config files read them).

:class:`OffPolicyConfig` holds what DQN and TD3 share; :class:`DQNConfig`
(:mod:`rlaf_learn.agents.dqn`) and :class:`TD3Config`
(:mod:`rlaf_learn.agents.td3`) add their own. Defaults are chosen for a 2-core
CPU; each says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rlaf_learn.agents.q_learning import MAX_STEPS
from rlaf_learn.settings import require_fields

__all__ = ["MAX_BUFFER_BYTES", "MAX_CAPACITY", "DQNConfig", "OffPolicyConfig", "TD3Config"]

#: Upper bound of the replay capacity (each transition costs two observations).
MAX_CAPACITY = 100_000_000
#: Upper bound of the replay buffer's memory (it is preallocated, filled as it goes).
MAX_BUFFER_BYTES = 8 * 2**30


@dataclass(frozen=True)
class OffPolicyConfig:
    """Settings every neural agent has (DQN and TD3 add their own)."""

    buffer_size: int = 500_000
    """Replay capacity in transitions; the default holds a whole default-length run, so
    relabelling reaches every transition the agent has seen."""
    batch_size: int = 256
    """Transitions per gradient update."""
    learning_starts: int = 1_000
    """Env steps before the first update (actions meanwhile: uniformly random)."""
    train_freq: int = 1
    """Env steps between rounds of updates."""
    gradient_steps: int = 1
    """Updates per round; the update-to-data ratio is gradient_steps / train_freq."""
    gamma: float = 0.99
    """Discount factor."""
    lr: float = 1e-3
    """Adam learning rate of every network."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of each MLP head: two layers of 128 give TD3 1.8-2.9x the updates
    per second of two of 256 on this 2-core machine (154 vs 86 and 216 vs 74 a second in
    two runs, batch 256, benchmarks/td3_bench.py --probe) and are ample for observations
    of a few dozen features."""
    counterfactual: bool = False
    """Sample each update's transitions across every live DFA state (as crm does)."""
    coverage_starts: bool = False
    """Start each training episode at a random point of the env (the reset option
    random_start, which the rlaf envs take; other envs ignore it) in a random live DFA
    state (evaluation always starts at the start state): DESIGN 5.1's coverage, for
    the agent's own experience."""
    max_episode_steps: int | None = None
    """Step limit of an episode (truncation, bootstrapped); None: the env's registered limit."""
    train_episode_steps: int | None = None
    """Step limit of a training episode (truncation, bootstrapped) that begins at a coverage
    start, where it is below max_episode_steps; None: max_episode_steps. A shorter limit
    spends the same env steps on more episodes from more starts. It holds only where the
    env takes the random_start option (tasks.product.takes_random_start, checked once a
    run): episodes from the env's own start (coverage_starts off, or an env that ignores
    the option, which logs a warning) run to max_episode_steps, room for the whole task.
    Evaluations and checks keep max_episode_steps."""
    check_every: int = 0
    """Agent env steps between checks of the greedy policy (0: none). A check is
    check_episodes greedy episodes of the learned policy from the start state, judged by
    the DFA alone (acceptance), counted on the run's clock and not stored for replay; the
    policy the agent delivers (its evaluations, the final one, TD3.policy) is the newest
    checked one whose success rate was above 0 and at least that of the one it replaces,
    and the learned one until a check has passed. Training never reads it."""
    check_episodes: int = 1
    """Greedy episodes a check runs (each from a reset of its own)."""
    torch_threads: int = 1
    """torch intra-op threads (set process-wide when the agent is made): on this shared
    2-core machine one thread made 154 and 216 TD3 updates a second in two runs, two
    threads 11 and 13 (the second thread waits for a core; benchmarks/td3_bench.py
    --probe)."""

    def __post_init__(self) -> None:
        require_fields(self, {
            "buffer_size": (1 <= self.buffer_size <= MAX_CAPACITY,
                            f"must be in [1, {MAX_CAPACITY}]"),
            "batch_size": (1 <= self.batch_size <= 1_000_000, "must be in [1, 1000000]"),
            "learning_starts": (0 <= self.learning_starts <= MAX_STEPS,
                                f"must be in [0, {MAX_STEPS}]"),
            "train_freq": (1 <= self.train_freq <= MAX_STEPS, f"must be in [1, {MAX_STEPS}]"),
            "gradient_steps": (0 <= self.gradient_steps <= 10_000, "must be in [0, 10000]"),
            "gamma": (0.0 < self.gamma < 1.0, "must be in (0, 1)"),
            "lr": (0.0 < self.lr < 1.0 and math.isfinite(self.lr), "must be in (0, 1)"),
            "hidden": (len(self.hidden) >= 1 and all(1 <= h <= 65_536 for h in self.hidden),
                       "must be one or more widths in [1, 65536]"),
            "max_episode_steps": (self.max_episode_steps is None
                                  or 1 <= self.max_episode_steps <= MAX_STEPS,
                                  f"must be in [1, {MAX_STEPS}]"),
            "train_episode_steps": (self.train_episode_steps is None
                                    or 1 <= self.train_episode_steps <= MAX_STEPS,
                                    f"must be in [1, {MAX_STEPS}]"),
            "torch_threads": (1 <= self.torch_threads <= 256, "must be in [1, 256]"),
            "check_every": (0 <= self.check_every <= MAX_STEPS, f"must be in [0, {MAX_STEPS}]"),
            "check_episodes": (1 <= self.check_episodes <= 10_000, "must be in [1, 10000]"),
        })


@dataclass(frozen=True)
class DQNConfig(OffPolicyConfig):
    """Settings of :class:`DQN` (beside those of every neural agent)."""

    lr: float = 5e-4
    """Adam learning rate of the Q-network."""
    tau: float = 0.02
    """Target-network update: 1 copies it every target_update_interval updates; below 1,
    Polyak averaging with this weight at every update. On the image-grid toy of
    tests/test_neural_agents.py soft updates with 0.02 gave the optimal policy after 2000
    env steps on seeds 0, 1 and 2, periodic copies every 200 updates on one seed of four
    after 3000."""
    target_update_interval: int = 500
    """Updates between target-network copies (with tau = 1)."""
    epsilon_start: float = 1.0
    """Exploration rate after learning_starts."""
    epsilon_end: float = 0.05
    """Exploration rate after epsilon_decay_steps env steps (and from then on)."""
    epsilon_decay_steps: int = 20_000
    """Env steps over which epsilon decays linearly."""
    max_grad_norm: float = 10.0
    """Gradient norms are clipped to this."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_fields(self, {
            "tau": (0.0 < self.tau <= 1.0, "must be in (0, 1]"),
            "target_update_interval": (self.target_update_interval >= 1, "must be >= 1"),
            "epsilon_start": (0.0 <= self.epsilon_start <= 1.0, "must be in [0, 1]"),
            "epsilon_end": (0.0 <= self.epsilon_end <= self.epsilon_start,
                            "must be in [0, epsilon_start]"),
            "epsilon_decay_steps": (self.epsilon_decay_steps >= 0, "must be >= 0"),
            "max_grad_norm": (self.max_grad_norm > 0, "must be > 0"),
        })


@dataclass(frozen=True)
class TD3Config(OffPolicyConfig):
    """Settings of :class:`TD3` (beside those of every neural agent); the defaults are the
    paper's (Fujimoto et al. 2018, table 3), but for the smaller networks, the coverage
    starts and the actor's pre-activation penalty (each says why)."""

    coverage_starts: bool = True
    """Start each training episode at a random point and a random live DFA state (the
    random_start reset option of the rlaf envs; other envs ignore it); evaluation starts
    at the start state. On by default for TD3: online on BuildingBridgeContinuous-v0
    (seed 0) reached 100% greedy success by 50,000 env steps with it, and none in 38,500
    without, where the actor's action had collapsed to 0 away from the first subgoal."""
    train_episode_steps: int | None = 100
    """Step limit of a training episode from a coverage start the env takes (an env that
    ignores random_start trains on whole episodes from its own start); evaluations and
    checks keep max_episode_steps (500 on the continuous rlaf envs). With coverage starts a
    100-step limit spends a run's env steps on about five times as many episodes from as
    many random starts, where 500-step episodes often ended with the robot pressed into a
    wall or, in the warehouse, its battery spent. Measured (docs/results.md, "Tenth runs",
    100,000 env steps): the five runs of static, dynamic and crm that had ended failed at
    500 (crm on Building Bridge seed 1, Dungeon Quest seed 4 and the warehouse seed 3,
    dynamic on Dungeon Quest seed 2, static on the warehouse seed 1) ended solved with it,
    and with it every run of the three methods on the three tasks, seeds 0-4, ended
    solved: 45 of 45, against 40 of 45 at 500 ("Eleventh runs"). Its cost is wall time,
    between a few percent and about 30% here: two runs at a time, crm took 8.0-9.8 minutes
    and one static run 10.0; alone the slowest of them took 4.7-7.4 ("Twelfth runs")."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor (lr is the critics')."""
    tau: float = 0.005
    """Polyak weight of the target networks at each delayed update."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""
    policy_noise: float = 0.2
    """Std of the target policy smoothing noise, in normalised action units."""
    noise_clip: float = 0.5
    """Bound of the target policy smoothing noise, in normalised action units."""
    exploration_noise: float = 0.1
    """Std of the Gaussian exploration noise, in normalised action units."""
    pre_activation_weight: float = 0.003
    """Weight of a penalty on the squared pre-tanh action in the actor loss (as rlkit's
    policy_pre_activation_weight; 0 is the paper's TD3). With a sparse automaton reward
    the critics' first estimates have a random slope in the action; an actor that follows
    it saturates its tanh within a few hundred updates, where its gradient vanishes and it
    stays put. Where the critics' slope is small the penalty pulls the action to 0 instead,
    and a greedy robot stops for good (benchmarks/greedy_trace.py shows where). Measured
    (docs/results.md, "Second runs"): on the continuous grid worlds, seed 0 unless said,
    100,000 env steps, 5 of 8 runs (crm on Building Bridge, Dungeon Quest seeds 0 and 1 and
    the warehouse, static on Building Bridge) ended at greedy success 1.00 with 0.003 and 2
    of 8 with 0.03; on the 1-D toy of tests/test_neural_agents.py (3000 env steps, seeds
    0-5) 2 of 6 reached the optimum with 0.003, 5 of 6 with 0.03, none without."""

    check_every: int = 5_000
    """Agent env steps between checks of the greedy policy (0: none): a greedy episode of
    the learned actor from the start state, judged by the DFA; the run delivers (its
    evaluations, the final one, TD3.policy) the newest actor that passed one. The checks'
    env steps count on the clock: 1,099-9,000 of a default 100,000-step run (at most 9%,
    where nothing is solved). On for TD3 against the greedy flicker (a greedy policy from a
    fixed start that flips between solved and not long after it was first solved), which
    none of averaging, rate decay or a smaller penalty cured. Measured (docs/results.md,
    "Eighth runs", five seeds on Building Bridge, Dungeon Quest and the warehouse):
    dynamic ended solved in 13 of 15 runs against 9 of 15 without, crm in 9 of 15 against
    7, static in 14 of 15 as without ("Ninth runs"; 500-step training episodes then); one
    dynamic run the actor had ended solved ended failed, the checks' steps taken from its
    training."""

    lr_decay_steps: int = 0
    """Agent env steps over which both learning rates (lr, actor_lr) fall linearly to
    lr_end_fraction of their values, then stay there; 0: constant rates (the paper's).
    Meant against the greedy flicker of docs/results.md (a greedy policy from a fixed start
    that keeps flipping between solved and not long after it was first solved). Measured
    ("Sixth runs"): falling to 0 over 100,000 steps, 4 of 8 runs that had mostly failed
    ended solved against 1 of 8, but were solved in fewer of the evaluations from 50,000
    env steps on (0.26 against 0.36); so it is off."""
    lr_end_fraction: float = 0.1
    """The learning rates' fraction left after lr_decay_steps (with lr_decay_steps > 0)."""
    average_tau: float = 0.0
    """Polyak weight of an averaged copy of the actor, which is the greedy policy
    (evaluations, TD3.policy) when > 0; exploration and the critics' targets stay the
    actor's. The k-th actor update moves the copy by max(average_tau, 10 / (k + 10)): it
    starts as the actor, then spans about the last tenth of the updates until that is
    1/average_tau of them. 0: the actor itself (the paper's). Meant against the greedy
    flicker (a greedy policy from a fixed start that flips between solved and not long
    after it was first solved). Measured (docs/results.md, "Seventh runs", 13 runs, the
    averages evaluated beside the actor on the same training): plain averages ended
    solved in more runs than the actor (6 of 12 against 4 of 12 at weight 0.0003), but
    this form at 0.0001 in 2 of 7 against 3 of 7, and on one run the actor ended solved
    where every average failed; so it is off."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require_fields(self, {
            "lr_decay_steps": (0 <= self.lr_decay_steps <= MAX_STEPS,
                               f"must be in [0, {MAX_STEPS}]"),
            "lr_end_fraction": (0.0 <= self.lr_end_fraction <= 1.0, "must be in [0, 1]"),
            "actor_lr": (0.0 < self.actor_lr < 1.0, "must be in (0, 1)"),
            "pre_activation_weight": (self.pre_activation_weight >= 0.0, "must be >= 0"),
            "tau": (0.0 < self.tau <= 1.0, "must be in (0, 1]"),
            "average_tau": (0.0 <= self.average_tau <= 1.0, "must be in [0, 1]"),
            "policy_delay": (self.policy_delay >= 1, "must be >= 1"),
            "policy_noise": (self.policy_noise >= 0.0, "must be >= 0"),
            "noise_clip": (self.noise_clip >= 0.0, "must be >= 0"),
            "exploration_noise": (self.exploration_noise >= 0.0, "must be >= 0"),
        })
