"""MLflow tracking for every stage: the repository's sqlite store, artifacts under `mlruns/`.

The tracking URI and artifact root come from the hermetic environment (hermetic.env), so a user
may point MLFLOW_TRACKING_URI at a shared server instead. mlflow is imported lazily: it costs
seconds and most stages never track.

Every stage run carries its lineage (`stage_run`): the git commit and whether the code the
stage ran differs from it (`code_changed`, judged on CODE_PATHS only: DVC itself rewrites
dvc.lock, params.yaml under `dvc exp run -S` and the tracked metrics, none of which is code),
the DVC stage and experiment (`DVC_STAGE`, `DVC_EXP_NAME`, set by DVC for the commands it
runs), each input as an MLflow dataset whose digest is its DVC hash, the stage's params section,
and a start and end that span the work.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

#: What "the code" is when a run records whether it ran the committed code.
CODE_PATHS = ("pasture", "adapters", "stages", "flows", "dvc.yaml", "pyproject.toml")
#: The experiment's kind, for the MLflow 3 UIs that read it (3.18's does not: RUNS_TABLE_QUERY).
EXPERIMENT_KIND = {"mlflow.experimentKind": "custom_model_development"}
#: The metrics a reader compares, as the runs table's columns: the stages' headlines (the keys
#: of metrics/headline/, logged on each stage's run), the forecasters' comparison runs
#: (evaluate's nested runs) and training. MLflow's runs table shows no metric column until one
#: is chosen; a saved view is how a choice is kept on the server, for every browser.
HEADLINE_METRICS = ("test_rmse_mm", "rmse", "crps", "coverage_90", "post_deployment_rmse_mm",
                    "map_rmse_mm", "nowcast_rmse_mm", "gain_mm", "best_validation_loss")
#: That choice as a saved view the way MLflow 3.18's UI keeps one (its "Views" menu): an
#: experiment tag `mlflow.sharedViewState.<id>` holding the view's name and page state as JSON.
HEADLINE_VIEW_ID = "headline"
HEADLINE_VIEW = {"tag": f"mlflow.sharedViewState.{HEADLINE_VIEW_ID}", "name": "Headline metrics",
                 "state": json.dumps({"selectedColumns": [f"metrics.`{key}`"
                                                          for key in HEADLINE_METRICS]})}
#: What opens an experiment on its runs table in MLflow 3.18's UI, which ignores the kind tag:
#: the URL's `workflowType` (else the browser's localStorage `mlflow.workflowType_v1`, set by
#: the sidebar's GenAI / Model training switch; else "genai", the traces onboarding page), and
#: `viewStateShareKey`, the saved view to open.
RUNS_TABLE_QUERY = f"workflowType=machine_learning&viewStateShareKey={HEADLINE_VIEW_ID}"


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


def metric_name(key: str) -> str:
    """`key` with the characters MLflow refuses in a name replaced by `-` (a forecaster and
    placement pair, `dl+intermittent`, is logged as `dl-intermittent`)."""
    return re.sub(r"[^\w\-. :/]", "-", key)


# --- DVC hashes -----------------------------------------------------------------------------
def _file_md5(path: Path) -> str:
    digest = hashlib.md5()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def dvc_md5(path: Path) -> str:
    """DVC 3's md5 of a file (its bytes) or of a folder (the md5 of its sorted file listing,
    with `.dir`), exactly as `dvc.lock` records it."""
    if not path.is_dir():
        return _file_md5(path)
    entries = sorted(({"md5": _file_md5(file), "relpath": file.relative_to(path).as_posix()}
                      for file in path.rglob("*") if file.is_file()),
                     key=lambda entry: entry["relpath"])
    return hashlib.md5(json.dumps(entries, sort_keys=True).encode()).hexdigest() + ".dir"


def _read_yaml(path: Path) -> Any:
    """A YAML file through libyaml where PyYAML has it: dvc.lock grows with the pipeline, and
    the pure-Python parser takes half a second over it for every input a run logs."""
    return yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def dataset_hash(lock_file: Path, path: Path) -> str:
    """The DVC hash of `path`: as dvc.lock records it where a stage produces it (what `dvc
    repro` has just reproduced: free), else computed from the files (user inputs); "missing"
    for a path that does not exist."""
    if lock_file.exists():
        stages = (_read_yaml(lock_file) or {}).get("stages", {})
        for stage in stages.values():
            for out in stage.get("outs", []):
                if out.get("path") == str(path) and "md5" in out:
                    return str(out["md5"])
    return dvc_md5(path) if path.exists() else "missing"


# --- lineage --------------------------------------------------------------------------------
def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=root, check=True, capture_output=True,
                          text=True).stdout


def source_state(root: Path = Path(".")) -> dict[str, str]:
    """The checked-out commit and whether the code (CODE_PATHS, untracked files included)
    differs from it; "unknown" outside a git checkout."""
    try:
        commit = _git(root, "rev-parse", "HEAD").strip()
        changes = _git(root, "status", "--porcelain", "--untracked-files=all", "--",
                       *[path for path in CODE_PATHS if (root / path).exists()])
    except (OSError, subprocess.CalledProcessError):
        return {"git_commit": "unknown", "code_changed": "unknown"}
    return {"git_commit": commit, "code_changed": "true" if changes.strip() else "false"}


def lineage_tags(stage: str, root: Path = Path(".")) -> dict[str, str]:
    """The tags every run carries: source and DVC context (stage, experiment, baseline)."""
    source = source_state(root)
    tags = {"stage": stage, **source, "mlflow.source.git.commit": source["git_commit"],
            "dvc.stage": os.environ.get("DVC_STAGE", stage)}
    for variable, tag in (("DVC_EXP_NAME", "dvc.experiment"),
                          ("DVC_EXP_BASELINE_REV", "dvc.baseline_rev")):
        if os.environ.get(variable):
            tags[tag] = os.environ[variable]
    return tags


def run_name(stage: str) -> str:
    """A run's name in the runs table: the DVC stage, and the experiment it belongs to."""
    experiment = os.environ.get("DVC_EXP_NAME")
    return f"{stage} ({experiment})" if experiment else stage


