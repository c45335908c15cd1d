"""Registered forecasters: self-contained pyfunc models (loaded in a process that cannot import
this project), the test scores on their versions and the champion alias, on a real MLflow
store."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from adapters.model_registry import (
    EXPORT_BATCH,
    ScoredVersion,
    champion,
    champion_uri,
    register_forecaster,
    scored_version,
    set_champion,
)
from adapters.model_store import TrainedModel, load_trained, save_trained
from adapters.tracking import configure_tracking
from pasture.forecasting.interface import Inputs
from pasture.forecasting.network import NetworkForecaster
from pasture.prediction.models import SequenceShape, build_model
from pasture.history.crop_prior import CropPrior
from pasture.prediction.sequences import FeatureEncoder
from tests.conftest import REPO_ROOT

ALPHA, ROWS, COLS = 3, 12, 10
#: The exported graph and the module agree to float32 rounding (their kernels may batch and
#: order sums differently); the dropout masks are the same draws.
FLOAT32 = 1e-6
HYPERPARAMETERS = {
    "convlstm_unet": {"channels": [4, 8], "encoder_layers": 1, "decoder_layers": 1,
                      "dropout": 0.2, "climatology_anchor": True, "level_branch": 8},
    "simvp": {"patch": 2, "hidden": 8, "blocks": 1, "kernel": 3, "dropout": 0.2,
              "climatology_anchor": True, "level_branch": 8},
}
#: Runs in a fresh interpreter that cannot import the project: its packages are refused and
#: its folder is off sys.path, as on a machine with only MLflow and torch installed. Arguments:
#: the project root, then a model URI, an input .npz and an output .npz per model.
WITHOUT_PROJECT = """
import importlib.abc, json, sys
from pathlib import Path
repo = Path(sys.argv[1]).resolve()
sys.path = [p for p in sys.path if p and Path(p).resolve() != repo]
class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pasture", "adapters", "stages", "flows", "tests"):
            raise ModuleNotFoundError(f"{name} is not installed here")
sys.meta_path.insert(0, Refuse())
import numpy as np, mlflow
signatures = []
for uri, inputs_file, outputs_file in zip(*[iter(sys.argv[2:])] * 3, strict=True):
    model = mlflow.pyfunc.load_model(uri)
    data = np.load(inputs_file)
    inputs = {"heights_mm": data["heights_mm"], "days_of_year": data["days_of_year"]}
    plain = model.predict(inputs, params={"samples": 0})
    mc = model.predict(inputs, params={"samples": 6, "chunk": 4, "seed": 3})
    np.savez(outputs_file, mean=plain["mean_mm"], std=plain["std_mm"], mc_mean=mc["mean_mm"],
             mc_std=mc["std_mm"])
    signatures.append(str(model.metadata.signature))
mine = [m.__name__ for m in list(sys.modules.values())
        if any(str(getattr(m, "__file__", "") or "").startswith(str(repo / d))
               for d in ("pasture", "adapters", "stages", "flows"))]
print(json.dumps({"project_modules": mine, "signatures": signatures}))
"""


#: The conditioning each model is registered with here: both encodings are checked.
CONDITIONS = {"convlstm_unet": "climatology", "simvp": "crop_ensemble"}


def trained_folder(tmp_path: Path, name: str, seed: int) -> Path:
    climatology = tuple(60.0 + 30.0 * np.sin(np.arange(365) / 58.0))
    prior = None
    if CONDITIONS[name] == "crop_ensemble":    # 4 members growing 0..60 kg/ha a day, cut on 190
        dry_matter = np.linspace(0.0, 8000.0, 513)
        prior = CropPrior(np.random.default_rng(seed).uniform(0.0, 60.0, (4, 365 + ALPHA)),
                          (2001, 2002, 2003, 2004), (190,), 1500.0, dry_matter,
                          25.0 + dry_matter / 40.0)
    encoder = FeatureEncoder(ALPHA, 1, 80.0, 25.0, climatology, CONDITIONS[name], prior)
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, ALPHA, ALPHA)
    torch.manual_seed(seed)
    module = build_model(name, shape, HYPERPARAMETERS[name])
    with torch.no_grad():
        for parameter in module.parameters():   # a trained model: no zero-initialised head
            parameter.add_(0.05 * torch.randn_like(parameter))
    folder = tmp_path / f"{name}-delta1"
    save_trained(folder, name, shape, HYPERPARAMETERS[name], encoder, module.state_dict(),
                 {"best_epoch": 1})
    return folder


def deterministic_mean(trained: TrainedModel, inputs_mm: np.ndarray,
                       days: np.ndarray) -> np.ndarray:
    """The project's own forecast without dropout, which the pyfunc's must equal."""
    network = NetworkForecaster(trained.module, trained.encoder)
    return network.forecast(Inputs(inputs_mm, days, 1.0), 0, 0).mean_mm


def pyfunc_order_mc(trained: TrainedModel, heights_mm: np.ndarray, days: np.ndarray,
                    samples: int, chunk: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (mm) of the project's module, dropout on, over the rows in the order the
    pyfunc calls its exported program (passes of `chunk`, EXPORT_BATCH rows a call), torch's
    generator seeded with `seed` as the pyfunc seeds it: the masks are the same draws."""
    from pasture.prediction.mc_dropout import RunningMoments, stochastic_mode

    inputs, future = trained.encoder.encode(heights_mm, days)
    stochastic_mode(trained.module)
    moments = RunningMoments()
    with torch.random.fork_rng(devices=[]), torch.inference_mode():
        torch.manual_seed(seed)
        for done in range(0, samples, chunk):
            size = min(chunk, samples - done)
            rows, rows_future = inputs.repeat(size, 1, 1, 1, 1), future.repeat(size, 1, 1)
            passes = torch.cat([trained.module(rows[first:first + EXPORT_BATCH],
                                               rows_future[first:first + EXPORT_BATCH])
                                for first in range(0, len(rows), EXPORT_BATCH)])
            moments.update(passes.unflatten(0, (size, len(heights_mm))).float())
    mean_mm = np.maximum(trained.encoder.to_mm(moments.mean.float().double().numpy()), 0.0)
    return mean_mm, np.sqrt(moments.variance.float().double().numpy()) * trained.encoder.std_mm


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setenv("PASTURE_MLFLOW_ARTIFACT_ROOT", str(tmp_path / "mlruns"))
    configure_tracking("registry-test")
    return tmp_path


