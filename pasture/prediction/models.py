"""Forecast models by name, pysteps style: `build_model(name, shape, hyperparameters)` (the
factories are `pasture.registry.get_model`'s), and the contract every model keeps
(`Forecaster`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from pasture.registry import get_model

if TYPE_CHECKING:  # the models import torch where they are built
    import torch
    from torch import nn


class Forecaster(Protocol):
    """The contract of a forecast model (an `nn.Module`), which training, MC dropout and
    tiling rely on.

    `inputs` (B, T_in, C_in, M, N) are normalised heights and conditioning per input frame,
    `future` (B, T_out, C_f) the conditioning of each predicted frame; the output
    (B, T_out, M, N) is normalised height. `stem` is everything before the first dropout (it
    runs once per MC dropout forecast), `from_stem` the rest, and `forward(inputs, future)`
    equals `from_stem(stem(inputs, future), inputs, future)`. Any M x N works (fully
    convolutional), and the dropout layers draw from `layers.dropout_generator`'s generator.
    """

    def stem(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor: ...

    def from_stem(self, stemmed: torch.Tensor, inputs: torch.Tensor,
                  future: torch.Tensor) -> torch.Tensor: ...

    def forward(self, inputs: torch.Tensor, future: torch.Tensor) -> torch.Tensor: ...


@dataclass(frozen=True)
class SequenceShape:
    """Channel and step counts of a model's inputs and outputs."""

    input_channels: int
    future_channels: int
    input_steps: int
    output_steps: int


ModelFactory = Callable[[SequenceShape, Mapping[str, Any]], "nn.Module"]
"""(shape, the architecture's hyperparameters) -> the untrained model; by name in
`pasture.registry.MODELS`."""


def build_model(name: str, shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    """The untrained model `name`; its parameters are initialised from torch's global
    generator, which the caller seeds (torch has no per-module generator for that)."""
    return get_model(name)(shape, hyper)
