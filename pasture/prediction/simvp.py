"""Name `simvp`: a SimVP-style forecaster that predicts every output frame in one pass.

Patches of p x p pixels are folded into channels and the input frames stacked along channels, so
temporal mixing happens in cheap convolutions at 1/p of the resolution (literature: such models
match or beat ConvLSTMs on smooth physical fields at a fraction of the FLOPs). Channel dropout
follows every layer but the last, for MC dropout, as in the paper's model.

The decoder interpolates the features back to full resolution (bilinear) before a per-pixel head,
rather than unfolding channels into patches (pixel shuffle): unfolding gives each position in a
patch its own weights, so the MC spread showed p x p blocks. Per-pixel detail comes from the
head, a per-pixel MLP over the interpolated features and that pixel's input frames.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
from torch import nn
from torch.nn import functional as F

from pasture.prediction.layers import (
    Dropout2d,
    LevelBranch,
    anchor,
    broadcast_channels,
    conv_block,
    pad_to_multiple,
)

if TYPE_CHECKING:
    from pasture.prediction.models import SequenceShape


@dataclass(frozen=True)
class SimVPConfig:
    input_channels: int
    future_channels: int
    output_steps: int
    input_steps: int
    patch: int
    hidden: int
    blocks: int
    kernel: int
    dropout: float
    climatology_anchor: bool
    level_branch: int  # width of the field-level MLP; 0: none (the paper)


class MixingBlock(nn.Module):
    """Depthwise spatial mixing then a pointwise MLP over (time x feature) channels, residual."""

    def __init__(self, channels: int, kernel: int, dropout: nn.Module) -> None:
        super().__init__()
        self.spatial = nn.Conv2d(channels, channels, kernel, padding=kernel // 2,
                                 groups=channels, padding_mode="replicate")
        self.norm = nn.BatchNorm2d(channels)
        self.expand = nn.Conv2d(channels, 4 * channels, 1)
        self.project = nn.Conv2d(4 * channels, channels, 1)
        self.dropout = dropout

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        mixed = self.norm(self.spatial(features))
        mixed = self.dropout(F.gelu(self.expand(mixed)))
        return features + self.dropout(self.project(mixed))


class SimVP(nn.Module):
    def __init__(self, config: SimVPConfig) -> None:
        super().__init__()
        self.config = config
        area = config.patch * config.patch
        folded_in = config.input_steps * config.input_channels * area
        self.stem_block = conv_block(folded_in + config.output_steps * config.future_channels,
                                     config.hidden)
        self.dropout = Dropout2d(config.dropout)
        self.mixing = nn.Sequential(
            *(MixingBlock(config.hidden, config.kernel, self.dropout) for _ in range(config.blocks))
        )
        self.refine = conv_block(config.hidden, config.hidden)
        self.head = nn.Sequential(   # per pixel: the features there and the input frames
            nn.Conv2d(config.hidden + config.input_steps * config.input_channels,
                      config.hidden, 1),
            nn.GELU(),
            nn.Conv2d(config.hidden, config.output_steps, 1),
        )
        nn.init.zeros_(self.head[-1].weight)  # start exactly at the anchor
        nn.init.zeros_(self.head[-1].bias)
        self.level = (LevelBranch(config.input_steps, config.output_steps, config.input_channels,
                                  config.future_channels, config.level_branch, config.dropout)
                      if config.level_branch else None)

    def stem(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """The deterministic part (before the first dropout): computed once per MC forecast."""
        patch = self.config.patch
        padded = pad_to_multiple(inputs, patch)
        batch = padded.shape[0]
        folded = F.pixel_unshuffle(padded.flatten(1, 2), patch)
        if self.config.future_channels:
            height, width = folded.shape[-2:]
            folded = torch.cat([folded, broadcast_channels(future.flatten(1, 2), height, width)],
                               dim=1)
        return self.stem_block(folded.reshape(batch, -1, *folded.shape[-2:]))

    def from_stem(self, stemmed: torch.Tensor, inputs: torch.Tensor,
                  future: torch.Tensor) -> torch.Tensor:
        features = self.mixing(self.dropout(stemmed))
        features = self.dropout(self.refine(features))
        height, width = inputs.shape[-2:]
        upsampled = F.interpolate(features, scale_factor=self.config.patch, mode="bilinear",
                                  align_corners=False)[..., :height, :width]
        change = self.head(torch.cat([upsampled, inputs.flatten(1, 2)], dim=1))
        if self.level is not None:
            change = change + self.level(inputs, future)
        return anchor(inputs, future, self.config.climatology_anchor) + change

    def forward(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        return self.from_stem(self.stem(inputs, future), inputs, future)


def build_simvp(shape: SequenceShape, hyper: Mapping[str, Any]) -> SimVP:
    """The registered factory (`pasture.registry.MODELS`): shape plus `train.simvp`."""
    return SimVP(SimVPConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **hyper))
