"""Lineage of MLflow runs: DVC hashes, code-only dirtiness, what dvc.yaml declares, and a
stage run on a real MLflow store."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import yaml

from adapters.params import load_params
from adapters.tracking import (
    declared_lineage,
    dvc_md5,
    lineage_tags,
    source_state,
    stage_run,
)
from tests.conftest import REPO_ROOT, free_port, served


def test_dvc_hashes_equal_what_dvc_recorded_for_the_raw_inputs():
    lock = yaml.safe_load((REPO_ROOT / "dvc.lock").read_text())["stages"]
    recorded = {dep["path"]: dep["md5"] for stage in ("weather", "growth")
                for dep in lock[stage]["deps"] if dep["path"].startswith("data/raw")}
    assert set(recorded) == {"data/raw/weather", "data/raw/apsim", "data/raw/management"}
    for path, md5 in recorded.items():
        assert dvc_md5(REPO_ROOT / path) == md5 and md5.endswith(".dir")
    met = next((REPO_ROOT / "data/raw/weather").glob("*.met"))
    assert len(dvc_md5(met)) == 32


def git(root: Path, *args: str) -> None:
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.invalid", *args],
                   cwd=root, check=True, capture_output=True)


def test_only_a_change_to_the_code_marks_a_run_as_off_its_commit(tmp_path):
    for name in ("pasture/model.py", "dvc.lock", "params.yaml", "metrics/evaluate.json"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("v1\n")
    git(tmp_path, "init", "-q")
    git(tmp_path, "add", "-A")
    git(tmp_path, "commit", "-qm", "one")
    assert source_state(tmp_path)["code_changed"] == "false"
    for name in ("dvc.lock", "params.yaml", "metrics/evaluate.json"):   # what DVC rewrites
        (tmp_path / name).write_text("v2\n")
    state = source_state(tmp_path)
    assert state["code_changed"] == "false" and len(state["git_commit"]) == 40
    (tmp_path / "stages").mkdir()
    (tmp_path / "stages" / "new.py").write_text("")                    # untracked code
    assert source_state(tmp_path)["code_changed"] == "true"
    (tmp_path / "stages" / "new.py").unlink()
    (tmp_path / "pasture/model.py").write_text("v2\n")
    assert source_state(tmp_path)["code_changed"] == "true"
    assert source_state(tmp_path / "nowhere")["git_commit"] == "unknown"


def test_a_run_under_dvc_exp_names_the_stage_and_the_experiment(monkeypatch):
    monkeypatch.setenv("DVC_STAGE", "train@1-simvp")
    monkeypatch.setenv("DVC_EXP_NAME", "wider-crop")
    tags = lineage_tags("train@1-simvp", REPO_ROOT)
    assert tags["dvc.stage"] == "train@1-simvp" and tags["dvc.experiment"] == "wider-crop"
    assert tags["mlflow.source.git.commit"] == tags["git_commit"]


def test_the_lineage_of_a_stage_is_what_dvc_yaml_declares():
    params = load_params(REPO_ROOT / "params.yaml").model_dump(mode="json")
    inputs, sections = declared_lineage("perceive", params, REPO_ROOT / "dvc.yaml")
    assert inputs == [Path(params["perceive"]["input_dir"]), Path("data/processed/heightmaps"),
                      Path("data/models")]
    assert set(sections) == {"perceive", "sequences", "train.models", "tracking"}
    inputs, sections = declared_lineage("train", params, REPO_ROOT / "dvc.yaml",
                                        item={"model": "simvp", "delta": 4})
    assert inputs == [Path("data/processed/heightmaps"), Path("data/interim/yield.parquet")]
    assert sections["train.simvp"] == params["train"]["simvp"] and "train.loop" in sections
    assert sections["height"] == params["height"]      # the crop prior's height relation


def test_a_stage_run_spans_its_work_and_logs_its_inputs(tmp_path, monkeypatch):
    import mlflow

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setenv("PASTURE_MLFLOW_ARTIFACT_ROOT", str(tmp_path / "mlruns"))
    data = tmp_path / "inputs"
    data.mkdir()
    (data / "a.csv").write_text("x\n1\n")
    with stage_run("lineage", "plan", {"plan": {"trials": 3}}, [data],
                   tmp_path / "no.lock") as run:
        time.sleep(1.2)                                  # the work
        run.log_metrics({"dl+intermittent": 1.5})
    with pytest.raises(ValueError), stage_run("lineage", "plan", {}, [], tmp_path / "no.lock"):
        raise ValueError("bad input")
    client = mlflow.MlflowClient()
    experiment = client.get_experiment_by_name("lineage")
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    done, failed = sorted(client.search_runs([experiment.experiment_id]),
                          key=lambda r: r.info.start_time)
    assert done.info.end_time - done.info.start_time >= 1200
    assert failed.info.status == "FAILED" and done.info.status == "FINISHED"
    assert done.data.params["plan.trials"] == "3"
    assert done.data.metrics["dl-intermittent"] == 1.5
    (logged,) = done.inputs.dataset_inputs
    assert logged.dataset.name == str(data) and logged.dataset.digest == dvc_md5(data)


def test_comparison_runs_say_stride_forecaster_and_variant_first():
    from adapters.model_registry import comparison_run

    assert comparison_run("simvp", 1, "model") == ("δ1 simvp", "none")
    assert comparison_run("simvp_no_ue", 1, "variant") == ("δ1 simvp · no UE", "no_ue")
    assert comparison_run("convlstm_unet_uncalibrated", 4, "variant") == (
        "δ4 convlstm_unet · uncalibrated", "uncalibrated")
    assert comparison_run("climatology", 4, "baseline") == ("δ4 climatology (baseline)", "none")


def test_the_experiment_keeps_its_headline_view(tmp_path, monkeypatch):
    import mlflow

    from adapters.tracking import HEADLINE_VIEW, configure_tracking, runs_table_url

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setenv("PASTURE_MLFLOW_ARTIFACT_ROOT", str(tmp_path / "mlruns"))
    experiment_id = configure_tracking("views")
    client = mlflow.MlflowClient()
    written = client.get_experiment(experiment_id).tags[HEADLINE_VIEW["tag"]]
    assert json.loads(json.loads(written)["state"])["selectedColumns"][:2] == [
        "metrics.`test_rmse_mm`", "metrics.`rmse`"]
    configure_tracking("views")                                    # current: left as it is
    assert client.get_experiment(experiment_id).tags[HEADLINE_VIEW["tag"]] == written
    client.set_experiment_tag(experiment_id, HEADLINE_VIEW["tag"], '{"name": "mine"}')
    configure_tracking("views")                                    # saved over: put back
    assert json.loads(client.get_experiment(experiment_id).tags[HEADLINE_VIEW["tag"]])[
        "name"] == HEADLINE_VIEW["name"]
    assert runs_table_url("http://127.0.0.1:5000/", experiment_id) == (
        f"http://127.0.0.1:5000/#/experiments/{experiment_id}/runs"
        "?workflowType=machine_learning&viewStateShareKey=headline")


@contextmanager
def mlflow_ui(store: str, artifacts: Path) -> Iterator[str]:
    """A real `mlflow ui` (one worker, no job runner, as `make ui-mlflow` starts it) on a free
    port over `store`; its address."""
    port = free_port()
    address = f"http://127.0.0.1:{port}"
    with served([sys.executable, "-m", "mlflow", "ui", "--host", "127.0.0.1", "--port",
                 str(port), "--workers", "1", "--backend-store-uri", store,
                 "--default-artifact-root", str(artifacts)], f"{address}/health", "mlflow ui",
                60, env=os.environ | {"MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}):
        yield address


@pytest.mark.slow
def test_mlflow_ui_opens_the_runs_table_with_the_headline_metrics(tmp_path, monkeypatch):
    """What a user sees at the address `make ui-mlflow` prints, drawn by a real browser: the
    runs table (not the GenAI traces onboarding) with the headline metrics as columns and the
    forecasters' comparison runs, by their names, under the evaluate run."""
    from browser import headless_page

    from adapters.model_registry import publish_evaluation
    from adapters.tracking import runs_table_url

    store = f"sqlite:///{tmp_path}/mlflow.db"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    monkeypatch.setenv("PASTURE_MLFLOW_ARTIFACT_ROOT", str(tmp_path / "mlruns"))
    scores = {"simvp": {"rmse": 12.5, "crps": 6.25, "coverage_90": 0.875,
                        "by_lead": {"rmse": [11.0, 14.0]}},
              "simvp_no_ue": {"rmse": 13.5, "by_lead": {"rmse": [12.0, 15.0]}},
              "climatology": {"rmse": 30.5, "by_lead": {"rmse": [30.5, 30.5]}}}
    with stage_run("ui", "evaluate", {}, [], tmp_path / "no.lock") as run:
        run.log_metrics({f"delta_1.{name}.rmse": entry["rmse"] for name, entry in scores.items()}
                        | {"test_rmse_mm": 12.875})
        publish_evaluation({1: scores}, ["simvp"], ["climatology"],
                           lambda model, delta: tmp_path, run.run_id)      # unregistered
    import mlflow

    experiment_id = mlflow.get_experiment_by_name("ui").experiment_id
    with mlflow_ui(store, tmp_path / "mlruns") as address, headless_page() as page:
        page.goto(runs_table_url(address, experiment_id))
        page.get_by_text("δ1 simvp · no UE").wait_for(timeout=30_000)
        for name in ("evaluate", "δ1 simvp", "δ1 climatology (baseline)"):
            assert page.get_by_text(name, exact=True).is_visible()
        for metric in ("test_rmse_mm", "rmse", "crps", "coverage_90"):  # the grid's own header
            header = page.locator(f'[role=columnheader][col-id="metrics.`{metric}`"]')
            assert header.is_visible() and header.inner_text().strip() == metric
        assert page.get_by_text("12.5", exact=True).is_visible()        # simvp's rmse
        assert page.get_by_text("12.875", exact=True).is_visible()      # the stage's headline
        body = page.inner_text("body")                 # neither GenAI's onboarding nor its menu
        assert "/runs?" in page.url and "Send your first trace" not in body
        assert "Observability" not in body and "Training runs" not in body
