"""TD3 (Fujimoto, van Hoof and Meger 2018) on the product MDP, for ``Box`` actions.

The continuous-action agent (DESIGN 5, issue 11), written for this project
from the paper:

- *twin critics* ``Q1, Q2(obs, q, a)``; the target is the smaller of the two
  target critics, ``y = r + gamma * (1 - done) * min_i Q_i'(s', q', a')``;
- *target policy smoothing*: ``a' = clip(mu'(s', q') + clip(N(0, policy_noise),
  -noise_clip, noise_clip), -1, 1)``;
- *delayed policy updates*: the actor and both target networks move once
  every ``policy_delay`` critic updates, the actor by ascending ``Q1(s, q,
  mu(s, q))``, the targets by Polyak averaging with weight ``tau``;
- *exploration*: Gaussian noise ``N(0, exploration_noise)`` on the actor's
  action, and uniformly random actions for the first ``learning_starts`` steps.

Actions are handled in the normalised box ``[-1, 1]^n`` (the actor ends in
``tanh``; noise scales are in those units, as in the paper, whose actions were
in [-1, 1]) and mapped to the env's ``Box`` bounds only when acting; the
replay buffer stores the env action.

Where the speed over stable-baselines3 comes from (``benchmarks/td3_bench.py``):
the two critics are one :class:`~rlaf_learn.agents.encoders.EnsembleMLP` (two
independent MLPs run as one batched product); each Adam step is one call of
torch's fused Adam kernel on the gradients :func:`torch.autograd.grad` returns
(:func:`fused_adam_step`: no ``.grad`` fields to fill and clear, none of
``Optimizer.step``'s per-call bookkeeping); the target update is one
``_foreach_lerp_``; the actor loss is differentiated for the actor's parameters
only; the ReLUs work in place; an update runs with denormal floats flushed to
zero (:func:`flush_denormals`); and sampling has no per-transition Python.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from rlaf_learn.agents.encoders import Encoder, EnsembleMLP, mlp
from rlaf_learn.agents.neural_config import TD3Config
from rlaf_learn.agents.off_policy import OffPolicyAgent
from rlaf_learn.agents.replay import RewardFn
from rlaf_learn.tasks.product import ProductWrapper
from rlaf_spec.errors import RlafError

__all__ = ["TD3", "Actor", "TD3Config", "TwinCritic", "average_weight", "flush_denormals",
           "fused_adam_step"]


class Actor(nn.Module):
    """``mu(obs, q) = tanh(pre(obs, q))`` in ``[-1, 1]^n``: encoder features, an MLP, ``tanh``."""

    def __init__(self, encoder: Encoder, hidden: tuple[int, ...], n_actions: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = mlp([encoder.out_dim, *hidden, n_actions])

    def pre(self, x: torch.Tensor, images: dict[str, torch.Tensor]) -> torch.Tensor:
        """The action before ``tanh``."""
        return self.head(self.encoder(x, images))

    def forward(self, x: torch.Tensor, images: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.tanh(self.head(self.encoder(x, images)))


class TwinCritic(nn.Module):
    """``(Q1, Q2)(obs, q, a)`` as ``(2, B)``: one encoder, two independent MLP heads."""

    def __init__(self, encoder: Encoder, hidden: tuple[int, ...], n_actions: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.heads = EnsembleMLP(2, [encoder.out_dim + n_actions, *hidden, 1])

    def forward(self, x: torch.Tensor, images: dict[str, torch.Tensor], a: torch.Tensor
                ) -> torch.Tensor:
        return self.heads(torch.cat([self.encoder(x, images), a], dim=1)).squeeze(-1)

    def q1(self, x: torch.Tensor, images: dict[str, torch.Tensor], a: torch.Tensor
           ) -> torch.Tensor:
        """The first critic alone, ``(B,)``."""
        return self.heads.member(0, torch.cat([self.encoder(x, images), a],
                                              dim=1)).squeeze(-1)


@contextmanager
def flush_denormals() -> Iterator[None]:
    """Compute with denormal floats flushed to zero (``torch.set_flush_denormal``), then
    switch that off again.

    Adam's first moment of a weight whose gradient is zero (a dead ReLU unit, an
    input feature that is always 0) decays by ``beta1`` a step and reaches the
    denormal range (below 1.2e-38) after about 800 updates; on x86 every
    operation that reads one is several times slower (one critic Adam step:
    340 us with 16% of its moments denormal, 81 us flushed, measured alone). The
    flag is per thread and the agent computes on one by default (``torch_threads=1``),
    so this covers all of an update (with more threads, the calling thread's share);
    it changes nothing but numbers below 1.2e-38.
    The rest of the process (another library's training in it, as in the
    benchmark) computes as before, since the flag is off again afterwards.
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


def fused_adam_step(opt: torch.optim.Adam, grads: Sequence[torch.Tensor]) -> None:
    """One step of ``opt`` (a ``torch.optim.Adam(..., fused=True)`` of one parameter group,
    no weight decay, no amsgrad) with ``grads``, one per parameter in the group's order.

    The same kernel call and the same state (``step``, ``exp_avg``, ``exp_avg_sq``,
    checkpointed as ``opt.state_dict()``) as ``opt.step()``, so the same numbers, without
    its per-call Python: the gradients come straight from :func:`torch.autograd.grad`
    rather than through each parameter's ``.grad``.
    """
    group = opt.param_groups[0]
    params: list[torch.Tensor] = group["params"]
    if not opt.state:  # as Adam's first step makes it (a float32 step for the fused kernel)
        for p in params:
            opt.state[p] = {"step": torch.zeros((), dtype=torch.float32),
                            "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                            "exp_avg_sq": torch.zeros_like(p,
                                                           memory_format=torch.preserve_format)}
    states = [opt.state[p] for p in params]
    steps = [st["step"] for st in states]
    beta1, beta2 = group["betas"]
    with torch.no_grad():
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(params, list(grads), [st["exp_avg"] for st in states],
                           [st["exp_avg_sq"] for st in states], [], steps, amsgrad=False,
                           lr=group["lr"], beta1=beta1, beta2=beta2, weight_decay=0.0,
                           eps=group["eps"], maximize=False, grad_scale=None, found_inf=None)


