"""MC dropout cost: one alpha-frame forecast of a field with K stochastic passes.

Side by side, in one process, on one input:
  naive   K separate forward passes over the paper's tiles (32 x 32 windows at stride 16 on the
          16-px reflect-padded field: 49 per 100 x 100 map), blended as the authors do;
  naive field  K separate forward passes over the whole field (no tiles, no batching);
  batched the same tiles, the deterministic stem computed once and the K passes in batches;
  field   the fully convolutional path: the whole field at once, stem once, K batched.
Prints seconds per forecast and the speed-up over `naive`, and training sequences per second.
Run: `python bench/mc_dropout.py [--model convlstm_unet] [--samples 500] [--size 100]`.
The model sizes are the ones in params.yaml (`train.<model>`), or the paper's with --paper.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from pasture.prediction.mc_dropout import forecast_field, naive_mc_forecast
from pasture.prediction.models import SequenceShape, build_model
from pasture.prediction.tiling import Tiling
from adapters.params import load_params
from adapters.profiles import load_profile
from pasture.registry import MODELS

PAPER_PROFILE = Path("profiles/paper.yaml")


def naive_tiled(model, inputs, future, samples: int, tiling: Tiling):
    """K full forward passes, one after another, each over all tiles, then blended."""
    rows, cols = inputs.shape[-2:]
    windows = tiling.split(inputs)
    per_window = future.repeat_interleave(windows.shape[0] // inputs.shape[0], dim=0)
    mean, variance = naive_mc_forecast(model, windows, per_window, samples,
                                       torch.Generator().manual_seed(0))
    return tiling.blend(mean, variance, rows, cols)


def seconds(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="convlstm_unet", choices=MODELS.names())
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--chunk", type=int, default=None, help="passes per batch")
    parser.add_argument("--paper", action="store_true", help="the paper's model sizes")
    parser.add_argument("--threads", type=int, default=2)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    params = load_params()
    alpha = params.sequences.alpha
    sizes = load_profile(PAPER_PROFILE) if arguments.paper else params
    hyper = sizes.train.hyperparameters(arguments.model)
    chunk = arguments.chunk or params.evaluate.mc_chunk
    shape = SequenceShape(2, 1, alpha, alpha)
    torch.manual_seed(0)
    model = build_model(arguments.model, shape, hyper | {"climatology_anchor": True})
    with torch.no_grad():
        model.head.weight.normal_(0, 0.1)
    inputs = torch.randn(1, alpha, 2, arguments.size, arguments.size)
    future = torch.randn(1, alpha, 1)
    tiling = Tiling(32, 16, 16)
    k = arguments.samples
    print(f"{arguments.model} ({sum(p.numel() for p in model.parameters()):,} parameters), "
          f"{alpha} frames, {arguments.size} x {arguments.size}, K = {k}, chunk {chunk}, "
          f"{arguments.threads} threads")
    naive = seconds(lambda: naive_tiled(model, inputs, future, k, tiling))
    plain_field = seconds(lambda: naive_mc_forecast(model, inputs, future, k,
                                                    torch.Generator().manual_seed(0)))
    batched = seconds(lambda: forecast_field(model, inputs, future, k, chunk, tiling,
                                             torch.Generator().manual_seed(0)))
    field = seconds(lambda: forecast_field(model, inputs, future, k, chunk, None,
                                           torch.Generator().manual_seed(0)))
    print(f"naive   (K passes over {len(tiling.layout(arguments.size, arguments.size))} tiles): "
          f"{naive:8.2f} s per forecast")
    print(f"naive field (K whole-field passes): {plain_field:8.2f} s per forecast  "
          f"x{naive / plain_field:5.1f} vs naive")
    print(f"batched (tiles, stem once):        {batched:8.2f} s per forecast  "
          f"x{naive / batched:5.1f} vs naive")
    print(f"field   (whole field, stem once):  {field:8.2f} s per forecast  "
          f"x{naive / field:5.1f} vs naive")

    crop, batch = params.train.loop.crop, params.train.loop.batch_size
    optimiser = torch.optim.AdamW(model.parameters(), lr=1e-3)
    x = torch.randn(batch, alpha, 2, crop, crop)
    f = torch.randn(batch, alpha, 1)
    y = torch.randn(batch, alpha, crop, crop)
    model.train()

    def step() -> None:
        loss = torch.mean(torch.square(model(x, f) - y))
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()

    step()
    steps = 5
    elapsed = seconds(lambda: [step() for _ in range(steps)])
    print(f"training: {steps * batch / elapsed:8.1f} sequences per second "
          f"({crop} x {crop} windows, batch {batch})")


if __name__ == "__main__":
    main()
