"""Stage `perceive`: every point cloud in `perceive.input_dir` (LAS/LAZ/PLY, simulated or a real
flight) to a heightmap on the field's grid, scored against the true field where the flight is
known (`flights.parquet` of the `lidar` stage).

Where the flights hold the alpha input days of a forecast at a trained stride, the trained models
forecast from the flights' heightmaps and from the synthesised maps of the same days, both
scored on the synthesised maps that follow (the paper's "Point Cloud Data" columns).

Writes data/perception/ (heightmaps.npy in mm for the best statistic, index.parquet),
metrics/perception.json (heightmap errors per statistic, point-height percentiles per day,
growth between days against the truth, flight figures, forecasts) and plots/perception/.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from pasture.errors import InputError
from pasture.evaluation.forecasts import forecast_from_inputs
from pasture.evaluation.metrics import MetricAccumulator
from pasture.perception.processing import (
    PointCloudError,
    RasterGrid,
    growth_errors,
    heightmap,
    plot_heights,
)
from pasture.prediction.sequences import calendar_days, frame_offsets, sequence_starts
from stages.common import Progress, run
from stages.io import (
    Heightmaps,
    create_npy,
    open_heightmaps,
    staged_outputs,
    write_json,
    write_parquet,
)
from stages.models import load_trained, model_folder
from stages.params import Params
from stages.plots import percentile_tables_figure, perception_figures
from stages.pointclouds import SUFFIXES, read_cloud
from stages.tracking import flat_metrics, log_run

HEIGHTMAPS = Path("data/processed/heightmaps")
OUTPUT = Path("data/perception")
METRICS = Path("metrics/perception.json")
PLOTS = Path("plots/perception")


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
    middle = len(files) // 2
    figure_cloud: dict[str, object] = {}
    truths, rows, percentile_rows, tilts, seconds = [], [], [], [], []
    progress = Progress(len(files), "perceive (clouds)")
    for position, path in enumerate(files):
        started = time.perf_counter()
        points = read_cloud(path, settings.max_las_scale_m)
        try:
            plot = plot_heights(points, grid, settings.fit, settings.crop_margin_m,
                                settings.ground_sigmas)
            results = {name: heightmap(plot, grid, statistic)
                       for name, statistic in zip(names, statistics, strict=True)}
        except PointCloudError as exc:
            raise InputError(str(path), str(exc)) from None
        seconds.append(time.perf_counter() - started)
        tilts.append(plot.ground.tilt_deg)
        for name, result in results.items():
            processed[name].append(result.processed_m * 1000)
        heights_mm = plot.heights_m * 1000
        percentile_rows.append({f"p{p:g}": float(np.percentile(heights_mm, p))
                                for p in settings.percentiles})
        if position == middle:
            figure_cloud = {"points": points, "point_heights_mm": heights_mm,
                            "raw_mm": {name: r.raw_m * 1000 for name, r in results.items()}}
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
        percentile_rows,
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
        truth_mean = np.array([truths[i].mean() for i in dated])
        metrics["truth_mean_mm"] = dict(zip(percentile_table.index[dated],
                                            truth_mean.tolist(), strict=True))
        dates = pd.to_datetime([rows[i]["date"] for i in dated])
        days = ((dates - dates.min()) / pd.Timedelta(days=1)).to_numpy().astype(np.int64)
        series = {name: percentile_table[name].to_numpy()[dated]
                  for name in percentile_table.columns}
        pooled = growth_errors(series, truth_mean, days, settings.growth_deltas, pooled=True)
        metrics["growth_error_pct"] = {name: by_delta["pooled"] for name, by_delta in
                                       pooled.items() if "pooled" in by_delta}
        metrics["growth_error_pct_by_delta"] = {
            name: {k: v for k, v in by_delta.items() if k != "pooled"}
            for name, by_delta in pooled.items()}
        growth_table = growth_percentile_table(percentile_table.iloc[dated], truth_mean, days,
                                               settings.growth_deltas)
        flown = {rows[i]["frame"]: processed[best][i] for i in scored}
        metrics["prediction"] = forecast_from_flights(params, maps, flown)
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
        perception_figures(
            points=figure_cloud["points"], raw_mm=figure_cloud["raw_mm"][best],
            processed_mm=processed[best][middle], truth_mm=truths[middle],
            point_heights_mm=figure_cloud["point_heights_mm"],
            title=f"{files[middle].name} ({best})", folder=plots)
        if scored:
            percentile_tables_figure(percentile_table.iloc[dated], truth_mean, growth_table,
                                     plots / "percentile_tables.png")
    log_run(params.tracking.experiment, "perceive", {"perceive": settings.model_dump()},
            flat_metrics(metrics), artifacts=[METRICS, *sorted(PLOTS.glob("*.png"))])


def growth_percentile_table(percentiles: pd.DataFrame, truth_mean_mm: np.ndarray,
                            days: np.ndarray, deltas: list[int]) -> pd.DataFrame:
    """Growth between flights `delta` days apart per percentile of point heights, beside the
    true growth of the field mean (the paper's turfgrass growth table), one row per pair."""
    rows = []
    for delta in deltas:
        first, second = np.nonzero(days[None, :] - days[:, None] == delta)
        for a, b in zip(first, second, strict=True):
            row = {"pair": f"{percentiles.index[a]} to {percentiles.index[b]}",
                   "true": float(truth_mean_mm[b] - truth_mean_mm[a])}
            row |= {c: float(percentiles[c].iloc[b] - percentiles[c].iloc[a])
                    for c in percentiles.columns}
            rows.append(row)
    return pd.DataFrame(rows).set_index("pair") if rows else pd.DataFrame()


def forecast_from_flights(params: Params, maps: Heightmaps, flown: dict[int, np.ndarray],
                          ) -> dict[str, dict[str, object]]:
    """Per trained stride whose alpha input days were all flown (the latest such forecast):
    each model's MC-dropout forecast from the flights' heightmaps (`point_cloud`) and from the
    synthesised maps of the same days (`synthetic`), scored on the synthesised maps after.
    `flown` maps heightmap frames to the flights' processed maps (mm)."""
    alpha, settings = params.sequences.alpha, params.perceive.prediction
    days_of_year = calendar_days(maps.index["date"])
    results: dict[str, dict[str, object]] = {}
    for delta in params.sequences.deltas:
        valid = set(sequence_starts(maps.index, "test", alpha, delta).tolist())
        inputs = frame_offsets(alpha, delta)[:alpha]
        starts = [s for s in valid if all(int(s + o) in flown for o in inputs)]
        if not starts:
            continue
        start = max(starts)
        frames = start + frame_offsets(alpha, delta)
        truth = np.asarray(maps.heights[frames[alpha:]], np.float64)
        sources = {"point_cloud": np.stack([flown[int(f)] for f in frames[:alpha]]),
                   "synthetic": np.asarray(maps.heights[frames[:alpha]], np.float64)}
        scores: dict[str, object] = {"origin": str(pd.Timestamp(
            maps.index["date"].iloc[int(frames[alpha - 1])]).date())}
        for name in params.train.models:
            trained = load_trained(model_folder(name, delta))
            scores[name] = {}
            for source, frames_mm in sources.items():
                torch.manual_seed(settings.seed)
                mean, std = forecast_from_inputs(trained.module, trained.encoder, frames_mm,
                                                 days_of_year[frames], settings.mc_samples,
                                                 settings.mc_chunk, None)
                accumulator = MetricAccumulator(alpha, with_uncertainty=True)
                accumulator.update(mean[None], truth[None], std[None])
                summary = accumulator.summary()
                scores[name][source] = {"rmse_mm": summary["rmse"], "mae_mm": summary["mae"],
                                        "mape_pct": summary["mape"],
                                        "astd_mm": summary["astd"]}
        results[f"delta_{delta}"] = scores
    return results


def known_date(row: dict) -> bool:
    return not pd.isna(row["date"])


if __name__ == "__main__":
    run(main)