#: The averaged actor's weight at its k-th update is at least AVERAGE_WARMUP / (k + AVERAGE_WARMUP).
AVERAGE_WARMUP = 10


def average_weight(average_tau: float, k: int) -> float:
    """The averaged actor's Polyak weight at the actor update after ``k`` others:
    ``max(average_tau, W / (k + W))`` with ``W`` = :data:`AVERAGE_WARMUP`, so the first
    copies the actor and the average spans about the last ``1 / W`` of the updates until
    that is ``1 / average_tau`` of them (an average from the start would keep the random
    initial actor in it for thousands of updates)."""
    return max(average_tau, AVERAGE_WARMUP / (k + AVERAGE_WARMUP))


class TD3(OffPolicyAgent):
    """TD3 over a :class:`~rlaf_learn.agents.replay.ReplayBuffer` of product transitions.

    ``product`` is a ``ProductWrapper(..., observation="dict")`` with a
    bounded ``Box`` action space; ``reward_fn`` the method's reward.
    """

    config: TD3Config

    def __init__(self, product: ProductWrapper, config: TD3Config, reward_fn: RewardFn,
                 rng: np.random.Generator) -> None:
        space = product.action_space
        if not isinstance(space, spaces.Box) or not space.is_bounded("both"):
            raise RlafError(f"TD3 needs a bounded Box action space; got {space} "
                            "(use DQN for Discrete actions)")
        self._low = space.low.astype(np.float64).ravel()
        self._high = space.high.astype(np.float64).ravel()
        self._shape = tuple(space.shape)
        self._dtype = space.dtype
        self.n_actions = self._low.size
        super().__init__(product, config, reward_fn, rng)
        mid, half = (self._low + self._high) / 2, (self._high - self._low) / 2
        self._mid_t = torch.tensor(mid, dtype=torch.float32)
        self._inv_half_t = torch.tensor(1 / np.where(half > 0, half, 1.0), dtype=torch.float32)
        self._mid, self._half = mid, half

    def _build(self) -> None:
        c = self.config
        self.actor = Actor(Encoder(self.parts, self.dfa.states), c.hidden, self.n_actions)
        self.critic = TwinCritic(Encoder(self.parts, self.dfa.states), c.hidden, self.n_actions)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=c.lr, fused=True)
        self._actor_params: list[torch.Tensor] = [*self.actor.parameters()]
        self._critic_params = list(self.critic.parameters())
        self._online: list[torch.Tensor] = [*self.actor.parameters(),
                                             *self.critic.parameters()]
        self._target: list[torch.Tensor] = [*self.actor_target.parameters(),
                                             *self.critic_target.parameters()]
        # The learned greedy policy: the actor, or its Polyak average (average_tau); the
        # one delivered is greedy_net (a checked copy of it, check_every).
        self.actor_average = (copy.deepcopy(self.actor).requires_grad_(False)
                              if c.average_tau > 0 else None)
        self.greedy_actor = self.actor if self.actor_average is None else self.actor_average
        self._average: list[torch.Tensor] = ([] if self.actor_average is None
                                             else [*self.actor_average.parameters()])

    def load(self, state: dict[str, Any], arrays: dict[str, np.ndarray],
             tensors: dict[str, torch.Tensor]) -> None:
        if self.actor_average is not None and not any(k.startswith("actor_average.")
                                                      for k in tensors):
            # A checkpoint of a run without the average (older, or average_tau 0): the
            # average starts from the restored actor.
            tensors = tensors | {"actor_average." + k[len("actor."):]: v
                                 for k, v in tensors.items() if k.startswith("actor.")}
        super().load(state, arrays, tensors)

    def _action_storage(self) -> tuple[tuple[int, ...], Any]:
        return self._shape, np.float32

    def _modules(self) -> dict[str, nn.Module]:
        out = {"actor": self.actor, "critic": self.critic, "actor_target": self.actor_target,
               "critic_target": self.critic_target}
        if self.actor_average is not None:
            out["actor_average"] = self.actor_average
        return out

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_opt, "critic": self.critic_opt}

    def _policy_net(self) -> nn.Module:
        return self.greedy_actor

    def _to_env(self, u: np.ndarray) -> np.ndarray:
        return np.asarray(self._mid + self._half * u, dtype=self._dtype).reshape(self._shape)

    def _random_action(self) -> np.ndarray:
        return self._to_env(self.rng.uniform(-1.0, 1.0, self.n_actions))

    def policy(self, obs: dict[str, np.ndarray], q: np.ndarray) -> np.ndarray:
        """The greedy actions ``mu(obs, q)`` of a batch (the delivered policy,
        :attr:`greedy_net`), in env units ``(B, n)``."""
        with torch.no_grad():
            u = self.greedy_net(*self._inputs(obs, q)).numpy()
        return self._mid + self._half * u

    def _greedy_batch(self, obs: dict[str, np.ndarray], q: np.ndarray) -> list[Any]:
        with torch.no_grad():
            u = self.greedy_net(*self._inputs(obs, q)).numpy()
        return [self._to_env(row) for row in u]

    def _act(self, obs: dict[str, np.ndarray], q: int, explore: bool) -> np.ndarray:
        actor = self.actor if explore else self.greedy_net
        with torch.no_grad():
            u = actor(*self._input_one(obs, q)).numpy()[0]
        if explore and self.config.exploration_noise > 0:
            u = np.clip(u + self.rng.normal(0.0, self.config.exploration_noise, u.shape),
                        -1.0, 1.0)
        return self._to_env(u)

    def _update(self) -> None:
        with flush_denormals():
            self._update_batch()

    def average_weight(self, k: int) -> float:
        """:func:`average_weight` with this agent's ``average_tau``."""
        return average_weight(self.config.average_tau, k)

    def lr_scale(self) -> float:
        """The learning rates' factor at the agent's env steps so far (``lr_decay_steps``)."""
        c = self.config
        if c.lr_decay_steps == 0:
            return 1.0
        done = min(1.0, self.env_steps / c.lr_decay_steps)
        return 1.0 - (1.0 - c.lr_end_fraction) * done

    def _update_batch(self) -> None:
        c = self.config
        if c.lr_decay_steps:  # a function of env_steps alone: a resumed run is the same
            scale = self.lr_scale()
            self.critic_opt.param_groups[0]["lr"] = c.lr * scale
            self.actor_opt.param_groups[0]["lr"] = c.actor_lr * scale
        b = self.buffer.sample(c.batch_size, self.rng, c.counterfactual)
        x, img = self._inputs(b.obs, b.q)
        x2, img2 = self._inputs(b.next_obs, b.next_q)
        a = (torch.from_numpy(b.action).reshape(-1, self.n_actions) - self._mid_t) \
            * self._inv_half_t
        reward = torch.from_numpy(b.reward).float()
        not_done = torch.from_numpy(~b.done).float()
        with torch.no_grad():
            noise = (torch.randn(a.shape, generator=self.torch_rng) * c.policy_noise).clamp_(
                -c.noise_clip, c.noise_clip)
            a2 = (self.actor_target(x2, img2) + noise).clamp_(-1.0, 1.0)
            v2 = self.critic_target(x2, img2, a2).min(dim=0).values
            y = reward + c.gamma * not_done * v2
        critic_loss = (self.critic(x, img, a) - y).pow(2).mean(dim=1).sum()
        fused_adam_step(self.critic_opt, torch.autograd.grad(critic_loss, self._critic_params))
        if (self.n_updates + 1) % c.policy_delay == 0:
            pre = self.actor.pre(x, img)
            actor_loss = -self.critic.q1(x, img, torch.tanh(pre)).mean()
            if c.pre_activation_weight > 0:
                actor_loss = actor_loss + c.pre_activation_weight * pre.pow(2).mean()
            # Gradients for the actor only: the critics' weight gradients of this loss
            # would be thrown away, so they are never computed.
            fused_adam_step(self.actor_opt, torch.autograd.grad(actor_loss, self._actor_params))
            with torch.no_grad():
                torch._foreach_lerp_(self._target, self._online, c.tau)
                if self._average:
                    k = (self.n_updates + 1) // c.policy_delay - 1  # earlier actor updates
                    torch._foreach_lerp_(self._average, self._actor_params,
                                         self.average_weight(k))
