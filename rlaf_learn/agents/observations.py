"""Observations as named numpy parts: what the replay buffer stores and the encoders read.

The neural agents (:mod:`~rlaf_learn.agents.dqn`, :mod:`~rlaf_learn.agents.td3`)
accept any gymnasium observation space. :func:`obs_parts` reads the space once
and splits it into *parts*, each a fixed-shape numpy array with one way of
being encoded:

==================  ===========================================================
``box``             a ``Box`` that is not an image: flattened floats, scaled to
                    [-1, 1] where both bounds are finite
``image``           a ``uint8`` ``Box`` of shape ``(H, W, C)``, ``C`` in 1..4:
                    a small CNN (:mod:`~rlaf_learn.agents.encoders`)
``discrete``        a ``Discrete``: one-hot
``multidiscrete``   a ``MultiDiscrete``: one one-hot per component
``multibinary``     a ``MultiBinary``: 0/1 floats
==================  ===========================================================

``Dict`` and ``Tuple`` spaces are split by parts (``"key/0"`` paths). Parts no
fixed-size array can hold (``Text``, ``Graph``, ``Sequence``, ...) are dropped
with *one* warning that names all of them, so an env with a mission string
trains on the rest of its observation. This module needs numpy only; torch
enters with the encoders.

>>> from gymnasium import spaces
>>> parts = obs_parts(spaces.Dict({"pos": spaces.Box(0, 1, (2,)), "key": spaces.Discrete(3)}))
>>> [(p.path, p.kind, p.width) for p in parts.parts]
[('key', 'discrete', 3), ('pos', 'box', 2)]
>>> {k: v.tolist() for k, v in parts.split({"pos": [0.5, 1.0], "key": 2}).items()}
{'key': 2, 'pos': [0.5, 1.0]}
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from gymnasium import spaces

__all__ = ["DroppedPartsWarning", "ObsParts", "Part", "PartKind", "obs_parts"]

PartKind = Literal["box", "image", "discrete", "multidiscrete", "multibinary"]


class DroppedPartsWarning(UserWarning):
    """Parts of an observation space that no network input can represent were dropped."""


@dataclass(frozen=True)
class Part:
    """One encodable part of an observation: where it is, how it is stored and encoded."""

    path: str
    """``""`` for a whole (non-composite) observation, else keys/indices joined by ``/``."""
    kind: PartKind
    shape: tuple[int, ...]
    """Shape of one stored value (``()`` for ``discrete``)."""
    dtype: np.dtype[Any]
    """Storage dtype (uint8 images stay uint8 in the replay buffer)."""
    low: np.ndarray | None = field(default=None, repr=False)
    """``box``: flat lower bounds; ``discrete``/``multidiscrete``: the start value(s)."""
    high: np.ndarray | None = field(default=None, repr=False)
    """``box``: flat upper bounds; ``discrete``/``multidiscrete``: the number(s) of values."""

    @property
    def width(self) -> int:
        """Number of features this part gives an MLP (images: pixels, for information)."""
        if self.kind == "discrete":
            return int(self.high)  # type: ignore[arg-type]
        if self.kind == "multidiscrete":
            return int(np.sum(self.high))  # type: ignore[arg-type]
        return int(np.prod(self.shape, dtype=np.int64))


def _is_image(space: spaces.Box) -> bool:
    return (space.dtype == np.uint8 and len(space.shape) == 3 and 1 <= space.shape[2] <= 4
            and bool(np.all(space.low == 0)) and bool(np.all(space.high == 255)))


def _walk(space: spaces.Space[Any], path: str, dropped: list[str]) -> Iterator[Part]:
    if isinstance(space, spaces.Dict):
        for key, sub in space.spaces.items():
            yield from _walk(sub, f"{path}/{key}" if path else str(key), dropped)
    elif isinstance(space, spaces.Tuple):
        for i, sub in enumerate(space.spaces):
            yield from _walk(sub, f"{path}/{i}" if path else str(i), dropped)
    elif isinstance(space, spaces.Box):
        if _is_image(space):
            yield Part(path, "image", tuple(space.shape), np.dtype(np.uint8))
        else:
            yield Part(path, "box", tuple(space.shape), np.dtype(np.float32),
                       space.low.astype(np.float64).ravel(), space.high.astype(np.float64).ravel())
    elif isinstance(space, spaces.Discrete):
        yield Part(path, "discrete", (), np.dtype(np.int64), np.array(int(space.start)),
                   np.array(int(space.n)))
    elif isinstance(space, spaces.MultiDiscrete):
        yield Part(path, "multidiscrete", tuple(space.shape), np.dtype(np.int64),
                   np.asarray(space.start, dtype=np.int64).ravel(),
                   np.asarray(space.nvec, dtype=np.int64).ravel())
    elif isinstance(space, spaces.MultiBinary):
        yield Part(path, "multibinary", tuple(np.atleast_1d(space.shape)), np.dtype(np.float32))
    else:
        dropped.append(f"{path or '<observation>'} ({type(space).__name__})")


@dataclass(frozen=True)
class ObsParts:
    """The encodable parts of an observation space (from :func:`obs_parts`)."""

    space: spaces.Space[Any] = field(repr=False)
    parts: tuple[Part, ...]
    dropped: tuple[str, ...]
    """The parts left out, as ``"path (SpaceType)"``."""

    def split(self, obs: Any) -> dict[str, np.ndarray]:
        """One observation as ``{path: array}`` in each part's storage dtype and shape."""
        out = {}
        for p in self.parts:
            value = obs
            for key in p.path.split("/") if p.path else ():
                value = value[int(key)] if isinstance(value, tuple | list) else value[key]
            out[p.path] = np.asarray(value, dtype=p.dtype).reshape(p.shape)
        return out

    @property
    def images(self) -> tuple[Part, ...]:
        """The image parts (a CNN reads them)."""
        return tuple(p for p in self.parts if p.kind == "image")

    def flat_width(self, n_dfa_states: int) -> int:
        """Width of :meth:`features`."""
        return n_dfa_states + sum(p.width for p in self.parts if p.kind != "image")

    def features(self, obs: dict[str, np.ndarray], q: np.ndarray, n_dfa_states: int
                 ) -> np.ndarray:
        """The MLP input of a batch: every non-image part (``box`` scaled to [-1, 1] where
        both bounds are finite, one-hot ``discrete``/``multidiscrete``, 0/1
        ``multibinary``), then the one-hot DFA state; float32 ``(B, flat_width)``.

        In numpy, once a batch, rather than in torch inside every network's forward
        (TD3 runs five of them an update): the cheaper place on a CPU.
        """
        b = q.shape[0]
        feats = [_flat_feature(p, obs[p.path]) for p in self.parts if p.kind != "image"]
        onehot = np.zeros((b, n_dfa_states), np.float32)
        onehot[np.arange(b), q] = 1.0
        feats.append(onehot)
        return feats[0] if len(feats) == 1 else np.concatenate(feats, axis=1)


