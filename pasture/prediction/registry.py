"""Forecasters by name, pysteps-style: `build_model("simvp", shape, **hyperparameters)`."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from torch import nn

from pasture.prediction.convlstm import ConvLSTMUNet, ConvLSTMUNetConfig
from pasture.prediction.simvp import SimVP, SimVPConfig


@dataclass(frozen=True)
class SequenceShape:
    """Channel and step counts of a model's inputs and outputs."""

    input_channels: int
    future_channels: int
    input_steps: int
    output_steps: int


def _convlstm_unet(shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    options = dict(hyper)
    if "channels" in options:
        options["channels"] = tuple(options["channels"])
    return ConvLSTMUNet(ConvLSTMUNetConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **options))


def _simvp(shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    return SimVP(SimVPConfig(
        input_channels=shape.input_channels, future_channels=shape.future_channels,
        output_steps=shape.output_steps, input_steps=shape.input_steps, **hyper))


MODELS: dict[str, Callable[[SequenceShape, Mapping[str, Any]], nn.Module]] = {
    "convlstm_unet": _convlstm_unet,
    "simvp": _simvp,
}


def build_model(name: str, shape: SequenceShape, hyper: Mapping[str, Any]) -> nn.Module:
    try:
        factory = MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; known: {', '.join(sorted(MODELS))}") from None
    return factory(shape, hyper)
