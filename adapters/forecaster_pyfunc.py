"""A registered forecaster as an MLflow pyfunc model that loads without this project.

MLflow stores this file inside every registered forecast model ("models from code") and runs it
on `mlflow.pyfunc.load_model`: it imports only numpy, torch and mlflow, never `pasture`. The
network travels as two `torch.export` programs (dropout off, and dropout on for Monte Carlo
passes) for the field shape it was trained on, and `forecaster.json` carries what turns maps in
millimetres into the network's tensors and back (normalisation, day-of-year climatology,
conditioning, alpha, delta). Why `torch.export` rather than `code_paths` or pickling: the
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
(`pasture.prediction.sequences.FeatureEncoder`, `pasture.prediction.mc_dropout`) because this
file must not import the project; a test checks that both give the same forecast.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mlflow
import numpy as np
import torch
from mlflow.pyfunc import PythonModel

class PastureForecaster(PythonModel):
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

    def encode(self, heights_mm: np.ndarray,
               days_of_year: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        config, alpha = self.config, self.config["alpha"]
        mean, std = config["mean_mm"], config["std_mm"]
        heights = (np.asarray(heights_mm, dtype=np.float64) - mean) / std
        channels = [heights]
        future = np.zeros((days_of_year.shape[0], alpha, 0))
        if config["condition"] == "climatology":
            climatology = (np.asarray(config["climatology_mm"])[days_of_year - 1] - mean) / std
            channels.append(np.broadcast_to(climatology[:, :alpha, None, None], heights.shape))
            future = climatology[:, alpha:, None]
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
                mean = self.program("deterministic")(inputs, future)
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
                out = stochastic(inputs.repeat(size, 1, 1, 1, 1), future.repeat(size, 1, 1))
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
