"""Stage `perceive`: every point cloud in `perceive.input_dir` (LAS/LAZ/PLY, simulated or a real
flight) to a heightmap on the paddock's grid (`perceive.grid`, by default the synthesised
field's), scored against the true field where the flight is known (the `lidar` stage's flights
table) and the grid is the field's.

Where the flights hold the alpha input days of a forecast at a trained stride, the trained models
forecast from the flights' heightmaps and from the synthesised maps of the same days, both
scored on the synthesised maps that follow (the paper's "Point Cloud Data" columns).

Clouds in map coordinates are placed by `perceive.plot` (origin and rotation, or a GeoJSON
outline) in their CRS (read from the LAS file, or `perceive.plot.crs`); each flight passes the
quality gates of `perceive.quality` or is refused (`on_bad_flight: flag` keeps it, marked, and
skips, listed, a cloud that gives no map at all, so one flight never stops a run of many).

Writes data/perception/ (heightmaps.npy in mm for the best statistic, bare.npy and filled.npy
masks, index.parquet with the grid, a GeoTIFF per flight on the plot's spot, georeference.json), metrics/perception.json (heightmap errors per
statistic, the quality figures per flight, point-height percentiles per day, growth between
days against the truth, flight figures, forecasts) and plots/perception/.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.figures import percentile_tables_figure, perception_figures
from adapters.georeference import (
    GEOREFERENCE_FILE,
    Georeference,
    cloud_centre,
    paddock_grid,
    resolve,
    write_geotiff,
)
from adapters.networks import load_network
from adapters.params import Params
from adapters.pointclouds import SUFFIXES, BoundedReader
from adapters.quiet import native_stdout_silenced
from adapters.stage import Progress, run
from adapters.tables import (
    create_npy,
    grid_metadata,
    open_heightmaps,
    staged_outputs,
    with_reasons,
    write_json,
    write_parquet,
)
from adapters.tracking import StageRun, flat_metrics
from adapters.settings.perception import build_perception, build_statistics
from pasture.errors import InputError
from pasture.evaluation.forecasts import score_forecasts_from_inputs
from pasture.perception.flight import Refusal, perceive_flight
from pasture.perception.processing import (
    growth_errors,
    growth_percentile_table,
    heightmap_errors,
)
from pasture.days import calendar_days


def main(params: Params, tracked: StageRun) -> None:
    settings = params.perceive
    folder = Path(settings.input_dir)
    files = sorted(p for p in folder.glob("*") if p.suffix.lower() in SUFFIXES)
    if not files:
        raise InputError(str(folder), f"no point-cloud files ({', '.join(SUFFIXES)}) here")
    flights_path = folder / catalog.FLIGHTS_TABLE
    flights = (pd.read_parquet(flights_path).set_index("file") if flights_path.exists()
               else pd.DataFrame())
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    statistics = build_statistics(settings)
    names = list(statistics)
    method = build_perception(settings)
    processed: dict[str, list[np.ndarray]] = {name: [] for name in names}
    masks: dict[str, list[np.ndarray]] = {"bare": [], "filled": []}
    truths, rows, percentile_rows, tilts, kept_files = [], [], [], [], []
    quality: dict[str, dict[str, object]] = {}
    refused: dict[str, str] = {}
    placed: Georeference | None = None
    grid = None
    figure_cloud = None
    progress = Progress(len(files), "perceive (clouds)")
    with BoundedReader(settings.read_timeout_s) as reader:
        began = time.perf_counter()
        clouds = reader.read_ahead(files, settings.max_las_scale_m, settings.max_points)
        for path, cloud in clouds:
            grid = grid or paddock_grid(settings, maps.grid, cloud.crs_wkt, str(path))
            georeference = resolve(settings.plot, grid, cloud.crs_wkt, str(path),
                                  cloud_centre(cloud.points))
            if placed is not None and not georeference.same_place(placed):
                raise InputError(str(path), "its CRS differs from the first flight's; every flight "
                                 "of a run must share one CRS")
            placed = georeference
            with native_stdout_silenced():
                flight = perceive_flight(cloud.points, georeference.frame, grid, statistics,
                                         method, refuse_failed=settings.on_bad_flight == "refuse")
            if isinstance(flight, Refusal) and flight.failed_gates:
                raise InputError(str(path), f"flight refused by the quality gates: "
                                 f"{flight.reason} (perceive.quality; "
                                 "perceive.on_bad_flight: flag keeps it)")
            if isinstance(flight, Refusal) and settings.on_bad_flight == "refuse":
                raise InputError(str(path), f"{flight.reason} (perceive.on_bad_flight: flag "
                                 "skips such a cloud and goes on)")
            progress.advance()
            if isinstance(flight, Refusal):
                refused[path.name] = flight.reason
                continue
            kept_files.append(path)
            quality[path.name] = asdict(flight.quality) | {"passed": not flight.failures,
                                                           "failed": flight.failures}
            tilts.append(flight.quality.tilt_deg)
            for name, result in flight.maps.items():
                processed[name].append(result.processed_m * 1000)
            masks["bare"].append(flight.plot.bare)
            masks["filled"].append(flight.plot.returns == 0)
            heights_mm = flight.plot.heights_m * 1000
            percentile_rows.append({f"p{p:g}": float(np.percentile(heights_mm, p))
                                    if len(heights_mm) else 0.0 for p in settings.percentiles})
            if len(kept_files) == (len(files) + 1) // 2 or figure_cloud is None:
                figure_cloud = (path, flight.points, heights_mm,
                                {n: r.raw_m * 1000 for n, r in flight.maps.items()})
            known = path.name in flights.index and grid == maps.grid
            frame = int(flights.loc[path.name, "frame"]) if known else -1
            truths.append(np.asarray(maps.truth[frame], np.float64) if known else None)
            rows.append({"file": path.name, "frame": frame,
                         "date": flights.loc[path.name, "date"] if known else pd.NaT,
                         "points": len(flight.points), "quality_passed": not flight.failures})
        seconds_per_cloud = (time.perf_counter() - began) / len(files)   # reading overlapped

    scored = [i for i, truth in enumerate(truths) if truth is not None]
    by_statistic = {name: heightmap_errors([processed[name][i] for i in scored],
                                           [truths[i] for i in scored])
                    for name in (names if scored else [])}
    best = min(by_statistic, key=lambda n: by_statistic[n]["rmse_mm"]) if by_statistic \
        else names[0]
    percentile_table = pd.DataFrame(percentile_rows, index=[
        r["file"] if pd.isna(r["date"]) else str(pd.Timestamp(r["date"]).date()) for r in rows])
    if not kept_files:
        raise InputError(str(folder), "every cloud was skipped: " + "; ".join(
            f"{name}: {reason}" for name, reason in refused.items()))
    metrics: dict[str, object] = {
        "clouds": len(files), "statistic": best, "quality": quality,
        "flagged": sorted(name for name, q in quality.items() if not q["passed"]),
        "refused": refused, "crs": placed.crs_name,
        "grid": {"rows": grid.rows, "cols": grid.cols, "extent_m": [grid.extent_x_m,
                                                                     grid.extent_y_m]},
        "bare_share": float(np.mean(masks["bare"])),
        "filled_share": float(np.mean(masks["filled"])),
        "heightmap": by_statistic.get(best, {}), "by_statistic": by_statistic,
        "percentiles": percentile_table.to_dict(orient="index"),
        "ground_tilt_deg": float(np.mean(tilts)),
    }
    if scored:
        dated = [i for i in scored if not pd.isna(rows[i]["date"])]
        truth_mean = np.array([truths[i].mean() for i in dated])
        metrics["truth_mean_mm"] = dict(zip(percentile_table.index[dated],
                                            truth_mean.tolist(), strict=True))
        dates = pd.to_datetime([rows[i]["date"] for i in dated])
        days = ((dates - dates.min()) / pd.Timedelta(days=1)).to_numpy().astype(np.int64)
        pooled = growth_errors({name: percentile_table[name].to_numpy()[dated]
                                for name in percentile_table.columns},
                               truth_mean, days, settings.growth_deltas, pooled=True)
        metrics["growth_error_pct"] = {name: by_delta.pop("pooled") for name, by_delta in
                                       pooled.items() if "pooled" in by_delta}
        metrics["growth_error_pct_by_delta"] = pooled
        growth_table = growth_percentile_table(percentile_table.iloc[dated], truth_mean, days,
                                               settings.growth_deltas)
        flown = {rows[i]["frame"]: processed[best][i] for i in scored}
        metrics["prediction"] = forecast_from_flights(params, maps.index, maps.heights,
                                                      maps.grid.square_cell_m, flown)
    if not flights.empty:
        metrics |= {"gap_fraction": float(flights["gap_fraction"].mean()),
                    "points_per_flight": float(flights["points"].mean())}
    with staged_outputs() as outputs:
        out = outputs.path(catalog.PERCEPTION)
        out.mkdir()
        stack = create_npy(out / "heightmaps.npy", (len(kept_files), grid.rows, grid.cols))
        stack[:] = np.stack(processed[best])
        stack.flush()
        del stack
        for mask, stacked in masks.items():
            np.save(out / f"{mask}.npy", np.stack(stacked))
        write_parquet(pd.DataFrame(rows).assign(statistic=best), out / "index.parquet",
                      metadata={"grid": grid_metadata(grid)})
        write_json(placed.to_json(), out / GEOREFERENCE_FILE)
        (out / "geotiff").mkdir()
        for path, heights in zip(kept_files, processed[best], strict=True):
            write_geotiff(out / "geotiff" / f"{path.stem}.tif", heights[None], grid, placed,
                          [f"{path.name}: {best} height above ground"])
        write_json(metrics, outputs.path(catalog.PERCEPTION_METRICS))
        headline = with_reasons(
            {"map_rmse_mm": metrics["heightmap"].get("rmse_mm")},
            {"map_rmse_mm": "no flight has a synthesised truth on its day and grid (real "
                            "flights, or another grid): nothing to score the maps against"})
        write_json(headline, outputs.path(catalog.PERCEPTION_HEADLINE))
        plots = outputs.path(catalog.PERCEPTION_FIGURES)
        plots.mkdir()
        figure_path, points, heights_mm, raw_mm = figure_cloud
        shown = kept_files.index(figure_path)
        perception_figures(points=points, raw_mm=raw_mm[best], processed_mm=processed[best][shown],
                           truth_mm=truths[shown], point_heights_mm=heights_mm,
                           title=f"{figure_path.name} ({best})", cell_m=grid.cell_size_m,
                           folder=plots)
        if scored:
            percentile_tables_figure(percentile_table.iloc[dated], truth_mean, growth_table,
                                     plots / "percentile_tables.png")
    print(f"perceive: {seconds_per_cloud:.2f} s per cloud", file=sys.stderr)
    tracked.log_metrics(flat_metrics(metrics) | flat_metrics(headline)
                        | {"seconds_per_cloud": seconds_per_cloud})
    tracked.log_artifacts([catalog.PERCEPTION_METRICS,
                           *sorted(catalog.PERCEPTION_FIGURES.glob("*.png"))])


def forecast_from_flights(params: Params, index: pd.DataFrame, heights: np.ndarray,
                          cell_m: float, flown: dict[int, np.ndarray],
                          ) -> dict[str, dict[str, object]]:
    """Each trained model's forecasts from the flights' heightmaps (`flown`, by frame)."""
    settings = params.perceive.prediction
    return {f"delta_{delta}": scores for delta in params.sequences.deltas
            if (scores := score_forecasts_from_inputs(
                {name: partial(load_network, catalog.TRAINED_MODEL(model=name, delta=delta),
                               chunk=settings.mc_chunk) for name in params.train.models},
                index, heights, calendar_days(index["date"]), cell_m, flown,
                params.sequences.alpha, delta, settings.mc_samples, settings.seed))}


if __name__ == "__main__":
    run(main, tracked="perceive")
