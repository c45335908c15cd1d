"""The runner of params `runner`: the plan stage's trials give identical results in this
process, on the local process pool, on a 2-worker Dask LocalCluster and as Prefect tasks on
Prefect's DaskTaskRunner, and so do evaluate's tiled forecasts; the section's bad values are
named."""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from adapters import catalog
from adapters.fanout import map_items, stream_items
from adapters.forecast_jobs import ForecastJob, StoredForecaster, run_forecast_job
from adapters.model_store import save_trained, single_torch_thread
from adapters.params import ParamsError, RunnerParams, parse_params
from adapters.runner import open_executor
from adapters.tables import grid_metadata, write_parquet
from adapters.trials import TrialJob, picks, run_job
from pasture.forecasting.assimilation import Kriging
from pasture.grid import FieldGrid
from pasture.planning.trials import TrialDraw, TrialResult
from pasture.prediction.tiling import Tiling
from pasture.prediction.models import SequenceShape, build_model
from tests.conftest import REPO_ROOT, project_environment
from tests.test_pipelines import ALPHA, SIDE, settings, small_world

HYPERPARAMETERS = {"patch": 2, "hidden": 8, "blocks": 1, "kernel": 3, "dropout": 0.1,
                   "climatology_anchor": True, "level_branch": 0}
LOCAL = RunnerParams(kind="local", address=None, workers=2, threads_per_worker=1)
DASK = RunnerParams(kind="dask", address=None, workers=2, threads_per_worker=1)


def write_world(root: Path) -> tuple[Path, Path]:
    """A trained-model folder and a heightmaps folder of the small planning world."""
    forecasters, archive = small_world()
    encoder = forecasters["dl"].encoder
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, ALPHA, ALPHA)
    torch.manual_seed(0)
    module = build_model("simvp", shape, HYPERPARAMETERS)
    model = root / "models" / "simvp-delta1"
    save_trained(model, "simvp", shape, HYPERPARAMETERS, encoder, module.state_dict(), {})
    maps = root / "heightmaps"
    maps.mkdir(parents=True)
    frames = len(archive.heights_mm)
    dates = pd.date_range("2020-06-01", periods=frames, freq="D")
    index = pd.DataFrame({"frame": np.arange(frames), "date": dates, "site": "small",
                          "split": "test", "doy": dates.day_of_year})
    write_parquet(index, maps / "index.parquet",
                  metadata={"grid": grid_metadata(FieldGrid(SIDE, SIDE, 2.0, 2.0))})
    heights = archive.heights_mm.astype(np.float32)
    np.save(maps / "heights.npy", heights)
    np.save(maps / "truth.npy", heights)
    return model, maps


@pytest.fixture(scope="module")
def stored_world(tmp_path_factory) -> tuple[Path, Path]:
    return write_world(tmp_path_factory.mktemp("world"))


@pytest.fixture(scope="module")
def trial_jobs(stored_world) -> list[TrialJob]:
    """Four small trials of the plan stage's kind (budgets of different sizes, one keeping its
    maps), on a model and heightmaps stored as the stage's are."""
    model, maps = stored_world
    trial = settings(small_world()[0]).trial
    draws = [TrialDraw(index=k, start=1 + k % 2, days=1 + k % 2, per_day=2 + k, seed=10 + k)
             for k in range(4)]
    network = StoredForecaster("network", model, spread_scale=(1.0,) * ALPHA,
                               kriging=Kriging(1.0, 3.0))
    return [TrialJob(draw, trial, network, maps, keep_maps=draw.index == 0) for draw in draws]


def assert_identical(results: list[TrialResult], expected: list[TrialResult]) -> None:
    assert len(results) == len(expected)
    for got, want in zip(results, expected, strict=True):
        pd.testing.assert_frame_equal(pd.DataFrame(got.rows), pd.DataFrame(want.rows),
                                      check_exact=True)
        assert got.error_maps.keys() == want.error_maps.keys()
        for key in want.error_maps:
            assert np.array_equal(got.error_maps[key], want.error_maps[key]), key
        assert (got.plans is None) == (want.plans is None)
        for key in (want.plans or {}):
            assert pickle.dumps(got.plans[key]) == pickle.dumps(want.plans[key]), key
        for name in ("mean_mm", "std_mm"):
            if getattr(want, name) is None:
                assert getattr(got, name) is None, name
            else:
                assert np.array_equal(getattr(got, name), getattr(want, name), equal_nan=True)


@pytest.fixture(scope="module")
def in_process(trial_jobs) -> list[TrialResult]:
    return map_items(run_job, trial_jobs, cost=picks)


