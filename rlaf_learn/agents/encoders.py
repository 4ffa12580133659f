"""Torch encoders of product observations, and the small networks the neural agents share.

:class:`Encoder` turns the parts of an observation
(:func:`~rlaf_learn.agents.observations.obs_parts`) and the DFA state into one
feature vector: ``box`` parts scaled to [-1, 1] where their bounds are finite,
``discrete``/``multidiscrete`` parts one-hot, ``multibinary`` as 0/1,
``image`` parts through a small CNN, and the DFA state one-hot (DESIGN 5); all
but the CNN is done in numpy once a batch
(:meth:`~rlaf_learn.agents.observations.ObsParts.features`).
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

import torch
from torch import nn

from rlaf_learn.agents.observations import ObsParts, Part

__all__ = ["CNN_FEATURES", "Encoder", "EnsembleMLP", "mlp"]

#: Features the CNN gives each image part.
CNN_FEATURES = 128


def mlp(sizes: Sequence[int], out_activation: nn.Module | None = None) -> nn.Sequential:
    """``Linear -> ReLU -> ... -> Linear`` through ``sizes`` (input first, output last).

    The ReLUs work in place (a ``Linear``'s backward needs its input, not its output),
    which saves a tensor a layer and its trip through the cache.
    """
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU(inplace=True))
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
                h = h.relu_()  # in place, as in mlp
        return h

    def member(self, i: int, x: torch.Tensor) -> torch.Tensor:
        """Member ``i`` alone on ``x`` ``(B, in) -> (B, out)`` (TD3's actor loss uses Q1)."""
        h = x
        last = len(self.weights) - 1
        for j, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = torch.addmm(b[i], h, w[i])
            if j < last:
                h = h.relu_()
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
    """Observation features to one feature vector ``(B, out_dim)``.

    ``forward(x, images)`` takes ``x``, the MLP input of the batch
    (:meth:`ObsParts.features <rlaf_learn.agents.observations.ObsParts.features>`:
    the non-image parts and the one-hot DFA state, made in numpy), and
    ``images``, ``{path: uint8 tensor (B, H, W, C)}`` as stored; each image
    goes through its CNN and the features are concatenated after ``x``.
    Without image parts the encoder is the identity (no parameters, no op).
    """

    def __init__(self, parts: ObsParts, n_dfa_states: int) -> None:
        super().__init__()
        self.cnns = nn.ModuleDict()
        self._images: list[tuple[str, str]] = []
        width = parts.flat_width(n_dfa_states)
        for i, p in enumerate(parts.images):
            net, out = _cnn(p)
            self.cnns[f"image{i}"] = net
            self._images.append((p.path, f"image{i}"))
            width += out
        self.out_dim = width

    def forward(self, x: torch.Tensor, images: dict[str, torch.Tensor]) -> torch.Tensor:
        if not self._images:
            return x
        feats = [x] + [self.cnns[name](images[path].permute(0, 3, 1, 2).float() / 255.0)
                       for path, name in self._images]
        return torch.cat(feats, dim=1)
