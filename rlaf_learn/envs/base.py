"""What every rlaf environment offers: labels, distances, and (if discrete) a tabular model.

Environments know nothing of DFAs (the product wrapper in
:mod:`rlaf_learn.tasks.product` couples them). Each one has

- ``task``: the name of its default spec (``specs/<task>.ltl``),
- ``props``: the propositions its labelling function can make true,
- ``labels()``: the set of propositions true in the current state (also in
  ``info["labels"]`` after ``reset`` and ``step``); at most one holds at a time,
- ``distance(prop)``: distance from the current state to the nearest state
  where ``prop`` holds (steps on the state graph for discrete envs, so
  shortest paths around obstacles on grids; Euclidean in the plane),
- ``reset(options={"state": s})`` / ``reset(options={"random_start": True})``:
  start from a given or a uniformly random valid state (the coverage
  distribution of DESIGN 5.1), drawn from ``self.np_random``.

Discrete environments (:class:`TabularEnv`) are deterministic and carry their
whole model as arrays in a :class:`TabularModel`, so that the product MDP, the
tabular agents and the exact planner work on arrays.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rlaf_spec.errors import RlafError

__all__ = ["DISTANCES", "LabelledEnv", "TabularEnv", "TabularModel", "graph_distances"]

#: The kinds of distance a subtask score can use (DESIGN 5): shortest paths on the env's
#: state graph, straight lines or city blocks between the states' positions, or none.
DISTANCES = ("graph", "euclidean", "manhattan", "none")


def graph_distances(transitions: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Fewest steps from each state to a target state under ``transitions[s, a]``.

    Breadth-first search backwards from ``targets`` (a boolean mask); states
    that cannot reach a target get ``inf``.

    >>> t = np.array([[1, 0], [2, 0], [2, 1]])  # a 3-state chain: right, left
    >>> graph_distances(t, np.array([False, False, True])).tolist()
    [2.0, 1.0, 0.0]
    """
    n = transitions.shape[0]
    preds: list[list[int]] = [[] for _ in range(n)]
    for s, row in enumerate(transitions.tolist()):
        for s2 in set(row):
            preds[s2].append(s)
    dist = np.full(n, np.inf)
    queue = deque(int(s) for s in np.flatnonzero(targets))
    dist[list(queue)] = 0.0
    while queue:
        s = queue.popleft()
        for p in preds[s]:
            if dist[p] == np.inf:
                dist[p] = dist[s] + 1
                queue.append(p)
    return dist


def _reachable(transitions: np.ndarray, start: int) -> np.ndarray:
    seen = np.zeros(transitions.shape[0], dtype=bool)
    seen[start] = True
    stack = [start]
    while stack:
        for s2 in transitions[stack.pop()].tolist():
            if not seen[s2]:
                seen[s2] = True
                stack.append(s2)
    return seen


