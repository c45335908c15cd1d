"""Trained forecasters in MLflow's model registry: self-contained pyfunc versions, the test
metrics `evaluate` attaches to them, and the `champion` alias.

`register_forecaster` logs a trained model as the pyfunc of `adapters/forecaster_pyfunc.py`
(MLflow stores that file with the model, so loading needs MLflow and torch only), with a
tensor signature, params and a real input example, and tags the version with the DVC hash of
the model folder it came from (`dvc_md5`): `evaluate` finds the version it scored by that hash,
whichever run registered it.

The champion rule (per stride): among the trained models whose calibrated test RMSE is lower
than every baseline's (the simple baselines and the fitted GPs), the one with the lowest RMSE
gets the alias `champion` on its version; the alias leaves every other model of that stride.
When no model beats every baseline, the stride has no champion. `champion_uri(delta)` names it
(`models:/pasture-<model>-delta<d>@champion`), which is what operational code loads.
"""

from __future__ import annotations

import json
import sys
import tempfile
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from adapters.model_store import TrainedModel, single_torch_thread
from adapters.tables import TRACKED_DIGITS, significant
from adapters.tracking import dvc_md5
from pasture.prediction.mc_dropout import stochastic_mode

PYFUNC_CODE = Path(__file__).with_name("forecaster_pyfunc.py")
CHAMPION = "champion"
#: The pyfunc's params when a caller gives none: MC passes, passes per batch, mask seed.
PREDICT_DEFAULTS = {"samples": 10, "chunk": 4, "seed": 0}


def registered_name(model: str, delta: int) -> str:
    return f"pasture-{model}-delta{delta}"


#: Forecasts per call of an exported program; the pyfunc runs a larger batch in slices. The
#: shape is fixed because a free batch size triples the ConvLSTM's export time (17 s against
#: 6 s) and slows its loading by half, and the field shape is fixed anyway (patch padding and
#: ceil pooling make the graph depend on it).
EXPORT_BATCH = 1


def _export(module: torch.nn.Module, inputs: torch.Tensor, future: torch.Tensor,
            path: Path, stochastic: bool) -> None:
    """`module` as a torch.export program for `inputs` and `future` of EXPORT_BATCH rows, with
    dropout off or (`stochastic`) on."""
    if stochastic:
        stochastic_mode(module)
    else:
        module.eval()
    torch.export.save(torch.export.export(module, (inputs, future), strict=False), path)


def _export_programs(module: torch.nn.Module, inputs: torch.Tensor, future: torch.Tensor,
                     deterministic: Path, mc_dropout: Path) -> None:
    """Both programs at once, one process each: tracing is single-threaded Python (about 10 s
    a program for the ConvLSTM), so two processes halve it."""
    with ProcessPoolExecutor(2, initializer=single_torch_thread) as pool:
        done = [pool.submit(_export, module, inputs, future, path, stochastic)
                for path, stochastic in ((deterministic, False), (mc_dropout, True))]
        for future_result in done:
            future_result.result()


