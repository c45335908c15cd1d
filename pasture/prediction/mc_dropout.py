"""Monte Carlo dropout: K stochastic passes give a per-pixel mean and variance per lead time.

Only running moments are kept (Chan et al.'s parallel update), never the K samples. The fast
path computes the deterministic stem (everything before the first dropout) once and pushes the
K passes through the rest in batches; `naive_mc_forecast` is the K-separate-passes reference the
benchmark compares it with.
"""

from __future__ import annotations

import torch
from torch import nn

from pasture.prediction.layers import dropout_generator
from pasture.prediction.tiling import Blender, Tiling


class RunningMoments:
    """Mean and variance over samples arriving in batches along axis 0."""

    def __init__(self) -> None:
        self.count = 0
        self.mean: torch.Tensor | None = None
        self.m2: torch.Tensor | None = None

    def update(self, samples: torch.Tensor) -> None:
        samples = samples.double()
        n = samples.shape[0]
        batch_mean = samples.mean(dim=0)
        # one sample has no spread of its own: skip the zeros (the same numbers, less work)
        batch_m2 = None if n == 1 else torch.square(samples - batch_mean).sum(dim=0)
        if self.mean is None:
            self.count, self.mean = n, batch_mean
            self.m2 = torch.zeros_like(batch_mean) if batch_m2 is None else batch_m2
            return
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * (n / total)
        spread = torch.square(delta) * (self.count * n / total)
        self.m2 = self.m2 + spread if batch_m2 is None else self.m2 + batch_m2 + spread
        self.count = total

    @property
    def variance(self) -> torch.Tensor:
        """Sample variance (K - 1 in the denominator); zeros for a single sample."""
        if self.mean is None:
            raise ValueError("no samples yet")
        return self.m2 / max(self.count - 1, 1)


def stochastic_mode(model: nn.Module) -> None:
    """BatchNorm in inference mode, dropout on: the paper's MC dropout set-up."""
    model.eval()
    for module in model.modules():
        if isinstance(module, nn.modules.dropout._DropoutNd):
            module.train()


def deterministic_forecast(model: nn.Module, inputs: torch.Tensor,
                           future: torch.Tensor) -> torch.Tensor:
    """One pass with dropout off (the paper's "without UE")."""
    model.eval()
    with torch.inference_mode():
        return model(inputs, future)


def mc_forecast(model: nn.Module, inputs: torch.Tensor, future: torch.Tensor, samples: int,
                chunk: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and variance (B, T_out, M, N) of `samples` stochastic passes, batched by `chunk`,
    the dropout masks drawn from `generator`."""
    if samples < 2:
        raise ValueError(f"MC dropout needs at least 2 samples, got {samples}")
    stochastic_mode(model)
    moments = RunningMoments()
    batch = inputs.shape[0]
    with torch.inference_mode(), dropout_generator(model, generator):
        stemmed = model.stem(inputs, future)
        done = 0
        while done < samples:
            size = min(chunk, samples - done)
            repeat = (size,) + (1,) * (stemmed.dim() - 1)
            out = model.from_stem(stemmed.repeat(repeat), inputs.repeat(
                (size,) + (1,) * (inputs.dim() - 1)), future.repeat((size, 1, 1)))
            moments.update(out.unflatten(0, (size, batch)))
            done += size
    return moments.mean.float(), moments.variance.float()


def naive_mc_forecast(model: nn.Module, inputs: torch.Tensor, future: torch.Tensor,
                      samples: int, generator: torch.Generator,
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """K separate full forward passes: the reference the batched path must match."""
    stochastic_mode(model)
    moments = RunningMoments()
    with torch.inference_mode(), dropout_generator(model, generator):
        for _ in range(samples):
            moments.update(model(inputs, future)[None])
    return moments.mean.float(), moments.variance.float()


def forecast_field(model: nn.Module, inputs: torch.Tensor, future: torch.Tensor,
                   samples: int, chunk: int, tiling: Tiling | None,
                   generator: torch.Generator | None = None,
                   windows_at_once: int | None = None,
                   ) -> tuple[torch.Tensor, torch.Tensor | None]:
    """A whole field (B, T_in, C, M, N): mean and variance (None with `samples` 0, the
    deterministic forecast, which needs no `generator`), either fully convolutional (`tiling`
    None) or by blended windows.

    With `windows_at_once`, the windows are forecast that many at a time and blended into the
    field's sums as they come, so memory is bounded by the field, not by its window count.
    At least as many as the field has gives the numbers of all windows at once; fewer give the
    same deterministic forecast, while each batch's dropout masks are drawn in turn from
    `generator` (other masks, the same distribution)."""
    if samples != 0 and generator is None:
        raise ValueError("an MC dropout forecast needs a torch.Generator for its masks")
    if windows_at_once is not None and windows_at_once < 1:
        raise ValueError(f"windows_at_once must be >= 1 or None, got {windows_at_once}")
    if tiling is None:
        return _forecast(model, inputs, future, samples, chunk, generator)
    rows, cols = inputs.shape[-2:]
    corners = tiling.layout(rows, cols)
    padded = tiling.padded(inputs)
    step = len(corners) if windows_at_once is None else windows_at_once
    blender = Blender(tiling, rows, cols)
    for start in range(0, len(corners), step):
        batch = corners[start:start + step]
        windows = tiling.windows(padded, batch)
        per_window = future.repeat_interleave(len(batch), dim=0)
        mean, variance = _forecast(model, windows, per_window, samples, chunk, generator)
        blender.add(batch, mean, variance)
        del windows, mean, variance
    return blender.result()


def _forecast(model: nn.Module, inputs: torch.Tensor, future: torch.Tensor, samples: int,
              chunk: int, generator: torch.Generator | None,
              ) -> tuple[torch.Tensor, torch.Tensor | None]:
    if samples == 0:
        return deterministic_forecast(model, inputs, future), None
    return mc_forecast(model, inputs, future, samples, chunk, generator)
