"""Double DQN on the product MDP, for discrete actions and any observation space.

The neural route of discrete-action tasks (DESIGN 5, issue 12): a Q-network
``Q(obs, q, .)`` (:class:`~rlaf_learn.agents.encoders.Encoder` features, an
MLP head with one output per action) trained on replayed product transitions
with

- the double-DQN target (van Hasselt et al. 2016): the online network picks
  ``a* = argmax_a Q(s', q', a)``, the target network values it,
  ``y = r + gamma * (1 - done) * Q_target(s', q', a*)``;
- a target network updated softly (``tau < 1``, every update) or copied every
  ``target_update_interval`` updates (``tau = 1``);
- the Huber loss and gradient-norm clipping (Mnih et al. 2015);
- epsilon-greedy exploration decaying linearly from ``epsilon_start`` to
  ``epsilon_end`` over ``epsilon_decay_steps`` env steps;
- with ``counterfactual``, mini-batches drawn across every live DFA state
  (:meth:`~rlaf_learn.agents.replay.ReplayBuffer.sample`), as CRM does.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from rlaf_learn.agents.encoders import Encoder, mlp
from rlaf_learn.agents.neural_config import DQNConfig
from rlaf_learn.agents.off_policy import OffPolicyAgent
from rlaf_learn.agents.q_learning import greedy_actions
from rlaf_learn.agents.replay import RewardFn
from rlaf_learn.tasks.product import ProductWrapper
from rlaf_spec.errors import RlafError

__all__ = ["DQN", "DQNConfig", "QNetwork"]


class QNetwork(nn.Module):
    """``Q(obs, q, .)``: encoder features through an MLP, one output per action."""

    def __init__(self, encoder: Encoder, hidden: tuple[int, ...], n_actions: int) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = mlp([encoder.out_dim, *hidden, n_actions])

    def forward(self, x: torch.Tensor, images: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(self.encoder(x, images))


class DQN(OffPolicyAgent):
    """Double DQN over a :class:`~rlaf_learn.agents.replay.ReplayBuffer` of product transitions.

    ``product`` is a ``ProductWrapper(..., observation="dict")`` with a
    ``Discrete`` action space; ``reward_fn`` the method's reward.
    """

    config: DQNConfig

    def __init__(self, product: ProductWrapper, config: DQNConfig, reward_fn: RewardFn,
                 rng: np.random.Generator) -> None:
        if not isinstance(product.action_space, spaces.Discrete):
            raise RlafError(f"DQN needs a Discrete action space; got {product.action_space} "
                            "(use TD3 for a Box)")
        self.n_actions = int(product.action_space.n)
        self._action_start = int(product.action_space.start)
        super().__init__(product, config, reward_fn, rng)

    def _build(self) -> None:
        c = self.config
        self.q_net = QNetwork(Encoder(self.parts, self.dfa.states), c.hidden, self.n_actions)
        self.q_target = copy.deepcopy(self.q_net).requires_grad_(False)
        self.opt = torch.optim.Adam(self.q_net.parameters(), lr=c.lr, fused=True)

    def _action_storage(self) -> tuple[tuple[int, ...], Any]:
        return (), np.int64

    def _modules(self) -> dict[str, nn.Module]:
        return {"q": self.q_net, "q_target": self.q_target}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"q": self.opt}

    def _policy_net(self) -> nn.Module:
        return self.q_net

    def epsilon(self) -> float:
        """The exploration rate now (linear in env steps after learning_starts)."""
        c = self.config
        t = max(0, self.env_steps - c.learning_starts)
        frac = min(1.0, t / max(1, c.epsilon_decay_steps))
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def _random_action(self) -> int:
        return self._action_start + int(self.rng.integers(self.n_actions))

    def q_values(self, obs: dict[str, np.ndarray], q: np.ndarray) -> np.ndarray:
        """The learned ``Q(obs, q, .)`` of a batch of observation parts and DFA states,
        ``(B, A)``."""
        with torch.no_grad():
            return self.q_net(*self._inputs(obs, q)).numpy()

    def _greedy_batch(self, obs: dict[str, np.ndarray], q: np.ndarray) -> list[Any]:
        with torch.no_grad():  # the delivered policy's (greedy_net)
            values = self.greedy_net(*self._inputs(obs, q)).numpy()
        return (self._action_start + greedy_actions(values, np.zeros(values.shape))).tolist()

    def _act(self, obs: dict[str, np.ndarray], q: int, explore: bool) -> int:
        if explore and self.rng.random() < self.epsilon():
            return self._random_action()
        with torch.no_grad():
            values = (self.q_net if explore else self.greedy_net)(
                *self._input_one(obs, q)).numpy()
        # Exact ties (an untrained network's are rare, but a constant head has them)
        # broken by noise from the agent's generator only when exploring.
        noise = self.rng.random(values.shape) if explore else np.zeros(values.shape)
        return self._action_start + int(greedy_actions(values, noise)[0])

    def _update(self) -> None:
        c = self.config
        b = self.buffer.sample(c.batch_size, self.rng, c.counterfactual)
        x, img = self._inputs(b.obs, b.q)
        x2, img2 = self._inputs(b.next_obs, b.next_q)
        a = torch.from_numpy(b.action - self._action_start)
        reward = torch.from_numpy(b.reward).float()
        not_done = torch.from_numpy(~b.done).float()
        with torch.no_grad():
            best = self.q_net(x2, img2).argmax(dim=1, keepdim=True)
            v2 = self.q_target(x2, img2).gather(1, best).squeeze(1)
            y = reward + c.gamma * not_done * v2
        pred = self.q_net(x, img).gather(1, a.unsqueeze(1)).squeeze(1)
        loss = F.smooth_l1_loss(pred, y)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.q_net.parameters(), c.max_grad_norm)
        self.opt.step()
        with torch.no_grad():
            if c.tau < 1.0:
                target: list[torch.Tensor] = [*self.q_target.parameters()]
                online: list[torch.Tensor] = [*self.q_net.parameters()]
                torch._foreach_lerp_(target, online, c.tau)
            elif (self.n_updates + 1) % c.target_update_interval == 0:
                self.q_target.load_state_dict(self.q_net.state_dict())
