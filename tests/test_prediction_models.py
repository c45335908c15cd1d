"""The forecasters: the ConvLSTM cell against the paper's equations, shapes on any field size,
MC dropout moments, tiling and blending."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from pasture.prediction.convlstm import ConvLSTMCell
from pasture.prediction.mc_dropout import (
    RunningMoments,
    deterministic_forecast,
    forecast_field,
    mc_forecast,
    naive_mc_forecast,
)
from pasture.prediction.models import SequenceShape, build_model
from pasture.registry import MODELS, UnknownMethodError
from pasture.prediction.tiling import Blender, Tiling, blend_window

# small architectures; the other hyperparameters as the former config defaults
SMALL = {"convlstm_unet": {"channels": [4, 8], "encoder_layers": 1, "decoder_layers": 1,
                           "dropout": 0.4, "climatology_anchor": False, "level_branch": 0},
         "simvp": {"patch": 4, "hidden": 8, "blocks": 1, "kernel": 5, "dropout": 0.4,
                   "climatology_anchor": False, "level_branch": 0}}


def sigmoid(value: float) -> float:
    return 1.0 / (1.0 + math.exp(-value))


def test_convlstm_cell_follows_the_papers_equations_with_peepholes():
    """1 x 1 kernels and one channel make every convolution a product: two steps by hand."""
    cell = ConvLSTMCell(1, 1, kernel=1).double()
    wx = {"i": 0.5, "f": -0.3, "c": 0.8, "o": 0.2}
    bias = {"i": 0.1, "f": 0.4, "c": -0.2, "o": 0.05}
    wh = {"i": -0.6, "f": 0.7, "c": 0.3, "o": -0.4}
    peep = {"i": 0.9, "f": -0.5, "o": 0.6}
    with torch.no_grad():
        cell.input_conv.weight.copy_(torch.tensor([wx[g] for g in "ifco"], dtype=torch.float64).view(4, 1, 1, 1))
        cell.input_conv.bias.copy_(torch.tensor([bias[g] for g in "ifco"], dtype=torch.float64))
        cell.hidden_conv.weight.copy_(torch.tensor([wh[g] for g in "ifco"], dtype=torch.float64).view(4, 1, 1, 1))
        cell.peephole_i.fill_(peep["i"])
        cell.peephole_f.fill_(peep["f"])
        cell.peephole_o.fill_(peep["o"])
    xs = [0.7, -1.2]
    h, c = 0.25, -0.5
    expected = []
    for x in xs:
        i = sigmoid(wx["i"] * x + wh["i"] * h + peep["i"] * c + bias["i"])
        f = sigmoid(wx["f"] * x + wh["f"] * h + peep["f"] * c + bias["f"])
        c = f * c + i * math.tanh(wx["c"] * x + wh["c"] * h + bias["c"])
        o = sigmoid(wx["o"] * x + wh["o"] * h + peep["o"] * c + bias["o"])
        h = o * math.tanh(c)
        expected.append(h)
    sequence = torch.tensor(xs, dtype=torch.float64).view(1, 2, 1, 1, 1)
    state = (torch.full((1, 1, 1, 1), 0.25, dtype=torch.float64),
             torch.full((1, 1, 1, 1), -0.5, dtype=torch.float64))
    with torch.no_grad():
        outputs, (last_h, last_c) = cell.run(sequence, state, 2)
    np.testing.assert_allclose(outputs.flatten().numpy(), expected, rtol=1e-12)
    assert float(last_c) == pytest.approx(c, rel=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("size", [(16, 16), (37, 53)])
def test_models_forecast_any_field_size_and_start_at_their_anchor(name, size):
    shape = SequenceShape(input_channels=2, future_channels=1, input_steps=4, output_steps=3)
    model = build_model(name, shape, SMALL[name] | {"climatology_anchor": True})
    inputs = torch.randn(2, 4, 2, *size)
    future = torch.randn(2, 3, 1)
    out = deterministic_forecast(model, inputs, future)
    assert out.shape == (2, 3, *size)
    # the zero-initialised head: an untrained model is the shifted-climatology forecast
    anchor = inputs[:, -1:, 0] + (future[:, :, 0] - inputs[:, -1, 1, 0, 0][:, None])[..., None, None]
    torch.testing.assert_close(out, anchor)


def test_unknown_model_names_are_refused_with_the_known_ones():
    with pytest.raises(UnknownMethodError,
                       match="unknown forecast model 'unet3d'; known: convlstm_unet, simvp"):
        build_model("unet3d", SequenceShape(1, 0, 2, 2), {})


def test_running_moments_over_chunks_equal_the_moments_of_all_samples():
    samples = torch.randn(23, 3, 4, dtype=torch.float64) * 3 + 1
    moments = RunningMoments()
    for chunk in torch.split(samples, [5, 1, 10, 7]):
        moments.update(chunk)
    torch.testing.assert_close(moments.mean, samples.mean(dim=0))
    torch.testing.assert_close(moments.variance, samples.var(dim=0, unbiased=True))


def trained_like(name: str, dropout: float) -> nn.Module:
    torch.manual_seed(0)
    shape = SequenceShape(input_channels=1, future_channels=0, input_steps=3, output_steps=2)
    model = build_model(name, shape, SMALL[name] | {"dropout": dropout})
    with torch.no_grad():  # a non-zero head, so dropout changes the output
        head = model.head[-1] if isinstance(model.head, nn.Sequential) else model.head
        head.weight.normal_(0, 0.5)
    return model


@pytest.mark.parametrize("name", sorted(MODELS))
def test_batched_mc_dropout_agrees_with_naive_passes(name):
    model = trained_like(name, dropout=0.3)
    inputs, future = torch.randn(1, 3, 1, 12, 12), torch.zeros(1, 2, 0)
    fast_mean, fast_var = mc_forecast(model, inputs, future, samples=400, chunk=64,
                                      generator=torch.Generator().manual_seed(1))
    slow_mean, slow_var = naive_mc_forecast(model, inputs, future, samples=400,
                                            generator=torch.Generator().manual_seed(2))
    assert float(fast_var.mean()) > 0
    spread = fast_var.sqrt().mean()
    assert float((fast_mean - slow_mean).abs().mean()) < 0.25 * float(spread)
    ratio = float(fast_var.mean() / slow_var.mean())
    assert 0.8 < ratio < 1.25


@pytest.mark.parametrize("name", sorted(MODELS))
def test_without_dropout_mc_has_no_spread_and_equals_the_deterministic_pass(name):
    model = trained_like(name, dropout=0.0)
    inputs, future = torch.randn(2, 3, 1, 10, 10), torch.zeros(2, 2, 0)
    mean, variance = mc_forecast(model, inputs, future, samples=5, chunk=2,
                                 generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(mean, deterministic_forecast(model, inputs, future))
    assert float(variance.abs().max()) < 1e-10


def test_blend_window_is_positive_and_half_overlaps_sum_to_a_constant():
    window = blend_window(8)
    assert window.min() > 0
    one_d = window[0] / window[0].max()
    folded = one_d[:4] + one_d[4:]
    np.testing.assert_allclose(folded / folded[0], 1.0, rtol=0.05)


class LastFrame(nn.Module):
    """An identity forecaster: every output frame is the last input frame."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def stem(self, inputs, future):
        return inputs

    def from_stem(self, stemmed, inputs, future):
        return stemmed[:, -1:, 0].expand(-1, self.steps, -1, -1)

    def forward(self, inputs, future):
        return self.from_stem(self.stem(inputs, future), inputs, future)


