"""Trained-model folders and checkpoints: round trips, what a missing model says, and a
stored model's forecasts run as jobs on worker processes."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pandas as pd
import pytest
import torch

from pasture.errors import InputError
from pasture.forecasting.archive import Archive, origin_forecasts
from pasture.forecasting.network import NetworkForecaster
from pasture.grid import FieldGrid
from pasture.prediction.models import SequenceShape, build_model
from pasture.days import calendar_days
from pasture.prediction.sequences import FeatureEncoder
from adapters.catalog import HEIGHTMAPS
from adapters.fanout import stream_items
from adapters.forecast_jobs import ForecastJob, StoredForecaster, run_forecast_job
from adapters.model_store import CheckpointFile, load_trained, save_trained, single_torch_thread
from adapters.tables import grid_metadata, write_parquet
from adapters.tracking import dataset_hash


SHAPE = SequenceShape(2, 1, 3, 3)
HYPER = {"channels": [4, 8], "encoder_layers": 1, "decoder_layers": 1, "dropout": 0.4,
         "climatology_anchor": False, "level_branch": 8}


def small_convlstm(seed: int, delta: int) -> tuple[torch.nn.Module, FeatureEncoder]:
    """A 3-frame ConvLSTM with a random head (a zero head would forecast the anchor alone)."""
    torch.manual_seed(seed)
    model = build_model("convlstm_unet", SHAPE, HYPER)
    with torch.no_grad():
        model.head.weight.normal_()
    encoder = FeatureEncoder(3, delta, 80.0, 40.0, tuple(float(d) for d in range(365)),
                             "climatology")
    return model, encoder


def test_a_saved_model_loads_back_with_the_same_forecasts(tmp_path):
    model, encoder = small_convlstm(1, delta=2)
    save_trained(tmp_path / "m", "convlstm_unet", SHAPE, HYPER, encoder, model.state_dict(),
                 {"epochs": 1})
    trained = load_trained(tmp_path / "m")
    assert trained.encoder == encoder and trained.description["training"] == {"epochs": 1}
    inputs, future = torch.randn(1, 3, 2, 9, 7), torch.randn(1, 3, 1)
    model.eval()
    trained.module.eval()
    torch.testing.assert_close(trained.module(inputs, future), model(inputs, future))


def test_a_missing_model_names_its_folder(tmp_path):
    with pytest.raises(InputError, match=r"simvp-delta4: no trained model here \(model.json"):
        load_trained(tmp_path / "simvp-delta4")


def test_checkpoints_are_replaced_atomically_and_hold_only_tensors(tmp_path):
    store = CheckpointFile(tmp_path / "ck" / "last.pt")
    assert store.load() is None
    store.save({"model": {"w": torch.ones(2)}, "state": {"epoch": 3}, "extra": {"run": "x"}})
    store.save({"model": {"w": torch.zeros(2)}, "state": {"epoch": 4}, "extra": {"run": "x"}})
    assert [p.name for p in store.path.parent.iterdir()] == ["last.pt"]
    loaded = torch.load(store.path, weights_only=True)
    assert loaded["state"]["epoch"] == 4 and torch.equal(loaded["model"]["w"], torch.zeros(2))
    store.remove()
    assert store.load() is None


def test_dataset_hash_reads_the_heightmaps_entry_of_dvc_lock(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    lock = tmp_path / "dvc.lock"
    assert dataset_hash(lock, HEIGHTMAPS) == "missing"
    (tmp_path / HEIGHTMAPS).mkdir(parents=True)
    (tmp_path / HEIGHTMAPS / "index.parquet").write_bytes(b"x")
    computed = dataset_hash(lock, HEIGHTMAPS)          # no lock: hashed as DVC would
    assert computed.endswith(".dir") and len(computed) == 36
    lock.write_text("schema: '2.0'\nstages:\n  synthesize:\n    outs:\n"
                    "    - path: data/processed/heightmaps\n      md5: abc.dir\n")
    assert dataset_hash(lock, HEIGHTMAPS) == "abc.dir"


def test_forecast_jobs_give_the_same_forecasts_on_worker_processes(tmp_path):
    model, encoder = small_convlstm(3, delta=1)
    save_trained(tmp_path / "m", "convlstm_unet", SHAPE, HYPER, encoder, model.state_dict(), {})
    maps = tmp_path / "maps"
    maps.mkdir()
    days = pd.date_range("2020-05-01", periods=9, freq="D")
    heights = np.random.default_rng(4).uniform(40, 120, (9, 9, 7)).astype(np.float32)
    write_parquet(pd.DataFrame({"frame": np.arange(9), "date": days, "split": "test",
                                "site": "s"}),
                  maps / "index.parquet", metadata={"grid": grid_metadata(FieldGrid(9, 7, 9, 7))})
    np.save(maps / "heights.npy", heights)
    np.save(maps / "truth.npy", heights)
    jobs = [ForecastJob(StoredForecaster("network", tmp_path / "m", chunk=2), maps, start, 3, 1,
                        samples, 5)
            for start in (0, 2, 3) for samples in (0, 4)]
    here = list(stream_items(run_forecast_job, jobs, None, ahead=1))
    with ProcessPoolExecutor(2, initializer=single_torch_thread) as pool:
        pooled = list(stream_items(run_forecast_job, jobs, pool, ahead=3))
    direct = origin_forecasts(NetworkForecaster(model, encoder, chunk=2),
                              Archive(heights, calendar_days(days), 1.0), np.array([2]), 3, 1, 4, 5)
    assert [f.start for f in pooled] == [0, 0, 2, 2, 3, 3]
    np.testing.assert_allclose(pooled[3].mean_mm, next(direct).mean_mm, rtol=1e-5)
    for mine, theirs in zip(here, pooled, strict=True):
        np.testing.assert_allclose(theirs.mean_mm, mine.mean_mm, rtol=1e-5)
        np.testing.assert_array_equal(theirs.truth_mm, heights[mine.start + 3:mine.start + 6])
        if mine.std_mm is None:
            assert theirs.std_mm is None
        else:
            np.testing.assert_allclose(theirs.std_mm, mine.std_mm, rtol=1e-4, atol=1e-6)
            assert mine.std_mm.min() > 0
