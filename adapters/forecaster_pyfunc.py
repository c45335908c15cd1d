"""A registered forecaster as an MLflow pyfunc model that loads without this project.

MLflow stores this file inside every registered forecast model ("models from code") and runs it
on `mlflow.pyfunc.load_model`: it imports only numpy, torch and mlflow, never `pasture`. The
network travels as two `torch.export` programs (dropout off, and dropout on for Monte Carlo
passes) for the field shape it was trained on and a fixed number of rows a call (a batch runs
in slices), and `forecaster.json` carries what turns maps in millimetres into the network's
tensors and back (normalisation, day-of-year climatology,
conditioning and the crop-model ensemble's member growth where the model takes it, alpha,
delta). Why `torch.export` rather than `code_paths` or pickling: the
exported graph is the model, so a version keeps loading after the project's code has moved on,
and no copy of the project's packages lands on a user's `sys.path`.

Input (a dict of arrays): `heights_mm` (B, alpha, rows, cols), the alpha input maps at the
model's stride `delta` days; `days_of_year` (B, 2 alpha), the 365-day calendar day (1..365;
in leap years February 29 shares February 28's day) of each input and each predicted frame.
Output: `mean_mm` and `std_mm` (B, alpha, rows, cols), the forecast of the next alpha frames.
Params: `samples` Monte Carlo dropout passes (0: one deterministic pass, `std_mm` NaN),
`chunk` passes batched together, `seed` of the dropout masks. `std_mm` is the raw MC spread:
the pipeline's `evaluate` stage records its per-lead calibration on the model version (tag
`spread_scale`). This encoding and the moment update repeat the project's own
(`pasture.prediction.sequences.FeatureEncoder` and `CropPrior`, `pasture.prediction.mc_dropout`)
because this file must not import the project; a test checks that both give the same forecast.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import torch
from mlflow.pyfunc import PythonModel

def crop_ensemble(prior: dict, origin_mm: np.ndarray, origin_day: np.ndarray,
                  leads: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The crop-model ensemble's mean and std of field-mean height `leads` days after each
    origin (`pasture.prediction.sequences.CropPrior.forecast`)."""
    growth = np.asarray(prior["growth_kg_ha"])
    dry_matter, height = np.asarray(prior["dry_matter_kg_ha"]), np.asarray(prior["height_mm"])
    mowing = np.zeros(366, dtype=bool)
    mowing[prior["mowing_days"]] = True
    state = np.repeat(np.interp(origin_mm, height, dry_matter)[:, None], len(growth), axis=1)
    mean, std = np.empty((len(state), len(leads))), np.empty((len(state), len(leads)))
    for lead in range(1, int(leads.max()) + 1):
        state = np.maximum(state + growth[:, origin_day + lead - 2].T, 0.0)
        cut = mowing[(origin_day - 1 + lead) % 365 + 1][:, None]
        state = np.where(cut, np.minimum(state, prior["residual_kg_ha"]), state)
        for column in np.flatnonzero(leads == lead):
            member_heights = np.interp(state, dry_matter, height)
            mean[:, column], std[:, column] = member_heights.mean(1), member_heights.std(1)
    return mean, std


