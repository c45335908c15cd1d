"""Building blocks shared by the forecasters."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from torch import nn
from torch.nn import functional as F


class _GeneratorDropout:
    """Dropout that draws its mask from `self.generator` when one is set (see
    `dropout_generator`), else from torch's global generator as torch's own layers do. The
    mask is drawn exactly as torch's CPU dropout draws it, so a generator seeded with s gives
    the masks `torch.manual_seed(s)` would."""

    generator: torch.Generator | None = None
    channelwise = False

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        p = self.p
        if not self.training or p == 0 or inputs.numel() == 0:
            return inputs
        if p == 1:
            return inputs * torch.zeros((), dtype=inputs.dtype)
        if self.channelwise:
            mask = inputs.new_empty(inputs.shape[:2] + (1,) * (inputs.dim() - 2))
        else:
            mask = torch.empty_like(inputs)
        mask.bernoulli_(1 - p, generator=self.generator)
        mask.div_(1 - p)
        return inputs * mask


class Dropout(_GeneratorDropout, nn.Dropout):
    """Element-wise dropout (as `nn.Dropout`) with an optional generator."""


class Dropout2d(_GeneratorDropout, nn.Dropout2d):
    """Channel dropout of (B, C, H, W) maps (as `nn.Dropout2d`) with an optional generator."""

    channelwise = True


@contextmanager
def dropout_generator(model: nn.Module, generator: torch.Generator) -> Iterator[None]:
    """Every dropout layer of `model` draws from `generator` inside the block: MC dropout and
    training take their randomness as an argument instead of seeding torch's global one."""
    layers = [m for m in model.modules() if isinstance(m, _GeneratorDropout)]
    for layer in layers:
        layer.generator = generator
    try:
        yield
    finally:
        for layer in layers:
            layer.generator = None


def conv_block(in_channels: int, out_channels: int, kernel: int = 3) -> nn.Sequential:
    """Conv (replicate padding) + BatchNorm + LeakyReLU: the paper's per-frame encoder layer."""
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel, padding=kernel // 2,
                  padding_mode="replicate", bias=False),
        nn.BatchNorm2d(out_channels),
        nn.LeakyReLU(0.1),
    )


def upsampler(in_channels: int, out_channels: int, factor: int = 2) -> nn.Sequential:
    """Bilinear upsampling then a 3 x 3 convolution. A strided transposed convolution gives each
    position within a factor x factor block its own weights, and with dropout on its input the
    MC spread shows that block lattice; interpolation first treats every position alike."""
    return nn.Sequential(
        nn.Upsample(scale_factor=factor, mode="bilinear", align_corners=False),
        nn.Conv2d(in_channels, out_channels, 3, padding=1, padding_mode="replicate"),
    )


def broadcast_channels(values: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """(..., C) scalars per frame to (..., C, height, width) constant maps."""
    return values[..., None, None].expand(*values.shape, height, width)


def crop_to(tensor: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Drop the extra rows and columns an upsampling of an odd-sized map adds."""
    return tensor[..., :height, :width]


def pad_to_multiple(tensor: torch.Tensor, multiple: int) -> torch.Tensor:
    """Replicate-pad the last two axes up to a multiple of `multiple` (for patch folding)."""
    height, width = tensor.shape[-2:]
    extra_h, extra_w = (-height) % multiple, (-width) % multiple
    if not extra_h and not extra_w:
        return tensor
    flat = tensor.reshape(-1, 1, height, width)
    padded = F.pad(flat, (0, extra_w, 0, extra_h), mode="replicate")
    return padded.reshape(*tensor.shape[:-2], height + extra_h, width + extra_w)


def anchor(inputs: torch.Tensor, future: torch.Tensor, climatology: bool) -> torch.Tensor:
    """What the residual output adds to: the last input frame (the paper), or with
    `climatology` that frame moved by the climatological change to each target day (the best
    baseline), so a model starts from it and learns only the correction."""
    last = inputs[:, -1:, 0]
    if not climatology:
        return last
    change = future[:, :, 0] - inputs[:, -1, 1, 0, 0][:, None]
    return last + change[..., None, None]


class LevelBranch(nn.Module):
    """Field-level dynamics: an MLP from the window's mean height per input frame and the
    conditioning of every frame to a change of level per output frame, added to the map.

    Growth and mowing move the whole sward; a small dense branch learns that trajectory far
    faster than convolutions do, while the convolutional path keeps the spatial relief. Its
    dropout is part of MC dropout, so level uncertainty shows in the spread.
    """

    def __init__(self, input_steps: int, output_steps: int, input_channels: int,
                 future_channels: int, width: int, dropout: float) -> None:
        super().__init__()
        features = input_steps * input_channels + output_steps * future_channels
        self.mlp = nn.Sequential(
            nn.Linear(features, width), nn.GELU(), Dropout(dropout),
            nn.Linear(width, width), nn.GELU(), Dropout(dropout),
            nn.Linear(width, output_steps),
        )
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """(B, T_out, 1, 1) level changes."""
        means = inputs.mean(dim=(-2, -1)).flatten(1)
        return self.mlp(torch.cat([means, future.flatten(1)], dim=1))[..., None, None]
