"""Trained-model folders and checkpoints: round trips, and what a missing model says."""

from __future__ import annotations

import pytest
import torch

from pasture.errors import InputError
from pasture.prediction.registry import SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder
from adapters.catalog import HEIGHTMAPS
from adapters.model_store import CheckpointFile, load_trained, save_trained
from adapters.tracking import dataset_hash


def test_a_saved_model_loads_back_with_the_same_forecasts(tmp_path):
    shape = SequenceShape(2, 1, 3, 3)
    hyper = {"channels": [4, 8], "encoder_layers": 1, "decoder_layers": 1, "dropout": 0.4,
             "climatology_anchor": False, "level_branch": 8}
    torch.manual_seed(1)
    model = build_model("convlstm_unet", shape, hyper)
    with torch.no_grad():
        model.head.weight.normal_()
    encoder = FeatureEncoder(3, 2, 80.0, 40.0, tuple(float(d) for d in range(365)), "climatology")
    save_trained(tmp_path / "m", "convlstm_unet", shape, hyper, encoder, model.state_dict(),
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