def _flat_feature(p: Part, x: np.ndarray) -> np.ndarray:
    b = x.shape[0]
    if p.kind == "box":
        lo, hi = p.low, p.high
        assert lo is not None and hi is not None
        finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        lo, hi = np.where(finite, lo, -1.0), np.where(finite, hi, 1.0)  # unbounded: as it is
        return ((x.reshape(b, -1) - (lo + hi) / 2) / ((hi - lo) / 2)).astype(np.float32)
    if p.kind == "discrete":
        out = np.zeros((b, int(p.high)), np.float32)  # type: ignore[arg-type]
        out[np.arange(b), x.reshape(b) - int(p.low)] = 1.0  # type: ignore[arg-type]
        return out
    if p.kind == "multidiscrete":
        assert p.low is not None and p.high is not None
        offsets = np.concatenate([[0], np.cumsum(p.high)[:-1]]) - p.low
        out = np.zeros((b, p.width), np.float32)
        out[np.arange(b)[:, None], x.reshape(b, -1) + offsets] = 1.0
        return out
    return x.reshape(b, -1).astype(np.float32)  # multibinary


def obs_parts(space: spaces.Space[Any], warn: bool = True) -> ObsParts:
    """Split ``space`` into encodable parts; warn once, naming every part dropped.

    Raises ``ValueError`` when nothing is left to encode (the message names
    what was dropped): the DFA state alone cannot drive a policy.
    """
    dropped: list[str] = []
    parts = tuple(_walk(space, "", dropped))
    if not parts:
        raise ValueError(f"observation space {space} has no part a network can take "
                         f"(dropped: {', '.join(dropped)})")
    if dropped and warn:
        warnings.warn(f"observation parts dropped (no fixed-size encoding): {', '.join(dropped)}",
                      DroppedPartsWarning, stacklevel=2)
    return ObsParts(space, parts, tuple(dropped))
