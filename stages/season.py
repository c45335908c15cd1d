"""Stage `season`: the closed-loop season, played on every test year of every site with each
of `season.seeds`. The simulated team monitors each season (`season.start` to `season.end`)
day by day under each schedule of `season.schedules` (`pasture.monitoring.season`),
forecasting with the trained `season.model` at `season.delta` (MC dropout, the spread
calibrated by `evaluate`), measuring only what a schedule flies and kriging it into the day's
map (`season.kriging`); adaptive's growth trigger reads the crop ensemble's outlook. Beside
them: the hindsight oracle (the flight days that minimise the season's error given the truth,
`pasture.monitoring.hindsight`) and every 7 days' best phase in hindsight, so the gap between
a fixed schedule and the oracle says what timing can buy.

Measurements read the synthesised field with each robot's noise; adaptive's first
`season.lidar_flights` flights of each season instead fly the simulated LiDAR over the true
field (the `lidar` stage's pasture) and read the picks off the heightmap `perceive` would make
of it. The budgeted schedules and the oracle get `season.budget_days` deployment days (null:
as many as every_7_days flies, rounded down).

Writes metrics/season.json (per schedule the figures pooled over the seasons, `by_year`,
`paired_vs_every_7_days` with 95% intervals; `pasture.monitoring.comparison`), its headline,
data/season/seasons.parquet (every season's figures), the first season's daily errors
(plots/series/season/) and its figure (plots/season/).
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import Executor

import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.figures import season_figure
from adapters.params import Params
from adapters.runner import open_executor
from adapters.season_jobs import (
    CALIBRATION,
    ORACLE,
    SCHEDULES,
    PlayedSeason,
    SeasonJob,
    SeasonSources,
    job_cost,
    play_season_job,
    season_jobs,
)
from adapters.stage import Progress, run
from adapters.tables import TRACKED_DIGITS, staged_outputs, write_json, write_parquet
from adapters.tracking import StageRun, flat_metrics
from pasture.monitoring.comparison import calibration_report, season_comparison, season_rows
from pasture.monitoring.season import spread_factor


def main(params: Params, tracked: StageRun) -> None:
    settings = params.season
    sources = SeasonSources(catalog.HEIGHTMAPS,
                            catalog.TRAINED_MODEL(model=settings.model, delta=settings.delta),
                            catalog.EVALUATE_METRICS, catalog.PERCEPTION_METRICS,
                            catalog.CROP_ENSEMBLE, catalog.HEIGHT_HISTORY)
    started = time.perf_counter()
    with open_executor(params.runner, settings.workers) as executor:
        validation = _play(season_jobs(params, sources, "validation", CALIBRATION), executor,
                           "season: calibrating on the validation years")
        factor = spread_factor(season.traces["adaptive"] for season in validation)
        jobs = [job for part in (SCHEDULES, ORACLE)
                for job in season_jobs(params, sources, "test", part, factor)]
        played = _play(jobs, executor, "season: the test seasons' schedules and oracles")
    seconds = time.perf_counter() - started
    table = pd.DataFrame([row for traces, season in _by_season(played)
                          for row in season_rows(traces, season.job.site, season.job.year,
                                                 season.job.seed, season.dates)])
    metrics = season_comparison(table) | {"calibration": calibration_report(
        [season.traces["adaptive"] for season in validation], factor)}
    adaptive = metrics["paired_vs_every_7_days"]["adaptive"]
    headline = {"nowcast_rmse_mm": metrics["adaptive"]["nowcast_rmse_mm"],
                "gain_mm": -adaptive["mean_difference_mm"]}   # over flying every 7 days
    example_traces, example = _by_season(played)[0]
    with staged_outputs() as outputs:
        write_json(metrics, outputs.path(catalog.SEASON_METRICS))
        write_json(headline, outputs.path(catalog.SEASON_HEADLINE))
        write_parquet(table, outputs.path(catalog.SEASON_TABLE),
                      units={"nowcast_rmse_mm": "mm", "forecast7_rmse_mm": "mm"},
                      digits=TRACKED_DIGITS)
        series = outputs.path(catalog.SEASON_SERIES)
        series.mkdir()
        for name, trace in example_traces.items():     # phase 0 of a fixed schedule
            pd.DataFrame({"date": example.dates,
                          "nowcast_rmse_mm": trace.nowcast_rmse_mm[0].round(4),
                          "flown": trace.flown[0]}).to_csv(series / f"{name}.csv", index=False)
        figures = outputs.path(catalog.SEASON_FIGURES)
        figures.mkdir()
        season_figure(pd.DatetimeIndex(example.dates), example_traces, figures / "season.png")
    print(f"season: {metrics['seasons']} seasons x {len(example_traces)} schedules in "
          f"{seconds:.1f} s; {json.dumps(headline)}", file=sys.stderr)
    lidar = {"error_mm": [e for s in played for e in s.lidar["error_mm"]],
             "points": [p for s in played for p in s.lidar["points"]]}
    tracked.log_metrics(flat_metrics(metrics) | headline | {"seconds": seconds}
                        | flat_metrics({"lidar": lidar}))
    tracked.log_artifacts([catalog.SEASON_METRICS, catalog.SEASON_FIGURES / "season.png"])


def _play(jobs: list[SeasonJob], executor: Executor | None, label: str) -> list[PlayedSeason]:
    progress = Progress(len(jobs), label)
    return map_items(play_season_job, jobs, executor=executor, done=progress.advance,
                     cost=job_cost)


def _by_season(played: list[PlayedSeason]) -> list[tuple[dict, PlayedSeason]]:
    """Each season's traces of all its parts (and its first part), in the jobs' order."""
    seasons: dict[tuple, tuple[dict, PlayedSeason]] = {}
    for season in played:
        job = season.job
        traces, _ = seasons.setdefault((job.site, job.year, job.seed), ({}, season))
        traces |= season.traces
    return list(seasons.values())


if __name__ == "__main__":
    run(main, tracked="season")