def register_forecaster(trained: TrainedModel, folder: Path, example_mm: np.ndarray,
                        example_days: np.ndarray) -> tuple[str, str]:
    """Inside an active run: log `trained` (from the model folder `folder`) as a pyfunc model
    registered under its name, with `example_mm` (1, alpha, rows, cols) and `example_days`
    (1, 2 alpha) as its input example; returns the registered name and version."""
    import mlflow
    from mlflow.models import ModelSignature
    from mlflow.types import ParamSchema, ParamSpec, Schema, TensorSpec

    encoder, module = trained.encoder, trained.module
    name = registered_name(trained.name, encoder.delta)
    alpha, (rows, cols) = encoder.alpha, example_mm.shape[-2:]
    inputs, future = encoder.encode(example_mm[:1].repeat(EXPORT_BATCH, axis=0),
                                    example_days[:1].repeat(EXPORT_BATCH, axis=0))
    with tempfile.TemporaryDirectory() as scratch:
        files = {"deterministic": Path(scratch) / "deterministic.pt2",
                 "mc_dropout": Path(scratch) / "mc_dropout.pt2",
                 "config": Path(scratch) / "forecaster.json"}
        _export_programs(module, inputs, future, files["deterministic"], files["mc_dropout"])
        files["config"].write_text(json.dumps(
            {**encoder.as_dict(), "model": trained.name, "rows": int(rows), "cols": int(cols),
             "architecture": trained.description, "predict_defaults": PREDICT_DEFAULTS,
             "export_batch": EXPORT_BATCH},
            indent=1, sort_keys=True))
        field = (-1, alpha, int(rows), int(cols))
        signature = ModelSignature(
            inputs=Schema([TensorSpec(np.dtype(np.float64), field, "heights_mm"),
                           TensorSpec(np.dtype(np.int64), (-1, 2 * alpha), "days_of_year")]),
            outputs=Schema([TensorSpec(np.dtype(np.float64), field, "mean_mm"),
                            TensorSpec(np.dtype(np.float64), field, "std_mm")]),
            params=ParamSchema([ParamSpec(key, "long", value)
                                for key, value in PREDICT_DEFAULTS.items()]))
        info = mlflow.pyfunc.log_model(
            name="model", python_model=str(PYFUNC_CODE),
            artifacts={key: str(path) for key, path in files.items()},
            signature=signature,
            input_example=({"heights_mm": example_mm.astype(np.float64),
                            "days_of_year": example_days.astype(np.int64)},
                           {"samples": 0}),
            pip_requirements=[f"torch=={torch.__version__.split('+')[0]}",
                              f"mlflow=={mlflow.__version__}", f"numpy=={np.__version__}"],
            registered_model_name=name)
    version = str(info.registered_model_version)
    client = mlflow.MlflowClient()
    for key, value in {"dvc_md5": dvc_md5(folder), "logged_model_id": info.model_id,
                       "model": trained.name,
                       "delta": str(encoder.delta), "field": f"{rows}x{cols}"}.items():
        client.set_model_version_tag(name, version, key, value)
    return name, version


@dataclass(frozen=True)
class ScoredVersion:
    name: str
    version: str
    model_id: str | None


def scored_version(model: str, delta: int, folder: Path) -> ScoredVersion | None:
    """The newest registered version made from the model folder `folder` (same DVC hash)."""
    import mlflow

    client = mlflow.MlflowClient()
    name = registered_name(model, delta)
    digest = dvc_md5(folder)
    matches = [v for v in client.search_model_versions(f"name = '{name}'")
               if v.tags.get("dvc_md5") == digest]
    if not matches:
        return None
    newest = client.get_model_version(name, str(max(int(v.version) for v in matches)))
    return ScoredVersion(name, str(newest.version),
                         newest.model_id or newest.tags.get("logged_model_id"))


def attach_scores(version: ScoredVersion, metrics: Mapping[str, float],
                  spread_scale: list[float], run_id: str) -> None:
    """Inside the evaluate run: `metrics` on the version's logged model (MLflow shows them on
    the version), the calibration and the scoring run as version tags."""
    import mlflow

    if version.model_id is not None:
        mlflow.log_metrics(dict(metrics), model_id=version.model_id)
    client = mlflow.MlflowClient()
    client.set_model_version_tag(version.name, version.version, "spread_scale",
                                 json.dumps([significant(s, TRACKED_DIGITS) for s in spread_scale]))
    client.set_model_version_tag(version.name, version.version, "evaluated_by_run", run_id)
    for key in ("test_rmse", "test_crps", "test_coverage_90"):
        if key in metrics:
            client.set_model_version_tag(version.name, version.version, key,
                                         f"{metrics[key]:.4f}")


def champion(scores: Mapping[str, Mapping[str, object]], models: list[str],
             baselines: list[str]) -> str | None:
    """The champion rule on one stride's scores (see the module docstring)."""
    best_baseline = min(float(scores[name]["rmse"]) for name in baselines)
    beating = [name for name in models if float(scores[name]["rmse"]) < best_baseline]
    return min(beating, key=lambda name: float(scores[name]["rmse"])) if beating else None