@dataclass(frozen=True, eq=False)
class TabularModel:
    """The full model of a discrete environment, as arrays.

    A stochastic model (an enumerated user env, :mod:`rlaf_learn.tasks.enumerate`)
    has ``transitions[s, a, k]``, the possible next states, and ``probs[s, a, k]``
    their probabilities; ``probs`` is ``None`` for a deterministic model (all
    the rlaf environments), whose arrays are as follows.

    ``transitions[s, a]`` is the next state; ``label_ids[s]`` indexes
    ``label_sets`` (``label_sets[0]`` is the empty set), so the labels of
    ``s`` are ``label_sets[label_ids[s]]``; ``features[s]`` is the feature
    vector of ``s`` for networks; ``valid_states`` lists the states reachable
    from ``initial`` (a coverage distribution draws from them);
    ``distances[p][s]`` is the fewest steps from ``s`` to a state where ``p``
    holds (``inf`` if none is reachable); ``positions[s]``, where the env has
    them, are the coordinates of ``s`` in units of one move (grid cells, a
    terrain position), for the straight-line distances of :meth:`distances_of`.
    """

    props: tuple[str, ...]
    transitions: np.ndarray
    label_ids: np.ndarray
    label_sets: tuple[frozenset[str], ...]
    initial: int
    features: np.ndarray
    valid_states: np.ndarray
    probs: np.ndarray | None = None
    distances: Mapping[str, np.ndarray] = field(default_factory=dict)
    positions: np.ndarray | None = None

    @classmethod
    def build(
        cls,
        props: Sequence[str],
        transitions: np.ndarray,
        state_labels: Sequence[frozenset[str]],
        initial: int,
        features: np.ndarray,
        positions: np.ndarray | None = None,
    ) -> TabularModel:
        """Index the label sets, compute distances, freeze the arrays.

        The valid states are those reachable from ``initial``.
        """
        label_sets: list[frozenset[str]] = [frozenset()]
        index: dict[frozenset[str], int] = {frozenset(): 0}
        ids = np.empty(len(state_labels), dtype=np.int64)
        for s, lab in enumerate(state_labels):
            if lab not in index:
                index[lab] = len(label_sets)
                label_sets.append(lab)
            ids[s] = index[lab]
        trans = np.ascontiguousarray(transitions, dtype=np.int64)
        valid_states = np.flatnonzero(_reachable(trans, int(initial)))
        dists = {
            p: graph_distances(trans, np.array([p in lab for lab in state_labels]))
            for p in props
        }
        if positions is not None:
            positions = np.array(positions, dtype=np.float64).reshape(len(state_labels), -1)
        for arr in (trans, ids, features, valid_states, *dists.values(),
                    *([] if positions is None else [positions])):
            arr.setflags(write=False)
        return cls(
            props=tuple(props),
            transitions=trans,
            label_ids=ids,
            label_sets=tuple(label_sets),
            initial=int(initial),
            features=np.asarray(features, dtype=np.float32),
            valid_states=np.asarray(valid_states, dtype=np.int64),
            distances=dists,
            positions=positions,
        )

    def distances_of(self, kind: str) -> Mapping[str, np.ndarray]:
        """``{prop: (S,) distances}`` of one of :data:`DISTANCES` to the nearest state where
        ``prop`` holds: ``graph`` is :attr:`distances`; ``euclidean`` and ``manhattan``
        measure between :attr:`positions`, ignoring obstacles (what an env without a
        shortest-path oracle can still give); ``none`` is 0 everywhere.

        >>> t = np.array([[0, 1], [0, 2], [1, 2]])
        >>> m = TabularModel.build(("g",), t, [frozenset(), frozenset(), frozenset({"g"})], 0,
        ...                        np.zeros((3, 1)), positions=[[0, 0], [1, 0], [1, 1]])
        >>> [m.distances_of(k)["g"].round(3).tolist() for k in ("graph", "euclidean", "manhattan")]
        [[2.0, 1.0, 0.0], [1.414, 1.0, 0.0], [2.0, 1.0, 0.0]]
        """
        if kind == "graph":
            return self.distances
        if kind == "none":
            return {p: np.zeros(self.n_states) for p in self.props}
        if kind not in DISTANCES:
            raise RlafError(f"unknown distance {kind!r}; choose one of {', '.join(DISTANCES)}")
        if self.positions is None:
            raise RlafError(f"--distance {kind} needs the states' positions, which this env's "
                            "model does not have; use --distance graph or none")
        pos = self.positions
        out = {}
        for p in self.props:
            targets = pos[self.holds(p)]
            if not targets.size:
                out[p] = np.full(self.n_states, np.inf)
                continue
            diff = np.abs(pos[:, None, :] - targets[None, :, :])
            d = np.sqrt((diff ** 2).sum(-1)) if kind == "euclidean" else diff.sum(-1)
            # Straight lines ignore walls, but not what cannot be reached at all.
            out[p] = np.where(np.isfinite(self.distances[p]), d.min(axis=1), np.inf)
        return out

    @property
    def n_states(self) -> int:
        """Number of states (the size of the ``Discrete`` observation space)."""
        return int(self.transitions.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return int(self.transitions.shape[1])

    @property
    def stochastic(self) -> bool:
        """Whether a (state, action) can lead to more than one state (:attr:`probs`)."""
        return self.probs is not None

    def labels(self, s: int) -> frozenset[str]:
        """The propositions true in state ``s``."""
        return self.label_sets[int(self.label_ids[s])]

    def holds(self, prop: str) -> np.ndarray:
        """``(S,)`` bool: the states where ``prop`` is true."""
        return np.array([prop in lab for lab in self.label_sets])[self.label_ids]


class LabelledEnv(gym.Env[Any, Any]):
    """Base of the rlaf environments: a labelling function and a distance hook."""

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}

    #: Name of the default spec, ``specs/<task>.ltl``.
    task: str = ""
    #: The propositions the labelling function can make true.
    props: tuple[str, ...] = ()

    def labels(self) -> frozenset[str]:
        """The propositions true in the current state."""
        raise NotImplementedError

    def distance(self, prop: str) -> float:
        """Distance from the current state to the nearest state where ``prop`` holds."""
        raise NotImplementedError

    def _check_prop(self, prop: str) -> None:
        if prop not in self.props:
            raise KeyError(f"{prop!r} is not a proposition of {type(self).__name__}; "
                           f"expected one of {', '.join(self.props)}")

    def render(self) -> Any:
        """``render_mode="ansi"``: :meth:`render_text`; ``"rgb_array"``: :meth:`render_rgb`."""
        if self.render_mode == "ansi":
            return self.render_text()
        if self.render_mode == "rgb_array":
            return self.render_rgb()
        return None

    def render_text(self) -> str:
        """The current state as text (each environment draws its own)."""
        raise NotImplementedError

    def render_rgb(self, cell: int = 24) -> np.ndarray:
        """The current state as an RGB image (each environment draws its own)."""
        raise NotImplementedError

    def _check_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not supported; "
                             f"use one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode


