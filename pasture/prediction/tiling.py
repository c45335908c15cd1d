"""Forecasting a field of any size with a model trained on small windows.

The map is reflect-padded, cut into overlapping square windows, and the per-window forecasts
are blended back with a smooth window that is positive everywhere, so the blend has no seams.
Means blend linearly; variances blend as a mixture (blended second moment minus squared mean),
which keeps the spread smooth across window borders too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.nn import functional as F


def blend_window(size: int) -> np.ndarray:
    """A 2-D Hann window sampled at cell centres: smooth, zero-free, and at a stride of half
    the size the overlapping windows sum to a constant (a partition of unity)."""
    one_d = np.sin(np.pi * (np.arange(size) + 0.5) / size) ** 2
    return np.outer(one_d, one_d)


def _positions(length: int, tile: int, stride: int, covered_to: int) -> list[int]:
    """Window starts at `stride` within a padded axis of `length` cells, until the field
    (which ends at `covered_to`) is covered: 7 windows of 32 at stride 16 on a 100-cell axis
    padded by 16, as the paper's 49 tiles."""
    if length <= tile:
        return [0]
    positions = list(range(0, length - tile + 1, stride))
    if positions[-1] + tile < covered_to:
        positions.append(length - tile)
    return positions


@dataclass(frozen=True)
class Tiling:
    tile: int
    stride: int
    pad: int

    def __post_init__(self) -> None:
        if not 0 < self.stride <= self.tile:
            raise ValueError(f"tiling stride must be in 1..tile ({self.tile}), got {self.stride}")
        if self.pad < 0:
            raise ValueError(f"tiling pad must be >= 0, got {self.pad}")

    def layout(self, rows: int, cols: int) -> list[tuple[int, int]]:
        """Top-left corners of the windows on the padded map."""
        padded_r, padded_c = rows + 2 * self.pad, cols + 2 * self.pad
        return [(r, c) for r in _positions(padded_r, self.tile, self.stride, self.pad + rows)
                for c in _positions(padded_c, self.tile, self.stride, self.pad + cols)]

    def padded(self, maps: torch.Tensor) -> torch.Tensor:
        """The reflect-padded map the windows are cut from (`windows` takes it)."""
        if not self.pad:
            return maps
        shape = maps.shape
        flat = maps.reshape(-1, 1, *shape[-2:])
        mode = "reflect" if min(shape[-2:]) > self.pad else "replicate"
        padded = F.pad(flat, (self.pad,) * 4, mode=mode)
        return padded.reshape(*shape[:-2], *padded.shape[-2:])

    def windows(self, padded: torch.Tensor, corners: list[tuple[int, int]]) -> torch.Tensor:
        """The windows at `corners` of an already padded (B, ..., M', N') map, stacked as
        (B * len(corners), ..., tile, tile), window index fastest."""
        size_r = min(self.tile, padded.shape[-2])
        size_c = min(self.tile, padded.shape[-1])
        windows = [padded[..., r:r + size_r, c:c + size_c] for r, c in corners]
        return torch.stack(windows, dim=1).flatten(0, 1)

    def split(self, maps: torch.Tensor) -> torch.Tensor:
        """(B, ..., M, N) to windows (B * W, ..., tile, tile), window index fastest."""
        rows, cols = maps.shape[-2:]
        return self.windows(self.padded(maps), self.layout(rows, cols))

    def blend(self, mean: torch.Tensor, variance: torch.Tensor | None, rows: int,
              cols: int) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Window forecasts (B * W, T, tile, tile) back to (B, T, rows, cols)."""
        blender = Blender(self, rows, cols)
        blender.add(self.layout(rows, cols), mean, variance)
        return blender.result()


class Blender:
    """The blended sums of a field's window forecasts, added a batch of windows at a time:
    memory is the padded field's sums (float64), never all windows at once, and adding the
    windows in any batches gives the numbers `Tiling.blend` gives for all of them."""

    def __init__(self, tiling: Tiling, rows: int, cols: int) -> None:
        self.tiling, self.rows, self.cols = tiling, rows, cols
        self.padded_shape = (rows + 2 * tiling.pad, cols + 2 * tiling.pad)
        self.total: torch.Tensor | None = None
        self.second: torch.Tensor | None = None
        self.weights = torch.zeros(self.padded_shape, dtype=torch.float64)

    def add(self, corners: list[tuple[int, int]], mean: torch.Tensor,
            variance: torch.Tensor | None) -> None:
        """Window forecasts (B * len(corners), T, tile, tile), window index fastest."""
        size_r, size_c = mean.shape[-2:]
        weight = torch.as_tensor(blend_window(max(size_r, size_c))[:size_r, :size_c],
                                 dtype=torch.float64)
        mean = mean.double().unflatten(0, (-1, len(corners)))
        if self.total is None:
            batch, steps = mean.shape[0], mean.shape[2]
            self.total = mean.new_zeros(batch, steps, *self.padded_shape)
            if variance is not None:
                self.second = mean.new_zeros(batch, steps, *self.padded_shape)
        if variance is not None:
            variance = variance.double().unflatten(0, (-1, len(corners)))
        for index, (r, c) in enumerate(corners):
            cells = (..., slice(r, r + size_r), slice(c, c + size_c))
            self.total[cells] += weight * mean[:, index]
            if self.second is not None:
                self.second[cells] += weight * (variance[:, index] + mean[:, index] ** 2)
            self.weights[cells] += weight

    def result(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Blended mean and variance (B, T, rows, cols); the variance None without one."""
        if self.total is None:
            raise ValueError("no window forecasts were added")
        pad = self.tiling.pad
        inside = (..., slice(pad, pad + self.rows), slice(pad, pad + self.cols))
        blended = self.total[inside] / self.weights[inside]
        if self.second is None:
            return blended, None
        blended_variance = torch.clamp(self.second[inside] / self.weights[inside] - blended**2,
                                       min=0.0)
        return blended, blended_variance