def set_champion(delta: int, winner: ScoredVersion | None, models: list[str]) -> None:
    """The alias on the winner's version and on no other model of stride `delta`."""
    import mlflow

    client = mlflow.MlflowClient()
    for model in models:
        name = registered_name(model, delta)
        if winner is not None and name == winner.name:
            client.set_registered_model_alias(name, CHAMPION, winner.version)
            continue
        try:
            client.delete_registered_model_alias(name, CHAMPION)
        except mlflow.exceptions.MlflowException:
            pass                                   # no such model or alias: nothing to take


def champion_uri(delta: int) -> str | None:
    """`models:/<name>@champion` of stride `delta`, or None when no model holds the alias."""
    import mlflow

    client = mlflow.MlflowClient()
    for model in client.search_registered_models(f"name LIKE 'pasture-%-delta{delta}'"):
        if CHAMPION in (model.aliases or {}):
            return f"models:/{model.name}@{CHAMPION}"
    return None


#: The test metrics every forecaster's comparison run carries, under the same keys.
COMPARED = ("rmse", "mae", "mape", "crps", "coverage_50", "coverage_90", "spread_skill",
            "spatial_skill", "astd")
#: The variants a network is also scored as (the suffix of their name in the scores), and what
#: a run name calls them.
VARIANTS = {"_no_ue": "no UE", "_uncalibrated": "uncalibrated"}
#: The comparison runs' MLflow run type: MLflow's runs table opens the parent of evaluation
#: runs expanded where it has no layout of its own to restore (a browser's first look, the
#: headline view of adapters/tracking.py), so the forecasters show under `evaluate` unasked.
EVALUATION_RUN = {"mlflow.runType": "evaluation"}


def comparison_run(name: str, delta: int, kind: str) -> tuple[str, str]:
    """The run name and `variant` tag of forecaster `name` at stride `delta`: the stride and
    forecaster first, so a truncated name still tells the runs apart (`δ1 simvp`,
    `δ1 simvp · no UE`, `δ4 climatology (baseline)`); variant "none" for no variant."""
    for suffix, words in VARIANTS.items():
        if kind == "variant" and name.endswith(suffix):
            return f"δ{delta} {name.removesuffix(suffix)} · {words}", suffix.lstrip("_")
    return f"δ{delta} {name}" + (" (baseline)" if kind == "baseline" else ""), "none"


def publish_evaluation(scores_by_delta: Mapping[int, Mapping[str, object]], models: list[str],
                       baselines: list[str], folder_of: Callable[[str, int], Path],
                       run_id: str) -> dict[int, str | None]:
    """Inside the evaluate run: one nested run per forecaster and stride (named and tagged by
    `comparison_run`) with the same metric keys (`COMPARED`, and `rmse_by_lead` by step), so
    MLflow's compare view sets them side by side; each trained model's scores on the version
    it came from; the champion alias per stride. Returns each stride's champion (None: no
    model beat every baseline)."""
    import mlflow

    champions: dict[int, str | None] = {}
    for delta, scores in scores_by_delta.items():
        for name, entry in scores.items():
            if not isinstance(entry, Mapping):
                continue
            kind = ("model" if name in models else "baseline" if name in baselines
                    else "variant")
            run_name, variant = comparison_run(name, delta, kind)
            with mlflow.start_run(run_name=run_name, nested=True,
                                  tags={"forecaster": name, "delta": str(delta), "kind": kind,
                                        "variant": variant, "stage": "evaluate",
                                        **EVALUATION_RUN}):
                mlflow.log_metrics({key: float(entry[key]) for key in COMPARED if key in entry})
                for lead, value in enumerate(entry["by_lead"]["rmse"], start=1):
                    mlflow.log_metric("rmse_by_lead", float(value), step=lead)
        versions = {}
        for model in models:
            version = scored_version(model, delta, folder_of(model, delta))
            if version is None:
                print(f"evaluate: {registered_name(model, delta)}: no registered version of "
                      "this model folder (trained elsewhere?); its scores stay in the run",
                      file=sys.stderr)
                continue
            entry = scores[model]
            attach_scores(version, {f"test_{key}": float(entry[key]) for key in COMPARED
                                    if key in entry}, list(entry["spread_scale"]), run_id)
            versions[model] = version
        winner = champion(scores, models, baselines)
        set_champion(delta, versions.get(winner) if winner else None, models)
        champions[delta] = winner
    return champions
