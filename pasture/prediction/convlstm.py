"""The paper's forecaster: multi-resolution conv encoders, ConvLSTM encoder-decoders per
resolution, U-Net style merging with a residual output (paper: "Spatiotemporal Learning and
Prediction", equation (convlstm)).

Dropout (channel-wise, p = 0.4 in the paper) follows every layer but the last and stays on at
inference for MC dropout; `model.eval()` only switches BatchNorm (see `mc_dropout.py`).

Peephole weights W_ci, W_cf, W_co are per channel, broadcast over the map, rather than per pixel
as the paper's notation allows: per-pixel peepholes would tie the model to one field size.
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
    crop_to,
    upsampler,
)

if TYPE_CHECKING:
    from pasture.prediction.models import SequenceShape


class ConvLSTMCell(nn.Module):
    """One ConvLSTM step:
    i = sig(Wxi*x + Whi*h + Wci o c + bi),  f = sig(Wxf*x + Whf*h + Wcf o c + bf),
    c' = f o c + i o tanh(Wxc*x + Whc*h + bc),  o = sig(Wxo*x + Who*h + Wco o c' + bo),
    h' = o o tanh(c').  The input convolutions of a whole sequence run as one batched call.
    """

    def __init__(self, input_channels: int, hidden_channels: int, kernel: int = 3) -> None:
        super().__init__()
        self.hidden_channels = hidden_channels
        self.input_conv = (
            nn.Conv2d(input_channels, 4 * hidden_channels, kernel, padding=kernel // 2)
            if input_channels else None
        )
        self.hidden_conv = nn.Conv2d(hidden_channels, 4 * hidden_channels, kernel,
                                     padding=kernel // 2, bias=input_channels == 0)
        self.peephole_i = nn.Parameter(torch.zeros(hidden_channels, 1, 1))
        self.peephole_f = nn.Parameter(torch.zeros(hidden_channels, 1, 1))
        self.peephole_o = nn.Parameter(torch.zeros(hidden_channels, 1, 1))

    def input_terms(self, sequence: torch.Tensor | None) -> torch.Tensor | None:
        """W_x * x_t + b for every step at once: (B, T, 4C, H, W), or None without input."""
        if self.input_conv is None or sequence is None:
            return None
        batch, time = sequence.shape[:2]
        flat = self.input_conv(sequence.flatten(0, 1))
        return flat.unflatten(0, (batch, time))

    def step(self, input_term: torch.Tensor | None, hidden: torch.Tensor,
             cell: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        gates = self.hidden_conv(hidden)
        if input_term is not None:
            gates = gates + input_term
        g_i, g_f, g_c, g_o = gates.chunk(4, dim=1)
        input_gate = torch.sigmoid(g_i + self.peephole_i * cell)
        forget_gate = torch.sigmoid(g_f + self.peephole_f * cell)
        cell = forget_gate * cell + input_gate * torch.tanh(g_c)
        output_gate = torch.sigmoid(g_o + self.peephole_o * cell)
        return output_gate * torch.tanh(cell), cell

    def zero_state(self, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch, height, width = like.shape[0], like.shape[-2], like.shape[-1]
        zeros = like.new_zeros(batch, self.hidden_channels, height, width)
        return zeros, zeros.clone()

    def run(self, sequence: torch.Tensor | None, state: tuple[torch.Tensor, torch.Tensor],
            steps: int) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Unroll `steps` steps from `state`; returns hidden states (B, T, C, H, W) and the last
        (h, c)."""
        terms = self.input_terms(sequence)
        # unbind, not terms[:, t]: each slice's backward would write a zero tensor of the whole
        # sequence, so the backward pass would cost O(steps^2)
        per_step = [None] * steps if terms is None else terms.unbind(1)
        hidden, cell = state
        outputs = []
        for term in per_step:
            hidden, cell = self.step(term, hidden, cell)
            outputs.append(hidden)
        return torch.stack(outputs, dim=1), (hidden, cell)


@dataclass(frozen=True)
class ConvLSTMUNetConfig:
    input_channels: int
    future_channels: int
    output_steps: int
    input_steps: int
    channels: tuple[int, ...]
    encoder_layers: int
    decoder_layers: int
    dropout: float
    climatology_anchor: bool
    level_branch: int  # width of the field-level MLP; 0: none (the paper)


