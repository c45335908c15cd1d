"""The trained-model store (`catalog.TRAINED_MODEL` folders): weights and what rebuilds them,
training checkpoints and the spread calibration `evaluate` recorded for each model.

`weights.pt` holds only tensors and loads with `torch.load(..., weights_only=True)`; the
architecture, its hyperparameters and the feature encoder are plain JSON beside it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import torch
from threadpoolctl import threadpool_limits
from torch import nn

from pasture.errors import InputError
from pasture.prediction.models import SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder


def run_label(model: str, delta: int) -> str:
    """The DVC stage name of a training run (matrix stage `train`)."""
    return f"train@{delta}-{model}"


@dataclass(frozen=True)
class TrainedModel:
    name: str
    module: nn.Module
    encoder: FeatureEncoder
    description: dict


def save_trained(folder: Path, name: str, shape: SequenceShape, hyperparameters: dict,
                 encoder: FeatureEncoder, weights: dict[str, torch.Tensor],
                 summary: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    torch.save(weights, folder / "weights.pt")
    description = {"model": name, "shape": shape.__dict__, "hyperparameters": hyperparameters,
                   "encoder": encoder.as_dict(), "training": summary}
    (folder / "model.json").write_text(json.dumps(description, indent=2, sort_keys=True) + "\n")


def load_trained(folder: Path) -> TrainedModel:
    """Rebuild a trained model from its folder (the output of one `train` stage)."""
    try:
        description = json.loads((folder / "model.json").read_text())
        weights = torch.load(folder / "weights.pt", weights_only=True)
    except FileNotFoundError as exc:
        raise InputError(str(folder), f"no trained model here ({Path(exc.filename).name} "
                         "missing); `dvc repro` trains it") from None
    shape = SequenceShape(**description["shape"])
    module = build_model(description["model"], shape, description["hyperparameters"])
    module.load_state_dict(weights)
    return TrainedModel(description["model"], module,
                        FeatureEncoder.from_dict(description["encoder"]), description)


def single_torch_thread() -> None:
    """A forecast worker's initializer: one torch and one BLAS thread, for the workers are the
    parallelism (two workers of two BLAS threads each on two cores slow the GP's algebra)."""
    torch.set_num_threads(1)
    threadpool_limits(1)


class CheckpointFile:
    """The last checkpoint of a training run, replaced atomically after every epoch."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def load(self) -> dict | None:
        if not self.path.exists():
            return None
        return torch.load(self.path, weights_only=True)

    def save(self, checkpoint: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_name(self.path.name + f".tmp-{os.getpid()}")
        torch.save(checkpoint, temporary)
        os.replace(temporary, self.path)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def spread_scale(evaluation: Path, model: str, delta: int) -> tuple[float, ...]:
    """The per-lead spread factors `evaluate` calibrated for `model` at `delta`."""
    try:
        scores = json.loads(evaluation.read_text())
        return tuple(scores[f"delta_{delta}"][model]["spread_scale"])
    except (FileNotFoundError, KeyError) as exc:
        raise InputError(str(evaluation), f"no spread_scale for {model} at delta {delta} "
                         f"({exc}); `dvc repro evaluate` writes it") from None
