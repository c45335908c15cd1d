"""Stage `synthesize`: the height history to daily heightmaps with the dynamic GMM.

Outputs, in `data/processed/heightmaps/`:
- `heights.npy` (frames, M, N) float32: the noisy maps, the training data;
- `truth.npy` (frames, M, N) float32: the same field without pixel noise (LiDAR ground truth);
- `index.parquet`: one row per frame (frame, date, site, year, doy, split, history_mm, mean_mm,
  truth_mean_mm, soil_water: the growth model's that day), with the grid in its metadata;
- `weights.parquet`: the daily GMM weights per site and basis.
Open them with `adapters.tables.open_heightmaps`, which memory-maps the arrays.
"""

from __future__ import annotations

import time
import zlib

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.figures import synthesis_figures
from adapters.params import Params
from adapters.stage import Progress, run
from adapters.tables import NpyWriter, grid_metadata, staged_outputs, write_json, write_parquet
from adapters.tracking import StageRun
from pasture.grid import FieldGrid
from pasture.synthesis.gmm import Basis, basis_maps, basis_weights, relief_p95, synthesize_into


def site_generator(seed: int, site: str) -> np.random.Generator:
    """One random stream per (seed, site): adding a site never changes another site's maps."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(site.encode())]))


def main(params: Params, tracked: StageRun) -> None:
    config = params.synthesize
    history = pd.read_parquet(catalog.HEIGHT_HISTORY).sort_values(["site", "date"])
    history = history.reset_index(drop=True)
    grid = FieldGrid(**config.grid.model_dump())
    bases = [Basis(**basis.model_dump()) for basis in config.bases]
    maps = basis_maps(grid, bases)
    n_frames = len(history)
    shape = (n_frames, grid.rows, grid.cols)
    started = time.perf_counter()
    noisy_mean = np.empty(n_frames)
    truth_mean = np.empty(n_frames)
    weight_tables = []
    with staged_outputs() as out:
        folder = out.path(catalog.HEIGHTMAPS)
        folder.mkdir()
        noisy = NpyWriter(folder / "heights.npy", shape)
        truth = NpyWriter(folder / "truth.npy", shape)
        tracker = Progress(n_frames, "synthesize (days)")
        for site, rows in history.groupby("site", sort=True).indices.items():
            rng = site_generator(config.seed, str(site))
            weights = basis_weights(
                len(rows), bases, config.weights.variance, config.weights.length_scale_days, rng
            )
            first, last = int(rows[0]), int(rows[-1]) + 1
            result = synthesize_into(
                history["height_mm"].to_numpy()[first:last],
                weights,
                maps,
                config.pixel_noise.mean_mm,
                config.pixel_noise.std_mm,
                rng,
                noisy[first:last],
                truth[first:last],
                chunk_days=config.chunk_days,
                on_chunk=tracker.advance,
            )
            noisy_mean[first:last] = result.noisy_mean_mm
            truth_mean[first:last] = result.truth_mean_mm
            weight_tables.append(
                pd.DataFrame(weights, columns=[f"w{b + 1}" for b in range(len(bases))]).assign(
                    site=site, date=history["date"].to_numpy()[first:last]
                )
            )
        noisy.close()
        truth.close()
        seconds = time.perf_counter() - started
        noisy = np.load(folder / "heights.npy", mmap_mode="r")
        truth = np.load(folder / "truth.npy", mmap_mode="r")
        index = history[["date", "site", "year", "doy", "split"]].copy()
        index.insert(0, "frame", np.arange(n_frames, dtype=np.int64))
        index["history_mm"] = history["height_mm"].to_numpy()
        index["mean_mm"] = noisy_mean
        index["truth_mean_mm"] = truth_mean
        index["soil_water"] = history["soil_water"].to_numpy(np.float64)
        write_parquet(index, folder / "index.parquet",
                      {"history_mm": "mm", "mean_mm": "mm", "truth_mean_mm": "mm"},
                      {"grid": grid_metadata(grid), "seed": config.seed})
        write_parquet(pd.concat(weight_tables, ignore_index=True), folder / "weights.parquet")
        metrics = {
            "shape": list(shape),
            "max_abs_mean_error_mm": float(np.max(np.abs(noisy_mean - index["history_mm"]))),
            "truth_max_abs_mean_error_mm": float(
                np.max(np.abs(truth_mean - index["history_mm"]))
            ),
            "min_height_mm": float(min(noisy.min(), truth.min())),
            "max_height_mm": float(max(noisy.max(), truth.max())),
            "relief_p95_mm": relief_p95(truth, truth_mean),
        }
        write_json(metrics, out.path(catalog.SYNTHESIZE_METRICS))
        figures = out.path(catalog.SYNTHESIZE_FIGURES)
        figures.mkdir()
        synthesis_figures(index, noisy, config.example_days, grid, figures)
    tracked.log_metrics({key: value for key, value in metrics.items() if key != "shape"}
                        | {"seconds": seconds})
    tracked.log_artifacts([catalog.SYNTHESIZE_METRICS,
                           *sorted(catalog.SYNTHESIZE_FIGURES.glob("*"))])


if __name__ == "__main__":
    run(main, tracked="synthesize")