class TabularEnv(LabelledEnv):
    """A deterministic discrete environment run from its :class:`TabularModel`.

    Observation: ``Discrete(n_states)``, the state index; the feature vector of
    a state is ``model.features[s]`` (also ``info["features"]``, and
    :meth:`features`). Reward is always 0: the task, and so the reward, comes
    from the spec through the product wrapper. The episode never terminates on
    its own; the registration's ``max_episode_steps`` truncates it.
    """

    model: TabularModel

    def _init_spaces(self, model: TabularModel) -> None:
        self.model = model
        self.observation_space = spaces.Discrete(model.n_states)
        self.action_space = spaces.Discrete(model.n_actions)
        self.state = model.initial

    def features(self, s: int | None = None) -> np.ndarray:
        """The feature vector of state ``s`` (default: the current state)."""
        return self.model.features[self.state if s is None else int(s)]

    def labels(self) -> frozenset[str]:
        return self.model.labels(self.state)

    def distance(self, prop: str) -> float:
        """Fewest steps from the current state to a state where ``prop`` holds."""
        self._check_prop(prop)
        return float(self.model.distances[prop][self.state])

    def _info(self) -> dict[str, Any]:
        return {"labels": self.labels(), "features": self.features().copy()}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        if "state" in options:
            s = int(options["state"])
            if not 0 <= s < self.model.n_states:
                raise ValueError(
                    f"options['state']={s} is out of range 0..{self.model.n_states - 1}")
            self.state = s
        elif options.get("random_start"):
            self.state = int(self.np_random.choice(self.model.valid_states))
        else:
            self.state = self.model.initial
        return self.state, self._info()

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < self.model.n_actions:
            raise ValueError(f"action {action!r} is not in 0..{self.model.n_actions - 1}")
        self.state = int(self.model.transitions[self.state, a])
        return self.state, 0.0, False, False, self._info()