class ConvLSTMUNet(nn.Module):
    """Name `convlstm_unet`: the paper's architecture, any field size (ceil pooling, cropping)."""

    def __init__(self, config: ConvLSTMUNetConfig) -> None:
        super().__init__()
        self.config = config
        channels = config.channels
        self.stem_block = conv_block(config.input_channels, channels[0])
        self.down_blocks = nn.ModuleList(
            conv_block(channels[level - 1], channels[level]) for level in range(1, len(channels))
        )
        self.encoders = nn.ModuleList(
            nn.ModuleList(ConvLSTMCell(width, width) for _ in range(config.encoder_layers))
            for width in channels
        )
        self.decoders = nn.ModuleList(
            nn.ModuleList(
                ConvLSTMCell(config.future_channels if layer == 0 else width, width)
                for layer in range(config.decoder_layers)
            )
            for width in channels
        )
        self.upsamplers = nn.ModuleList(
            upsampler(channels[level], channels[level - 1])
            for level in range(len(channels) - 1, 0, -1)
        )
        self.merge_blocks = nn.ModuleList(
            conv_block(3 * channels[level - 1], channels[level - 1])
            for level in range(len(channels) - 1, 0, -1)
        )
        self.head = nn.Conv2d(channels[0], 1, 1)
        nn.init.zeros_(self.head.weight)  # start exactly at the anchor
        nn.init.zeros_(self.head.bias)
        self.level = (LevelBranch(config.input_steps, config.output_steps, config.input_channels,
                                  config.future_channels, config.level_branch, config.dropout)
                      if config.level_branch else None)
        self.dropout = Dropout2d(config.dropout)

    def stem(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """The deterministic part (before the first dropout): computed once per MC forecast."""
        return self.stem_block(inputs.flatten(0, 1)).unflatten(0, inputs.shape[:2])

    def from_stem(self, stemmed: torch.Tensor, inputs: torch.Tensor,
                  future: torch.Tensor) -> torch.Tensor:
        batch, steps_in = stemmed.shape[:2]
        steps_out = self.config.output_steps
        frames = self.dropout(stemmed.flatten(0, 1))
        per_level = [frames]
        for block in self.down_blocks:
            pooled = F.max_pool2d(per_level[-1], 2, ceil_mode=True)
            per_level.append(self.dropout(block(pooled)))
        decoded, skips = [], []
        for level, features in enumerate(per_level):
            sequence = features.unflatten(0, (batch, steps_in))
            skips.append(sequence[:, -1])
            states = []
            for cell in self.encoders[level]:
                sequence, state = cell.run(sequence, cell.zero_state(sequence[:, 0]), steps_in)
                sequence = self.dropout(sequence.flatten(0, 1)).unflatten(0, (batch, steps_in))
                states.append(state)
            height, width = features.shape[-2:]
            out = (broadcast_channels(future, height, width)
                   if self.config.future_channels else None)
            for cell, state in zip(self.decoders[level], states, strict=False):
                out, _ = cell.run(out, state, steps_out)
                out = self.dropout(out.flatten(0, 1)).unflatten(0, (batch, steps_out))
            decoded.append(out)
        merged = decoded[-1].flatten(0, 1)
        for index, level in enumerate(range(len(per_level) - 2, -1, -1)):
            target = decoded[level]
            height, width = target.shape[-2:]
            up = self.dropout(crop_to(self.upsamplers[index](merged), height, width))
            skip = skips[level][:, None].expand(-1, steps_out, -1, -1, -1).flatten(0, 1)
            merged = self.dropout(
                self.merge_blocks[index](torch.cat([up, target.flatten(0, 1), skip], dim=1))
            )
        change = self.head(merged).unflatten(0, (batch, steps_out))[:, :, 0]
        if self.level is not None:
            change = change + self.level(inputs, future)
        return anchor(inputs, future, self.config.climatology_anchor) + change

    def forward(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        return self.from_stem(self.stem(inputs, future), inputs, future)


def build_convlstm_unet(shape: SequenceShape, hyper: Mapping[str, Any]) -> ConvLSTMUNet:
    """The registered factory (`pasture.registry.MODELS`): shape plus `train.convlstm_unet`."""
    options = dict(hyper)
    if "channels" in options:
        options["channels"] = tuple(options["channels"])
    return ConvLSTMUNet(ConvLSTMUNetConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **options))