class PastureForecaster(PythonModel):
    # `predict` is untyped on purpose: the signature given at logging describes the dict of
    # arrays. MLflow's own switch for such classes (set by its ChatModel) spares the log its
    # "add type hints" warning, which a warnings filter cannot silence (MLflow resets them)
    _skip_type_hint_validation = True

    def load_context(self, context: Any) -> None:
        """The config now, each program on its first use: loading one costs seconds (the
        ConvLSTM's unrolled graph), and most callers need only one of the two."""
        self.config = json.loads(Path(context.artifacts["config"]).read_text())
        self.files = {mode: context.artifacts[mode] for mode in ("deterministic", "mc_dropout")}
        self.programs: dict[str, torch.nn.Module] = {}

    def program(self, mode: str) -> torch.nn.Module:
        if mode not in self.programs:
            self.programs[mode] = torch.export.load(self.files[mode]).module()
        return self.programs[mode]

    def call(self, program: torch.nn.Module, inputs: torch.Tensor,
             future: torch.Tensor) -> torch.Tensor:
        """`program` over a batch of any size, in slices of the rows it was exported for
        (versions exported with a free batch size have no `export_batch`: one call)."""
        rows = self.config.get("export_batch") or len(inputs)
        return torch.cat([program(inputs[first:first + rows], future[first:first + rows])
                          for first in range(0, len(inputs), rows)])

    def encode(self, heights_mm: np.ndarray,
               days_of_year: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        config, alpha = self.config, self.config["alpha"]
        mean, std = config["mean_mm"], config["std_mm"]
        frames_mm = np.asarray(heights_mm, dtype=np.float64)
        heights = (frames_mm - mean) / std
        channels = [heights]
        future = np.zeros((days_of_year.shape[0], alpha, 0))
        if config["condition"] != "none":
            climatology_mm = np.asarray(config["climatology_mm"])[days_of_year - 1]
            climatology = (climatology_mm - mean) / std
            channels.append(np.broadcast_to(climatology[:, :alpha, None, None], heights.shape))
            future = climatology[:, alpha:, None]
        if config["condition"] == "crop_ensemble":
            origin_mm = frames_mm[:, -1].mean(axis=(1, 2))
            ensemble_mean, spread = crop_ensemble(config["prior"], origin_mm,
                                                  days_of_year[:, alpha - 1],
                                                  config["delta"] * np.arange(1, alpha + 1))
            level = climatology_mm[:, alpha - 1, None] + ensemble_mean - origin_mm[:, None]
            future = np.stack([(level - mean) / std, spread / std], axis=2)
        inputs = np.stack(channels, axis=2)
        return (torch.from_numpy(inputs.astype(np.float32)),
                torch.from_numpy(future.astype(np.float32)))

    def predict(self, context, model_input, params=None):  # untyped: MLflow reads hints
        """`model_input` a dict of arrays, returns a dict of arrays (module docstring)."""
        options = self.config["predict_defaults"] | (params or {})
        heights = np.asarray(model_input["heights_mm"], dtype=np.float64)
        days = np.asarray(model_input["days_of_year"], dtype=np.int64)
        alpha = self.config["alpha"]
        if heights.ndim != 4 or heights.shape[1] != alpha or days.shape != (len(heights),
                                                                            2 * alpha):
            raise ValueError(f"heights_mm must be (B, {alpha}, rows, cols) and days_of_year "
                             f"(B, {2 * alpha}); got {heights.shape} and {days.shape}")
        if days.min() < 1 or days.max() > 365:
            raise ValueError("days_of_year must lie in 1..365 (the 365-day calendar)")
        inputs, future = self.encode(heights, days)
        samples, chunk = int(options["samples"]), max(1, int(options["chunk"]))
        with torch.inference_mode():
            if samples == 0:
                mean = self.call(self.program("deterministic"), inputs, future)
                variance = None
            else:
                mean, variance = self.monte_carlo(inputs, future, samples, chunk,
                                                  int(options["seed"]))
        scale, offset = self.config["std_mm"], self.config["mean_mm"]
        mean_mm = np.maximum(mean.double().numpy() * scale + offset, 0.0)
        std_mm = (np.full_like(mean_mm, np.nan) if variance is None
                  else np.sqrt(variance.double().numpy()) * scale)
        return {"mean_mm": mean_mm, "std_mm": std_mm}

    def monte_carlo(self, inputs: torch.Tensor, future: torch.Tensor, samples: int, chunk: int,
                    seed: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and sample variance of `samples` passes, merged batch by batch (Chan et al.),
        the masks drawn from torch's generator seeded with `seed` (the caller's is kept)."""
        if samples < 2:
            raise ValueError(f"MC dropout needs at least 2 samples, got {samples}")
        batch = inputs.shape[0]
        count, mean, m2 = 0, None, None
        stochastic = self.program("mc_dropout")
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            done = 0
            while done < samples:
                size = min(chunk, samples - done)
                out = self.call(stochastic, inputs.repeat(size, 1, 1, 1, 1),
                                future.repeat(size, 1, 1))
                drawn = out.unflatten(0, (size, batch)).double()
                batch_mean = drawn.mean(dim=0)
                batch_m2 = torch.square(drawn - batch_mean).sum(dim=0)
                if mean is None:
                    count, mean, m2 = size, batch_mean, batch_m2
                else:
                    total = count + size
                    delta = batch_mean - mean
                    mean = mean + delta * (size / total)
                    m2 = m2 + batch_m2 + torch.square(delta) * (count * size / total)
                    count = total
                done += size
        return mean.float(), (m2 / max(count - 1, 1)).float()


mlflow.models.set_model(PastureForecaster())
