"""Forecast models by name, pysteps style: `get_model(name)` or `build_model(name, shape,
hyperparameters)`, and the contract every model keeps (`Forecaster`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from pasture.registry import Registry

if TYPE_CHECKING:  # the models import torch where they are built: params reads MODELS' names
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


def _convlstm_unet(shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    from pasture.prediction.convlstm import ConvLSTMUNet, ConvLSTMUNetConfig

    options = dict(hyper)
    if "channels" in options:
        options["channels"] = tuple(options["channels"])
    return ConvLSTMUNet(ConvLSTMUNetConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **options))


def _simvp(shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    from pasture.prediction.simvp import SimVP, SimVPConfig

    return SimVP(SimVPConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **hyper))


ModelFactory = Callable[[SequenceShape, Mapping[str, Any]], "nn.Module"]
MODELS: Registry[ModelFactory] = Registry("forecast model", {
    "convlstm_unet": _convlstm_unet,
    "simvp": _simvp,
})


def get_model(name: str) -> ModelFactory:
    return MODELS.get(name)


def build_model(name: str, shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    """The untrained model `name`; its parameters are initialised from torch's global
    generator, which the caller seeds (torch has no per-module generator for that)."""
    return get_model(name)(shape, hyper)