def log_datasets(paths: Iterable[Path], lock_file: Path) -> None:
    """Each input path as an MLflow dataset (context `input`) whose digest is its DVC hash."""
    import mlflow
    from mlflow.data.dataset_source_registry import get_registered_sources
    from mlflow.data.meta_dataset import MetaDataset

    local = next(source for source in get_registered_sources()
                 if source.__name__ == "LocalArtifactDatasetSource")
    for path in paths:
        path = Path(path)
        digest = dataset_hash(lock_file, path)
        source = local(str(path.resolve()))
        mlflow.log_input(MetaDataset(source, name=str(path), digest=digest), context="input",
                         tags={"dvc_md5": digest})


def runs_table_url(server: str, experiment_id: str) -> str:
    """The address of the experiment's runs table, with the headline columns, on `server`."""
    return f"{server.rstrip('/')}/#/experiments/{experiment_id}/runs?{RUNS_TABLE_QUERY}"


def _headline_view_is_current(value: str | None) -> bool:
    try:
        view = json.loads(value or "")
    except ValueError:
        return False
    return isinstance(view, dict) and all(view.get(key) == HEADLINE_VIEW[key]
                                          for key in ("name", "state"))


def _headline_view(now_ms: int) -> str:
    return json.dumps({"name": HEADLINE_VIEW["name"], "createdAt": now_ms,
                       "updatedAt": now_ms, "state": HEADLINE_VIEW["state"]})


def configure_tracking(experiment: str) -> str:
    """Point MLflow at the hermetic store and select (or create) `experiment`; returns its id.
    It is marked for model development and carries the headline view, so `runs_table_url`
    opens its runs table with HEADLINE_METRICS as columns (a change saved over that view in
    the UI is put back here: a view saved under another name stays)."""
    import mlflow

    # MLflow's INFO lines (creating tables, ...) would bury a stage's one-line error message,
    # and its download bars fill non-terminal logs
    logging.getLogger("mlflow").setLevel(logging.WARNING)
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    existing = mlflow.get_experiment_by_name(experiment)
    if existing is not None:
        experiment_id = existing.experiment_id
    else:
        artifact_root = Path(os.environ["PASTURE_MLFLOW_ARTIFACT_ROOT"]).resolve()
        artifact_root.mkdir(parents=True, exist_ok=True)
        experiment_id = mlflow.create_experiment(
            experiment, artifact_location=(artifact_root / experiment).as_uri())
    mlflow.set_experiment(experiment_id=experiment_id)
    current = {} if existing is None else existing.tags
    for key, value in EXPERIMENT_KIND.items():
        if current.get(key) != value:
            mlflow.set_experiment_tag(key, value)
    if not _headline_view_is_current(current.get(HEADLINE_VIEW["tag"])):
        mlflow.set_experiment_tag(HEADLINE_VIEW["tag"], _headline_view(int(time.time() * 1000)))
    return experiment_id


