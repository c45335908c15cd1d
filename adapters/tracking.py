"""MLflow tracking for every stage: the repository's sqlite store, artifacts under `mlruns/`.

The tracking URI and artifact root come from the hermetic environment (hermetic.env), so a user
may point MLFLOW_TRACKING_URI at a shared server instead. mlflow is imported lazily: it costs
seconds and most stages never track.
"""

from __future__ import annotations

import os
import re
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml


def flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested params to MLflow's flat `a.b.c` keys; lists of mappings get their index."""
    flat: dict[str, str] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, f"{name}."))
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], Mapping):
            for index, item in enumerate(value):
                flat.update(flatten(item, f"{name}.{index}."))
        else:
            flat[name] = str(value)[:6000]
    return flat


def dataset_hash(lock_file: Path, path: Path) -> str:
    """DVC's hash of the output `path` as recorded in dvc.lock ("untracked" without one)."""
    if not lock_file.exists():
        return "untracked"
    stages = (yaml.safe_load(lock_file.read_text()) or {}).get("stages", {})
    for stage in stages.values():
        for out in stage.get("outs", []):
            if out.get("path") == str(path):
                return str(out.get("md5", "untracked"))
    return "untracked"


def git_commit(root: Path = Path(".")) -> str:
    """The checked-out commit, with `-dirty` when tracked files have changed."""
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, check=True,
                                capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty.strip() else "")


def configure_tracking(experiment: str) -> str:
    """Point MLflow at the hermetic store and select (or create) `experiment`; returns its id."""
    import mlflow

    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    existing = mlflow.get_experiment_by_name(experiment)
    if existing is not None:
        mlflow.set_experiment(experiment_id=existing.experiment_id)
        return existing.experiment_id
    artifact_root = Path(os.environ["PASTURE_MLFLOW_ARTIFACT_ROOT"]).resolve()
    artifact_root.mkdir(parents=True, exist_ok=True)
    experiment_id = mlflow.create_experiment(
        experiment, artifact_location=(artifact_root / experiment).as_uri()
    )
    mlflow.set_experiment(experiment_id=experiment_id)
    return experiment_id


def metric_name(key: str) -> str:
    """`key` with the characters MLflow refuses in a name replaced by `-` (a forecaster and
    placement pair, `dl+intermittent`, is logged as `dl-intermittent`)."""
    return re.sub(r"[^\w\-. :/]", "-", key)


def log_run(
    experiment: str,
    run_name: str,
    params: Mapping[str, Any],
    metrics: Mapping[str, float],
    artifacts: Iterable[Path] = (),
    tags: Mapping[str, str] | None = None,
) -> str:
    """One finished run with params, summary metrics and artifact files; returns the run id."""
    configure_tracking(experiment)
    import mlflow

    with mlflow.start_run(run_name=run_name) as active:
        mlflow.set_tags({"stage": run_name, "git_commit": git_commit(), **(tags or {})})
        mlflow.log_params(flatten(params))
        mlflow.log_metrics({metric_name(key): float(value) for key, value in metrics.items()})
        for path in artifacts:
            if Path(path).exists():
                mlflow.log_artifact(str(path))
        return active.info.run_id


def flat_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """Every number of nested metrics as `a.b.c`, the way MLflow takes them."""
    flat: dict[str, float] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat |= flat_metrics(value, f"{name}.")
        elif isinstance(value, int | float) and not isinstance(value, bool):
            flat[name] = float(value)
    return flat


def log_trained_model(model: object, folder: Path, registered_name: str) -> None:
    """Inside an active run: the trained model's folder as `best_checkpoint`, and the module
    itself as an MLflow model registered under `registered_name`."""
    import mlflow
    import torch

    for name in ("weights.pt", "model.json"):
        mlflow.log_artifact(str(folder / name), artifact_path="best_checkpoint")
    model.eval()
    mlflow.pytorch.log_model(
        model, name="model", serialization_format="pickle",
        pip_requirements=[f"torch=={torch.__version__.split('+')[0]}"],
        registered_model_name=registered_name,
    )
