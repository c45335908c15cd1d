"""Staged outputs appear all together on success and not at all on failure."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from adapters.tables import (
    NpyWriter,
    create_npy,
    parquet_metadata,
    parquet_units,
    with_reasons,
    staged_outputs,
    write_parquet,
)


def test_outputs_appear_only_on_success(tmp_path):
    old = tmp_path / "a.txt"
    old.write_text("old")
    with pytest.raises(RuntimeError):
        with staged_outputs() as out:
            out.path(old).write_text("new")
            out.path(tmp_path / "b.txt").write_text("new")
            raise RuntimeError("stage failed half way")
    assert old.read_text() == "old"
    assert not (tmp_path / "b.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    with staged_outputs() as out:
        out.path(old).write_text("new")
        out.path(tmp_path / "sub" / "b.txt").write_text("new")
    assert old.read_text() == "new" and (tmp_path / "sub" / "b.txt").read_text() == "new"


def test_directory_output_is_replaced_whole(tmp_path):
    folder = tmp_path / "maps"
    folder.mkdir()
    (folder / "stale.npy").write_text("x")
    with staged_outputs() as out:
        new = out.path(folder)
        new.mkdir()
        (new / "fresh.npy").write_text("y")
    assert [p.name for p in folder.iterdir()] == ["fresh.npy"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["maps"]


def test_declared_but_unwritten_output_fails(tmp_path):
    with pytest.raises(FileNotFoundError, match="declared but not written"):
        with staged_outputs() as out:
            out.path(tmp_path / "never.txt")


def test_parquet_units_and_metadata_round_trip(tmp_path):
    frame = pd.DataFrame({"date": pd.date_range("2000-01-01", periods=3), "radn": [1.0, 2, 3]})
    path = tmp_path / "t.parquet"
    write_parquet(frame, path, {"radn": "MJ/m2/day"}, {"sites": {"a": {"latitude": 1.5}}})
    assert parquet_units(path) == {"radn": "MJ/m2/day"}
    assert parquet_metadata(path) == {"sites": {"a": {"latitude": 1.5}}}
    pd.testing.assert_frame_equal(pd.read_parquet(path), frame, check_dtype=False)
    with pytest.raises(KeyError, match="not in the table"):
        write_parquet(frame, path, {"rain": "mm"})


def test_a_results_table_written_at_stated_digits_hides_the_last_bits(tmp_path):
    """Two summation orders' results (1e-15 apart) write the same file; text and integer
    columns and missing values pass as they are."""
    frame = pd.DataFrame({"error_mm": [5.123456789, np.nan, 2.5e-20], "w1": [None, 5.0, 1.0],
                          "policy": ["a", "b", "c"], "picks": [1, 2, 3]})
    nudged = frame.assign(error_mm=frame["error_mm"] * (1 + 1e-15))
    write_parquet(frame, tmp_path / "a.parquet", digits=6)
    write_parquet(nudged, tmp_path / "b.parquet", digits=6)
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()
    back = pd.read_parquet(tmp_path / "a.parquet")
    assert back["error_mm"].iloc[0] == 5.12346 and back["error_mm"].iloc[2] == 2.5e-20
    assert np.isnan(back["error_mm"].iloc[1]) and np.isnan(back["w1"].iloc[0])
    assert back["policy"].tolist() == ["a", "b", "c"] and back["picks"].tolist() == [1, 2, 3]
    write_parquet(nudged, tmp_path / "c.parquet")                     # as computed: differs
    assert (tmp_path / "c.parquet").read_bytes() != (tmp_path / "a.parquet").read_bytes()


def test_npy_memory_map_round_trip(tmp_path):
    array = create_npy(tmp_path / "a.npy", (3, 4, 5))
    array[:] = np.arange(60, dtype=np.float32).reshape(3, 4, 5)
    array.flush()
    loaded = np.load(tmp_path / "a.npy", mmap_mode="r")
    assert isinstance(loaded, np.memmap) and loaded.dtype == np.float32
    np.testing.assert_array_equal(loaded, np.arange(60).reshape(3, 4, 5))


def test_an_npy_writer_writes_what_np_save_writes(tmp_path):
    data = np.arange(6 * 3 * 4, dtype=np.float32).reshape(6, 3, 4)
    writer = NpyWriter(tmp_path / "w.npy", data.shape)
    writer[4:6] = data[4:6]                       # any order, through a view of rows too
    site = writer[1:4]
    site[0:3] = data[1:4]
    writer[0:1] = data[0:1]
    with pytest.raises(ValueError, match=r"expected a block of shape \(2, 3, 4\)"):
        writer[0:2] = data[0:3]
    writer.close()
    np.save(tmp_path / "s.npy", data)
    assert (tmp_path / "w.npy").read_bytes() == (tmp_path / "s.npy").read_bytes()


def test_synthesis_into_npy_writers_equals_synthesis_into_arrays(tmp_path):
    from pasture.grid import FieldGrid
    from pasture.synthesis.gmm import Basis, basis_maps, basis_weights, synthesize_into

    bases = [Basis((2.0, 3.0), 1.5, 4.0, 1.2), Basis((7.0, 6.0), 2.0, 3.0, 1.0)]
    maps = basis_maps(FieldGrid(6, 5, 10.0, 10.0), bases)
    history = 60 + 30 * np.sin(np.arange(40) / 7.0)
    outputs = {}
    for kind in ("arrays", "files"):
        rng = np.random.default_rng(3)
        weights = basis_weights(40, bases, 2.0, 10.0, rng)
        if kind == "arrays":
            noisy, truth = np.zeros((40, 6, 5), np.float32), np.zeros((40, 6, 5), np.float32)
        else:
            noisy = NpyWriter(tmp_path / "n.npy", (40, 6, 5))
            truth = NpyWriter(tmp_path / "t.npy", (40, 6, 5))
        synthesize_into(history, weights, maps, 5.0, 3.0, rng, noisy, truth, chunk_days=16)
        if kind == "files":
            noisy.close()
            truth.close()
            noisy, truth = np.load(tmp_path / "n.npy"), np.load(tmp_path / "t.npy")
        outputs[kind] = (noisy, truth)
    for made, expected in zip(outputs["files"], outputs["arrays"], strict=True):
        np.testing.assert_array_equal(made, expected)


def test_a_null_figure_carries_its_reason_and_a_null_without_one_is_refused():
    assert with_reasons({"map_rmse_mm": 2.5}, {"map_rmse_mm": "no truth"}) == {"map_rmse_mm": 2.5}
    assert with_reasons({"map_rmse_mm": None}, {"map_rmse_mm": "no truth"}) == {
        "map_rmse_mm": None, "map_rmse_mm_why": "no truth"}
    with pytest.raises(ValueError, match=r"no reason given for the null figure\(s\) \['gain_mm'\]"):
        with_reasons({"gain_mm": None}, {})