def sequence(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    heights = 70.0 + 20.0 * rng.random((1, ALPHA, ROWS, COLS))
    return heights, np.arange(150, 150 + 2 * ALPHA)[None]


@pytest.mark.parametrize("name", ["convlstm_unet", "simvp"])
def test_a_registered_model_forecasts_through_pyfunc_without_the_project(store, name):
    import mlflow

    folder = trained_folder(store, name, seed=4)
    trained = load_trained(folder)
    heights, days = sequence(np.random.default_rng(0))
    with mlflow.start_run():
        registered, version = register_forecaster(trained, folder, heights, days)
    assert registered == f"pasture-{name}-delta1" and version == "1"
    batch = np.concatenate([heights, heights[:, ::-1] + 5.0])     # two forecasts at once
    batch_days = np.concatenate([days, days + 40])
    np.savez(store / "inputs.npz", heights_mm=batch, days_of_year=batch_days)
    result = subprocess.run(
        [sys.executable, "-c", WITHOUT_PROJECT, str(REPO_ROOT), f"models:/{registered}/1",
         str(store / "inputs.npz"), str(store / "outputs.npz")],
        cwd=store, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads(result.stdout.strip().splitlines()[-1])
    assert info["project_modules"] == []
    (signature,) = info["signatures"]
    assert "heights_mm" in signature and "samples" in signature
    out = np.load(store / "outputs.npz")
    for b in range(2):
        mean = deterministic_mean(trained, batch[b], batch_days[b])
        np.testing.assert_allclose(out["mean"][b], mean, rtol=FLOAT32, atol=0)
        assert np.isnan(out["std"][b]).all()
    # MC dropout of the batch: the project's module over the rows as the pyfunc runs them
    expected_mean, expected_std = pyfunc_order_mc(trained, batch, batch_days, 6, 4, seed=3)
    np.testing.assert_allclose(out["mc_mean"], expected_mean, rtol=FLOAT32, atol=0)
    np.testing.assert_allclose(out["mc_std"], expected_std, rtol=1e-4, atol=1e-5)
    assert (out["mc_std"] > 0).mean() > 0.9
    # the version knows the model folder it came from, so evaluate finds it by hash
    found = scored_version(name, 1, folder)
    assert found is not None and found.version == "1" and found.model_id


def test_the_champion_is_the_best_model_that_beats_every_baseline():
    scores = {"simvp": {"rmse": 9.0}, "convlstm_unet": {"rmse": 8.0},
              "persistence": {"rmse": 10.0}, "gp_paper": {"rmse": 8.5}}
    assert champion(scores, ["simvp", "convlstm_unet"], ["persistence", "gp_paper"]) \
        == "convlstm_unet"
    scores["gp_paper"]["rmse"] = 7.0                    # a baseline beats both: no champion
    assert champion(scores, ["simvp", "convlstm_unet"], ["persistence", "gp_paper"]) is None


def test_the_champion_alias_moves_to_the_new_winner_and_leaves_the_others(store):
    import mlflow

    client = mlflow.MlflowClient()
    for name in ("simvp", "convlstm_unet"):
        client.create_registered_model(f"pasture-{name}-delta1")
        client.create_model_version(f"pasture-{name}-delta1", "file:///nowhere")
    assert champion_uri(1) is None
    set_champion(1, ScoredVersion("pasture-simvp-delta1", "1", None), ["simvp", "convlstm_unet"])
    assert champion_uri(1) == "models:/pasture-simvp-delta1@champion"
    set_champion(1, ScoredVersion("pasture-convlstm_unet-delta1", "1", None),
                 ["simvp", "convlstm_unet"])
    assert champion_uri(1) == "models:/pasture-convlstm_unet-delta1@champion"
    assert "champion" not in client.get_registered_model("pasture-simvp-delta1").aliases
    set_champion(1, None, ["simvp", "convlstm_unet"])
    assert champion_uri(1) is None and champion_uri(4) is None