@pytest.mark.parametrize("size", [(100, 100), (64, 80), (37, 53), (20, 20)])
def test_tiled_forecast_of_the_identity_reproduces_the_map_exactly(size):
    field = torch.rand(1, 3, 1, *size, dtype=torch.float64) * 100
    tiling = Tiling(tile=32, stride=16, pad=16)
    mean, variance = forecast_field(LastFrame(2), field, torch.zeros(1, 2, 0), samples=0,
                                    chunk=1, tiling=tiling)
    assert variance is None and mean.shape == (1, 2, *size)
    torch.testing.assert_close(mean, field[:, -1:, 0].expand(-1, 2, -1, -1))


def test_blended_spread_has_no_seams():
    """Windows that agree (same mean, same variance) blend to exactly that mean and variance,
    and a smooth spread stays smooth across window borders."""
    tiling = Tiling(tile=16, stride=8, pad=8)
    rows, cols = 40, 36
    x = torch.linspace(0, 1, rows, dtype=torch.float64)[:, None]
    y = torch.linspace(0, 1, cols, dtype=torch.float64)[None, :]
    smooth_mean = (torch.sin(3 * x) + torch.cos(2 * y))[None, None]
    smooth_var = (1 + x + y)[None, None] ** 2
    mean_windows = tiling.split(smooth_mean)
    var_windows = tiling.split(smooth_var)
    mean, variance = tiling.blend(mean_windows, var_windows, rows, cols)
    torch.testing.assert_close(mean, smooth_mean)
    torch.testing.assert_close(variance, smooth_var)
    # windows that disagree: a per-window constant offset still blends without jumps
    offsets = torch.arange(mean_windows.shape[0], dtype=torch.float64)[:, None, None, None]
    blended, _ = tiling.blend(mean_windows + 0.01 * offsets, var_windows, rows, cols)
    steps = (blended - smooth_mean).diff(dim=-1).abs().max()
    assert float(steps) < 0.01 * 0.5


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_spread_of_a_uniform_field_is_uniform_away_from_its_edges(name):
    """Channel dropout draws one mask per channel, so on a uniform field every interior pixel
    sees the same passes: an architecture that treats every position alike (no strided
    transposed convolution, no pixel shuffle) gives a flat spread map there, where the old
    decoders printed a lattice into it (ConvLSTM: 2 x 2 dots, SimVP: 4 x 4 blocks)."""
    torch.manual_seed(3)
    model = trained_like(name, dropout=0.3)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.normal_(0, 0.3)
    inputs, future = torch.ones(1, 3, 1, 64, 64), torch.zeros(1, 2, 0)
    _, variance = mc_forecast(model, inputs, future, samples=64, chunk=16,
                              generator=torch.Generator().manual_seed(0))
    spread = variance.sqrt()[0, :, 24:40, 24:40]
    assert float(spread.mean()) > 1e-3
    assert float((spread.amax(dim=(1, 2)) - spread.amin(dim=(1, 2))).max()) < 1e-4 * float(
        spread.mean())


