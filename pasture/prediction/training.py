"""Training with early stopping on validation years, resumable from a checkpoint.

Every epoch draws its sequences from a generator seeded by (seed, epoch) and its dropout masks
from a torch generator seeded from that one, so an interrupted run resumed from its last
checkpoint continues the uninterrupted run's training from the same state (to float rounding:
about one resume in four differs in the ninth digit of the next epoch's loss, and drifts from
there; uninterrupted runs are bit-identical). Checkpoints are plain dicts of tensors and
numbers: they load with `torch.load(..., weights_only=True)`, never unpickling code.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from pasture.prediction.layers import dropout_generator
from pasture.prediction.sequences import SequenceSampler


@dataclass(frozen=True)
class TrainConfig:
    max_epochs: int
    patience: int
    batch_size: int
    batches_per_epoch: int
    validation_batches: int
    learning_rate: float
    weight_decay: float
    gradient_clip: float
    seed: int


@dataclass
class TrainState:
    epoch: int = 0
    best_validation: float = math.inf
    best_epoch: int = -1
    epochs_without_improvement: int = 0
    train_loss: list[float] = field(default_factory=list)
    validation_loss: list[float] = field(default_factory=list)
    seconds: float = 0.0
    sequences_seen: int = 0


EpochCallback = Callable[[TrainState], None]
SaveCheckpoint = Callable[[dict], None]


def _epoch_generator(seed: int, epoch: int, role: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, epoch, role]))


def validation_loss(model: nn.Module, batches: list[tuple[torch.Tensor, ...]]) -> float:
    """Mean squared error with dropout and BatchNorm in inference mode (deterministic)."""
    model.eval()
    total, count = 0.0, 0
    with torch.inference_mode():
        for inputs, future, targets in batches:
            total += float(torch.square(model(inputs, future) - targets).sum())
            count += targets.numel()
    return total / count


def fixed_batches(sampler: SequenceSampler, config: TrainConfig) -> list[tuple[torch.Tensor, ...]]:
    rng = _epoch_generator(config.seed, 0, 1)
    return [sampler.batch(rng, config.batch_size) for _ in range(config.validation_batches)]


def train(
    model: nn.Module,
    training: SequenceSampler,
    validation: SequenceSampler,
    config: TrainConfig,
    save: SaveCheckpoint | None = None,
    resume: dict | None = None,
    on_epoch: EpochCallback | None = None,
    extra: dict | None = None,
) -> tuple[TrainState, dict[str, torch.Tensor]]:
    """Train `model` (in place) and return the final state and the best weights.

    After every epoch `save` gets a checkpoint (weights, optimiser, best weights, progress and
    `extra`, e.g. an MLflow run id); passing one back as `resume` continues where it ended.
    """
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    state = TrainState()
    best_weights = copy.deepcopy(model.state_dict())
    extra = dict(extra or {})
    if resume is not None:
        model.load_state_dict(resume["model"])
        optimiser.load_state_dict(resume["optimiser"])
        best_weights = resume["best_model"]
        state = TrainState(**resume["state"])
    validation_set = fixed_batches(validation, config)
    while state.epoch < config.max_epochs and state.epochs_without_improvement < config.patience:
        started = time.perf_counter()
        rng = _epoch_generator(config.seed, state.epoch, 0)
        generator = torch.Generator().manual_seed(int(rng.integers(2**62)))
        model.train()
        losses = []
        with dropout_generator(model, generator):
            for _ in range(config.batches_per_epoch):
                inputs, future, targets = training.batch(rng, config.batch_size)
                loss = torch.mean(torch.square(model(inputs, future) - targets))
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), config.gradient_clip)
                optimiser.step()
                losses.append(float(loss.detach()))
        val = validation_loss(model, validation_set)
        state.train_loss.append(float(np.mean(losses)))
        state.validation_loss.append(val)
        if val < state.best_validation:
            state.best_validation, state.best_epoch = val, state.epoch
            state.epochs_without_improvement = 0
            best_weights = copy.deepcopy(model.state_dict())
        else:
            state.epochs_without_improvement += 1
        state.epoch += 1
        state.sequences_seen += config.batches_per_epoch * config.batch_size
        state.seconds += time.perf_counter() - started
        if save is not None:
            save({"model": model.state_dict(), "optimiser": optimiser.state_dict(),
                  "best_model": best_weights, "state": asdict(state), "extra": extra})
        if on_epoch is not None:
            on_epoch(state)
    return state, best_weights
