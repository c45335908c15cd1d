"""Training throughput of each model on the default sizes (params.yaml): sequences per second of
one optimiser step (forward, backward, AdamW) on random windows, the ConvLSTM's unroll by
`unbind` (the project's) against per-step slicing (the naive way, whose backward writes a
zero tensor of the whole sequence for every step), in the same process.

Run: `python bench/training_throughput.py [--steps 4] [--threads 2]`.
"""

from __future__ import annotations

import argparse
import time
from contextlib import contextmanager

import torch

from adapters.params import load_params
from pasture.prediction import convlstm
from pasture.prediction.models import SequenceShape, build_model
from pasture.registry import MODELS
from pasture.prediction.sequences import FeatureEncoder


def sliced_run(self, sequence, state, steps):
    """ConvLSTMCell.run as first written: terms[:, t] per step."""
    terms = self.input_terms(sequence)
    hidden, cell = state
    outputs = []
    for t in range(steps):
        hidden, cell = self.step(None if terms is None else terms[:, t], hidden, cell)
        outputs.append(hidden)
    return torch.stack(outputs, dim=1), (hidden, cell)


@contextmanager
def naive_unroll():
    project = convlstm.ConvLSTMCell.run
    convlstm.ConvLSTMCell.run = sliced_run
    try:
        yield
    finally:
        convlstm.ConvLSTMCell.run = project


def sequences_per_second(model, shape: SequenceShape, batch: int, crop: int,
                         steps: int) -> float:
    inputs = torch.randn(batch, shape.input_steps, shape.input_channels, crop, crop)
    future = torch.randn(batch, shape.output_steps, shape.future_channels)
    targets = torch.randn(batch, shape.output_steps, crop, crop)
    optimiser = torch.optim.AdamW(model.parameters(), lr=1e-3)
    model.train()
    for step in range(steps + 1):
        if step == 1:
            started = time.perf_counter()
        loss = torch.mean(torch.square(model(inputs, future) - targets))
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
    return batch * steps / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--threads", type=int, default=2)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    params = load_params()
    alpha = params.sequences.alpha
    encoder = FeatureEncoder(alpha, 1, 0.0, 1.0, (0.0,) * 365, params.sequences.condition)
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, alpha, alpha)
    for name in MODELS.names():
        loop = params.train.loop_for(name)
        torch.manual_seed(0)
        model = build_model(name, shape, params.train.hyperparameters(name))
        rate = sequences_per_second(model, shape, loop.batch_size, loop.crop, arguments.steps)
        line = (f"{name}: {rate:.1f} sequences/s (batch {loop.batch_size}, crop {loop.crop}, "
                f"{loop.batches_per_epoch * loop.max_epochs * loop.batch_size} sequences at most "
                f"= {loop.batches_per_epoch * loop.max_epochs * loop.batch_size / rate:.0f} s)")
        if name == "convlstm_unet":
            with naive_unroll():
                naive = sequences_per_second(model, shape, loop.batch_size, loop.crop,
                                             arguments.steps)
            line += f"; sliced unroll {naive:.1f} sequences/s, ratio {rate / naive:.2f}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