def _reference_tiled_forecast(model, inputs, future, samples, tiling, generator):
    """The all-windows path: every window stacked, forecast at once, then blended."""
    windows = tiling.split(inputs)
    per_window = future.repeat_interleave(windows.shape[0] // inputs.shape[0], dim=0)
    if samples == 0:
        mean, variance = deterministic_forecast(model, windows, per_window), None
    else:
        mean, variance = mc_forecast(model, windows, per_window, samples, 4, generator)
    return tiling.blend(mean, variance, *inputs.shape[-2:])


@pytest.mark.parametrize("name", sorted(MODELS))
def test_a_tiled_forecast_in_one_batch_of_windows_equals_the_all_windows_path(name):
    torch.manual_seed(5)
    model = trained_like(name, dropout=0.3)
    inputs, future = torch.randn(2, 3, 1, 40, 36), torch.zeros(2, 2, 0)
    tiling = Tiling(tile=16, stride=12, pad=4)
    count = len(tiling.layout(40, 36))
    expected = _reference_tiled_forecast(model, inputs, future, 6, tiling,
                                         torch.Generator().manual_seed(9))
    for at_once in (None, count, count + 5):
        mean, variance = forecast_field(model, inputs, future, samples=6, chunk=4,
                                        tiling=tiling, generator=torch.Generator().manual_seed(9),
                                        windows_at_once=at_once)
        torch.testing.assert_close(mean, expected[0], rtol=0, atol=1e-6)
        torch.testing.assert_close(variance, expected[1], rtol=0, atol=1e-6)


@pytest.mark.parametrize("at_once", [1, 2, 3, 7, 100])
def test_the_batch_of_windows_does_not_change_a_deterministic_tiled_forecast(at_once):
    torch.manual_seed(6)
    model = trained_like("simvp", dropout=0.3)
    inputs, future = torch.randn(1, 3, 1, 30, 45), torch.zeros(1, 2, 0)
    tiling = Tiling(tile=16, stride=8, pad=8)
    expected, _ = _reference_tiled_forecast(model, inputs, future, 0, tiling, None)
    mean, variance = forecast_field(model, inputs, future, samples=0, chunk=1, tiling=tiling,
                                    windows_at_once=at_once)
    assert variance is None
    torch.testing.assert_close(mean, expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize("at_once", [1, 4, 9])
def test_blending_windows_in_batches_gives_the_blend_of_all_of_them(at_once):
    """The blended sums are added window by window in the same order whatever the batches,
    so mean and spread are the same numbers."""
    generator = torch.Generator().manual_seed(2)
    tiling = Tiling(tile=8, stride=6, pad=2)
    corners = tiling.layout(20, 17)
    mean = torch.rand(2 * len(corners), 3, 8, 8, generator=generator)
    variance = torch.rand(2 * len(corners), 3, 8, 8, generator=generator)
    expected = tiling.blend(mean, variance, 20, 17)
    blender = Blender(tiling, 20, 17)
    by_window = (mean.unflatten(0, (2, -1)), variance.unflatten(0, (2, -1)))
    for start in range(0, len(corners), at_once):
        part = slice(start, start + at_once)
        blender.add(corners[part], by_window[0][:, part].flatten(0, 1),
                    by_window[1][:, part].flatten(0, 1))
    blended = blender.result()
    assert torch.equal(blended[0], expected[0]) and torch.equal(blended[1], expected[1])


def test_an_mc_forecast_in_batches_of_windows_keeps_the_spread_of_the_all_windows_path():
    torch.manual_seed(7)
    model = trained_like("simvp", dropout=0.3)
    inputs, future = torch.randn(1, 3, 1, 32, 32), torch.zeros(1, 2, 0)
    tiling = Tiling(tile=16, stride=8, pad=8)
    _, expected = _reference_tiled_forecast(model, inputs, future, 200, tiling,
                                            torch.Generator().manual_seed(1))
    _, variance = forecast_field(model, inputs, future, samples=200, chunk=50, tiling=tiling,
                                 generator=torch.Generator().manual_seed(2), windows_at_once=3)
    assert 0.8 < float(variance.mean() / expected.mean()) < 1.25