class StageRun:
    """The active run of a stage: metrics and artifacts go to it."""

    def __init__(self, run_id: str) -> None:
        self.run_id = run_id

    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        import mlflow

        mlflow.log_metrics({metric_name(key): float(value) for key, value in metrics.items()},
                           step=step)

    def log_artifacts(self, paths: Iterable[Path], folder: str | None = None) -> None:
        import mlflow

        for path in paths:
            if Path(path).exists():
                mlflow.log_artifact(str(path), artifact_path=folder)


@contextmanager
def stage_run(experiment: str, stage: str, params: Mapping[str, Any],
              inputs: Iterable[Path] = (), lock_file: Path = Path("dvc.lock"),
              tags: Mapping[str, str] | None = None,
              resume_run_id: str | None = None) -> Iterator[StageRun]:
    """An MLflow run around a stage's work, opened before it starts and closed when it ends (a
    failed stage leaves a FAILED run), with its lineage, params section and input datasets.
    `resume_run_id` continues an earlier run (a resumed training) instead of opening one."""
    configure_tracking(experiment)
    import mlflow

    with mlflow.start_run(run_id=resume_run_id,
                          run_name=None if resume_run_id else run_name(stage)) as active:
        mlflow.set_tags({**lineage_tags(stage), **(tags or {})})
        if resume_run_id is None:
            mlflow.log_params(flatten(params))
            log_datasets(inputs, lock_file)
        yield StageRun(active.info.run_id)



# --- what dvc.yaml declares -----------------------------------------------------------------
_REFERENCE = re.compile(r"\$\{([^}]+)\}")


def _lookup(values: Mapping[str, Any], dotted: str) -> Any:
    value: Any = values
    for part in dotted.split("."):
        value = value[part]
    return value


def _interpolate(text: str, params: Mapping[str, Any], item: Mapping[str, Any]) -> str:
    def replace(match: re.Match[str]) -> str:
        key = match.group(1)
        return str(item[key[5:]] if key.startswith("item.") else _lookup(params, key))

    return _REFERENCE.sub(replace, text)


def declared_lineage(stage: str, params: Mapping[str, Any], pipeline: Path = Path("dvc.yaml"),
                     item: Mapping[str, Any] | None = None,
                     ) -> tuple[list[Path], dict[str, Any]]:
    """The data inputs (deps outside CODE_PATHS) and the params sections of `stage` as
    `dvc.yaml` declares them, interpolated: what a run of it logs as datasets and params.
    `stage` is the name in dvc.yaml (`train` for its matrix items, with their `item`)."""
    declared = _read_yaml(pipeline)["stages"][stage]
    item = item or {}
    inputs = []
    for dep in declared.get("deps", []):
        path = Path(_interpolate(dep, params, item))
        if path.parts[0] not in CODE_PATHS:
            inputs.append(path)
    sections = {}
    for entry in declared.get("params", []):
        if isinstance(entry, Mapping):   # `- params.yaml:` with no keys: the whole file
            sections.update(params)
            continue
        key = _interpolate(entry, params, item)
        sections[key] = _lookup(params, key)
    return inputs, sections


if __name__ == "__main__":
    # `python -m adapters.tracking PORT` (make ui-mlflow): the runs table's address on a local
    # `mlflow ui` at PORT, for the experiment params.yaml names
    from adapters.environment import REPO_ROOT

    name = _read_yaml(REPO_ROOT / "params.yaml")["tracking"]["experiment"]
    print(runs_table_url(f"http://127.0.0.1:{sys.argv[1]}", configure_tracking(name)))
