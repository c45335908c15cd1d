"""Stage `perceive`: every point cloud in `perceive.input_dir` (LAS/LAZ/PLY, simulated or a real
flight) to a heightmap on the field's grid, scored against the true field where the flight is
known (`flights.parquet` of the `lidar` stage).

Writes data/perception/ (heightmaps.npy in mm for the best statistic, index.parquet),
metrics/perception.json (heightmap errors per statistic, point-height percentiles per day,
growth between days against the truth, flight figures) and plots/perception/.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.perception.processing import PointCloudError, RasterGrid, heightmap_from_cloud
from stages.common import Progress, run
from stages.io import create_npy, open_heightmaps, staged_outputs, write_json, write_parquet
from stages.params import Params
from stages.plots import perception_figures
from stages.pointclouds import SUFFIXES, read_cloud

HEIGHTMAPS = Path("data/processed/heightmaps")
OUTPUT = Path("data/perception")
METRICS = Path("metrics/perception.json")
PLOTS = Path("plots/perception")


def growth_errors(percentiles: pd.DataFrame, truth_mean: pd.Series,
                  deltas: list[int]) -> dict[str, dict[str, float]]:
    """100 x sum |measured growth - true growth| / sum |true growth| over flight pairs `delta`
    days apart, per percentile of point heights (the paper's field comparison)."""
    dates = pd.to_datetime(percentiles.index)
    result: dict[str, dict[str, float]] = {}
    for column in percentiles.columns:
        per_delta = {}
        for delta in deltas:
            pairs = [(a, b) for a in range(len(dates)) for b in range(len(dates))
                     if (dates[b] - dates[a]).days == delta]
            if not pairs:
                continue
            measured = np.array([percentiles[column].iloc[b] - percentiles[column].iloc[a]
                                 for a, b in pairs])
            true = np.array([truth_mean.iloc[b] - truth_mean.iloc[a] for a, b in pairs])
            if np.abs(true).sum() > 0:
                per_delta[f"delta_{delta}"] = float(
                    100 * np.abs(measured - true).sum() / np.abs(true).sum())
        result[column] = per_delta
    return result


def main(params: Params) -> None:
    settings = params.perceive
    folder = Path(settings.input_dir)
    files = sorted(p for p in folder.glob("*") if p.suffix.lower() in SUFFIXES)
    if not files:
        raise InputError(str(folder), f"no point-cloud files ({', '.join(SUFFIXES)}) here")
    flights_path = folder / "flights.parquet"
    flights = (pd.read_parquet(flights_path).set_index("file") if flights_path.exists()
               else pd.DataFrame())
    maps = open_heightmaps(HEIGHTMAPS)
    g = maps.grid
    grid = RasterGrid(int(g["rows"]), int(g["cols"]), float(g["extent_x_m"]),
                      float(g["extent_y_m"]))
    statistics = [s if s == "max" else float(s) for s in settings.statistics]
    names = [s if s == "max" else f"p{s:g}" for s in statistics]
    processed = {name: [] for name in names}
    raw_best, heights_of, truths, rows, tilts, seconds = {}, {}, [], [], [], []
    progress = Progress(len(files), "perceive (clouds)")
    for path in files:
        started = time.perf_counter()
        points = read_cloud(path, settings.max_las_scale_m)
        try:
            results = {name: heightmap_from_cloud(points, grid, statistic, settings.fit,
                                                  settings.crop_margin_m, settings.ground_sigmas)
                       for name, statistic in zip(names, statistics, strict=True)}
        except PointCloudError as exc:
            raise InputError(str(path), str(exc)) from None
        seconds.append(time.perf_counter() - started)
        first = results[names[0]]
        tilts.append(first.plane.tilt_deg)
        for name, result in results.items():
            processed[name].append(result.processed_m * 1000)
        raw_best[path.name] = {name: r.raw_m * 1000 for name, r in results.items()}
        heights_of[path.name] = first.point_heights_m * 1000
        known = path.name in flights.index
        frame = int(flights.loc[path.name, "frame"]) if known else -1
        truths.append(np.asarray(maps.truth[frame], np.float64) if known else None)
        rows.append({"file": path.name, "frame": frame,
                     "date": flights.loc[path.name, "date"] if known else pd.NaT,
                     "points": len(points)})
        progress.advance()

    scored = [i for i, truth in enumerate(truths) if truth is not None]
    by_statistic = {}
    for name in names:
        if not scored:
            break
        errors = np.stack([processed[name][i] - truths[i] for i in scored])
        by_statistic[name] = {"rmse_mm": float(np.sqrt(np.mean(errors**2))),
                              "mae_mm": float(np.mean(np.abs(errors))),
                              "bias_mm": float(np.mean(errors))}
    best = min(by_statistic, key=lambda n: by_statistic[n]["rmse_mm"]) if by_statistic \
        else names[0]
    index = pd.DataFrame(rows).assign(statistic=best)
    percentile_table = pd.DataFrame(
        {f"p{p:g}": [float(np.percentile(heights_of[r["file"]], p)) for r in rows]
         for p in settings.percentiles},
        index=[str(pd.Timestamp(r["date"]).date()) if known_date(r) else r["file"]
               for r in rows])
    metrics: dict[str, object] = {
        "clouds": len(files), "statistic": best,
        "heightmap": by_statistic.get(best, {}), "by_statistic": by_statistic,
        "percentiles": percentile_table.to_dict(orient="index"),
        "seconds_per_cloud": float(np.mean(seconds)),
        "ground_tilt_deg": float(np.mean(tilts)),
    }
    if scored:
        dated = [i for i in scored if known_date(rows[i])]
        truth_mean = pd.Series([float(truths[i].mean()) for i in dated],
                               index=[percentile_table.index[i] for i in dated])
        metrics["truth_mean_mm"] = truth_mean.to_dict()
        growth = growth_errors(percentile_table.iloc[dated], truth_mean, settings.growth_deltas)
        metrics["growth_error_pct"] = growth
    if not flights.empty:
        metrics |= {"gap_fraction": float(flights["gap_fraction"].mean()),
                    "points_per_flight": float(flights["points"].mean()),
                    "seconds_per_flight": float(flights["seconds"].mean())}
    with staged_outputs() as outputs:
        out = outputs.path(OUTPUT)
        out.mkdir()
        stack = create_npy(out / "heightmaps.npy", (len(files), grid.rows, grid.cols))
        stack[:] = np.stack(processed[best])
        stack.flush()
        del stack
        write_parquet(index, out / "index.parquet")
        write_json(metrics, outputs.path(METRICS))
        plots = outputs.path(PLOTS)
        plots.mkdir()
        middle = len(files) // 2
        perception_figures(
            points=read_cloud(files[middle], settings.max_las_scale_m),
            raw_mm=raw_best[files[middle].name][best],
            processed_mm=processed[best][middle],
            truth_mm=truths[middle], point_heights_mm=heights_of[files[middle].name],
            title=f"{files[middle].name} ({best})", folder=plots)


def known_date(row: dict) -> bool:
    return not pd.isna(row["date"])


if __name__ == "__main__":
    run(main)
