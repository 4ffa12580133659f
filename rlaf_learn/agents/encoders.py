"""Torch encoders of product observations, and the small networks the neural agents share.

:class:`Encoder` turns the parts of an observation
(:func:`~rlaf_learn.agents.observations.obs_parts`) and the DFA state into one
feature vector: ``box`` parts scaled to [-1, 1] where their bounds are finite,
``discrete``/``multidiscrete`` parts one-hot, ``multibinary`` as 0/1,
``image`` parts through a small CNN, and the DFA state one-hot (DESIGN 5).
The CNN is sized for a 2-core CPU: 3x3 convolutions, 16 then 32 channels,
stride 2 only while the image is larger than 8x8 (so a 5x5 grid keeps every
cell), then a linear layer to :data:`CNN_FEATURES` features.

:func:`mlp` and :class:`EnsembleMLP` are the heads: a plain MLP, and ``K``
independent MLPs evaluated as one batched matrix product per layer (TD3's twin
critics in three ``baddbmm`` calls instead of six ``linear`` ones).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rlaf_learn.agents.observations import ObsParts, Part

__all__ = ["CNN_FEATURES", "Encoder", "EnsembleMLP", "as_tensors", "mlp"]

#: Features the CNN gives each image part.
CNN_FEATURES = 128


def as_tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """numpy arrays as tensors sharing their memory (no copy)."""
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in arrays.items()}


def mlp(sizes: Sequence[int], out_activation: nn.Module | None = None) -> nn.Sequential:
    """``Linear -> ReLU -> ... -> Linear`` through ``sizes`` (input first, output last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if out_activation is not None:
        layers.append(out_activation)
    return nn.Sequential(*layers)


class EnsembleMLP(nn.Module):
    """``k`` independent MLPs of the same sizes on the same input: ``(B, in) -> (k, B, out)``.

    Each member is initialised as ``nn.Linear`` would be (uniform in
    ``+-1/sqrt(fan_in)``), so it is the same model family as ``k`` separate
    :func:`mlp` networks, at a third of their kernel calls.
    """

    def __init__(self, k: int, sizes: Sequence[int]) -> None:
        super().__init__()
        self.k = k
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(a)
            self.weights.append(nn.Parameter(torch.empty(k, a, b).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(k, 1, b).uniform_(-bound, bound)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = x.unsqueeze(0).expand(self.k, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = torch.relu(h)
        return h

    def member(self, i: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``i`` alone on ``x`` ``(B, in) -> (B, out)`` (TD3's actor loss uses Q1)."""
        h = x
        last = len(self.weights) - 1
        for j, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.addmm(b[i], h, w[i])
            if j < last:
                h = torch.relu(h)
        return h


def _cnn(part: Part) -> tuple[nn.Module, int]:
    h, w, c = part.shape
    layers: list[nn.Module] = []
    channels = c
    for out in (16, 32):
        stride = 2 if min(h, w) > 8 else 1
        layers += [nn.Conv2d(channels, out, 3, stride=stride, padding=1), nn.ReLU()]
        h, w, channels = (h + 2 - 3) // stride + 1, (w + 2 - 3) // stride + 1, out
    while min(h, w) > 8:
        layers += [nn.Conv2d(channels, 32, 3, stride=2, padding=1), nn.ReLU()]
        h, w = (h - 1) // 2 + 1, (w - 1) // 2 + 1
    layers += [nn.Flatten(), nn.Linear(channels * h * w, CNN_FEATURES), nn.ReLU()]
    return nn.Sequential(*layers), CNN_FEATURES


class Encoder(nn.Module):
    """Observation parts plus the DFA state to one feature vector ``(B, out_dim)``.

    ``forward(obs, q)`` takes ``{path: tensor}`` with the batch first (uint8
    images as stored, ``(B, H, W, C)``) and ``q``, the DFA states, int64
    ``(B,)``. Only image parts have parameters.
    """

    def __init__(self, parts: ObsParts, n_dfa_states: int) -> None:
        super().__init__()
        self.n_dfa_states = n_dfa_states
        self._flat: list[Part] = []
        self.cnns = nn.ModuleDict()
        self._image_paths: list[str] = []
        width = n_dfa_states
        for i, p in enumerate(parts.parts):
            name = f"p{i}"
            if p.kind == "image":
                net, out = _cnn(p)
                self.cnns[name] = net
                self._image_paths.append(p.path)
                width += out
                continue
            self._flat.append(p)
            width += p.width
            if p.kind == "box":
                lo, hi = p.low, p.high
                assert lo is not None and hi is not None
                finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
                lo, hi = np.where(finite, lo, -1.0), np.where(finite, hi, 1.0)
                mid, half = (lo + hi) / 2, (hi - lo) / 2  # unbounded: as it is
                self.register_buffer(f"{name}_mid", torch.tensor(mid, dtype=torch.float32),
                                     persistent=False)
                self.register_buffer(f"{name}_inv", torch.tensor(1 / half, dtype=torch.float32),
                                     persistent=False)
            elif p.kind == "multidiscrete":
                assert p.low is not None and p.high is not None
                offsets = np.concatenate([[0], np.cumsum(p.high)[:-1]]) - p.low
                self.register_buffer(f"{name}_off", torch.tensor(offsets, dtype=torch.int64),
                                     persistent=False)
        self._names = {p.path: f"p{i}" for i, p in enumerate(parts.parts)}
        self.out_dim = width

    def forward(self, obs: dict[str, torch.Tensor], q: torch.Tensor) -> torch.Tensor:
        feats = []
        for p in self._flat:
            x = obs[p.path]
            name = self._names[p.path]
            b = x.shape[0]
            if p.kind == "box":
                feats.append((x.reshape(b, -1).float() - getattr(self, f"{name}_mid"))
                             * getattr(self, f"{name}_inv"))
            elif p.kind == "discrete":
                feats.append(F.one_hot(x.reshape(b) - int(p.low), int(p.high)).float())  # type: ignore[arg-type]
            elif p.kind == "multidiscrete":
                idx = x.reshape(b, -1) + getattr(self, f"{name}_off")
                feats.append(torch.zeros(b, p.width).scatter_(1, idx, 1.0))
            else:  # multibinary
                feats.append(x.reshape(b, -1).float())
        for path in self._image_paths:
            img = obs[path].permute(0, 3, 1, 2).float() / 255.0
            feats.append(self.cnns[self._names[path]](img))
        feats.append(F.one_hot(q, self.n_dfa_states).float())
        return feats[0] if len(feats) == 1 else torch.cat(feats, dim=1)
