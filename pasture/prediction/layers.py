"""Building blocks shared by the forecasters."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def conv_block(in_channels: int, out_channels: int, kernel: int = 3) -> nn.Sequential:
    """Conv (replicate padding) + BatchNorm + LeakyReLU: the paper's per-frame encoder layer."""
    return nn.Sequential(
        nn.Conv2d(in_channels, out_channels, kernel, padding=kernel // 2,
                  padding_mode="replicate", bias=False),
        nn.BatchNorm2d(out_channels),
        nn.LeakyReLU(0.1),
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
            nn.Linear(features, width), nn.GELU(), nn.Dropout(dropout),
            nn.Linear(width, width), nn.GELU(), nn.Dropout(dropout),
            nn.Linear(width, output_steps),
        )
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)

    def forward(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor:
        """(B, T_out, 1, 1) level changes."""
        means = inputs.mean(dim=(-2, -1)).flatten(1)
        return self.mlp(torch.cat([means, future.flatten(1)], dim=1))[..., None, None]