def test_the_trials_are_identical_on_a_local_pool_and_a_two_worker_dask_cluster(
        trial_jobs, in_process):
    assert any(result.plans for result in in_process)        # the kept maps are compared too
    with open_executor(LOCAL, 2) as pool:
        assert_identical(map_items(run_job, trial_jobs, executor=pool, cost=picks), in_process)
    with open_executor(DASK, 1) as executor:
        assert executor is not None
        assert_identical(map_items(run_job, trial_jobs, executor=executor, cost=picks),
                         in_process)
        workers = executor._client.scheduler_info()["workers"]
        assert len(workers) == 2


def test_tiled_forecasts_are_identical_on_a_two_worker_dask_cluster(stored_world):
    """evaluate's jobs: MC dropout forecasts of overlapping tiles, streamed as the stage does,
    on workers that run the stage pool's initializer (one torch thread)."""
    model, maps = stored_world
    tiled = StoredForecaster("network", model, chunk=2, tiling=Tiling(tile=4, stride=2, pad=2))
    jobs = [ForecastJob(tiled, maps, start, ALPHA, 1, 4, seed=3) for start in range(3)]
    expected = list(stream_items(run_forecast_job, jobs, None, ahead=1))
    with open_executor(DASK, 1, single_torch_thread) as executor:
        got = list(stream_items(run_forecast_job, jobs, executor, ahead=2))
    for forecast, want in zip(got, expected, strict=True):
        assert forecast.start == want.start
        for name in ("truth_mm", "mean_mm", "std_mm"):
            assert np.array_equal(getattr(forecast, name), getattr(want, name)), name
    assert not np.array_equal(expected[0].mean_mm, expected[1].mean_mm)   # not all the same


def test_one_local_worker_means_this_process():
    with open_executor(LOCAL, 1) as executor:
        assert executor is None


@pytest.mark.slow
def test_the_trials_are_identical_as_prefect_tasks_on_the_dask_task_runner(
        tmp_path, prefect_api, trial_jobs, in_process):
    (tmp_path / "jobs.pkl").write_bytes(pickle.dumps(trial_jobs))
    env = project_environment(REPO_ROOT, tmp_path / "home")
    (tmp_path / "home").mkdir()
    env |= {"PREFECT_HOME": str(tmp_path / "prefect"), "PREFECT_API_URL": prefect_api}
    code = ("import pickle, sys; from pathlib import Path;"
            "from adapters.params import RunnerParams; from adapters.trials import run_job;"
            "from flows.fanout import map_on_task_runner, task_runner_for;"
            "jobs = pickle.loads(Path(sys.argv[1]).read_bytes());"
            "runner = task_runner_for(RunnerParams(kind='dask', address=None, workers=2,"
            " threads_per_worker=1), 1);"
            "print('RUNNER', type(runner).__name__);"
            "results = map_on_task_runner(run_job, jobs, runner, name='trials-on-dask');"
            "Path(sys.argv[2]).write_bytes(pickle.dumps(results))")
    result = subprocess.run([sys.executable, "-c", code, str(tmp_path / "jobs.pkl"),
                             str(tmp_path / "results.pkl")], cwd=REPO_ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "RUNNER DaskTaskRunner" in result.stdout
    assert "run_job" in result.stdout + result.stderr          # the tasks' run names
    assert_identical(pickle.loads((tmp_path / "results.pkl").read_bytes()), in_process)


@pytest.fixture()
def defaults() -> dict:
    return yaml.safe_load((REPO_ROOT / catalog.PARAMS_FILE).read_text())


def with_runner(defaults: dict, **values: object) -> dict:
    data = copy.deepcopy(defaults)
    data["runner"].update(values)
    return data


@pytest.mark.parametrize(("values", "expected"), [
    ({"nodes": 3}, "runner.nodes: unknown key"),
    ({"kind": "ray"}, "runner.kind: Input should be 'local' or 'dask'"),
    ({"kind": "dask", "address": "localhost:8786"}, "runner.address: String should match"),
    ({"kind": "dask", "address": "http://host:8787/status"},
     "runner.address: String should match"),
    ({"address": "tcp://10.0.0.5:8786"},
     "address 'tcp://10.0.0.5:8786' is read only with kind: dask"),
    ({"kind": "dask", "workers": 0}, "runner.workers: Input should be greater than or equal to 1"),
    ({"threads_per_worker": 0}, "runner.threads_per_worker: Input should be greater than"),
])
def test_bad_runner_values_are_named(defaults, values, expected):
    with pytest.raises(ParamsError) as caught:
        parse_params(with_runner(defaults, **values), "params.yaml")
    assert expected in str(caught.value)


def test_the_default_runner_is_local_and_a_scheduler_address_is_accepted(defaults):
    assert parse_params(defaults).runner.kind == "local"
    runner = parse_params(with_runner(defaults, kind="dask", address="tcp://10.0.0.5:8786")).runner
    assert (runner.kind, runner.address) == ("dask", "tcp://10.0.0.5:8786")
