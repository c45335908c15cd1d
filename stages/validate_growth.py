"""Stage `validate_growth`: the project's LINGRA path against measured grassland growth (the FAO
lowland-grassland experiments, `data/raw/grassland-fao/`), each experiment with its own weather,
cuts and soil, under each of `pasture.history.experiments.VARIANTS` beside the anchor (pcse's own
run of the file); the calibration of the defaults, judged on held-out sites
(`pasture.history.calibration`); and the crop ensemble's forecasts of the real sequences against
the site's climatology. Scores per experiment and pooled by experiment type."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from adapters import catalog
from adapters.fanout import map_items
from adapters.growth_validation import ANCHOR, experiment_jobs, simulate_experiment
from adapters.params import Params
from adapters.pcse import load_pcse
from adapters.pcse_experiments import CONVERSIONS, LEFT_OUT, read_experiments
from adapters.runner import open_executor
from adapters.settings.growth import build_lingra_setup
from adapters.stage import Progress, run
from adapters.tables import staged_outputs, write_csv, write_json
from pasture.errors import InputError
from pasture.history.calibration import best_candidate, candidate_grid, held_out
from pasture.history.experiments import (
    SCORES,
    climatology_record,
    follows_candidate,
    forecast_skill,
    pooled,
    real_sequence_forecasts,
    score,
)

HELD_OUT = "held_out"


def by_type(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    return ({kind: pooled(group) for kind, group in table.groupby("experiment_type")}
            | {"all": pooled(table)})


def main(params: Params) -> None:
    config = params.validate_growth
    source = Path(config.experiments)
    experiments = read_experiments(source, repair=config.repair,
                                   setting="validate_growth.repair", limit=config.limit)
    chosen = experiments.experiments
    sites = sorted({experiment.site for experiment in chosen})
    if len(sites) < 2:
        raise InputError(str(source), f"the experiments chosen (validate_growth.limit: "
                         f"{config.limit}) are of one site, {sites[0]}: the calibration holds "
                         "each site out, so it needs two sites or more")
    candidates = candidate_grid({"residual_kg_ha": config.calibration.residual_kg_ha,
                                 **config.calibration.crop})
    defaults = build_lingra_setup(params.growth.lingra)
    jobs = experiment_jobs(experiments, defaults, candidates, config.forecast.members)
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))    # before a pool forks: workers inherit it
    tracker = Progress(len(jobs), "validate_growth (experiments)")
    with open_executor(params.runner, config.workers) as executor:
        runs = map_items(simulate_experiment, jobs, executor=executor, done=tracker.advance)
    scores, grid, series, forecasts = [], [], [], []
    for experiment, simulated in zip(chosen, runs, strict=True):
        facts = {"experiment": experiment.name, "site": experiment.site,
                 "year": experiment.year, "experiment_type": experiment.experiment_type}
        scores += [facts | {"variant": name} | score(values, experiment)
                   for name, values in simulated.variants.items()]
        grid += [facts | {"candidate": index} | score(values, experiment)
                 for index, values in enumerate(simulated.candidates)]
        others = climatology_record(experiment, list(chosen))
        references = {f"{name}_real_weather": simulated.variants[name]
                      for name in ("defaults", ANCHOR)}
        forecasts.append(real_sequence_forecasts(
            experiment, simulated.members, others, tuple(config.forecast.leads_days), references
        ).assign(experiment=experiment.name, site=experiment.site))
        days = pd.DatetimeIndex(experiment.observed["date"])
        series.append(pd.DataFrame({
            "experiment": experiment.name, "site": experiment.site,
            "date": days.strftime("%Y-%m-%d"),
            "observed_t_ha": experiment.observed["accumulated_kg_ha"].to_numpy() / 1000.0,
            **{f"{name}_t_ha": values.reindex(days).to_numpy() / 1000.0
               for name, values in simulated.variants.items()}}))
    grid_table = pd.DataFrame(grid)
    held = held_out(grid_table)
    table = pd.concat([pd.DataFrame(scores),
                       held.drop(columns="candidate").assign(variant=HELD_OUT)],
                      ignore_index=True)
    summary = {name: by_type(rows) for name, rows in table.groupby("variant", sort=False)}
    per_experiment = {
        name: {row.variant: {key: getattr(row, key) for key in SCORES}
               for row in group.itertuples()}
        for name, group in table.groupby("experiment", sort=True)
    }
    own = table[table["variant"] == "own_parameters"].set_index("experiment")["rmse_t_ha"]
    anchor = table[table["variant"] == ANCHOR].set_index("experiment")["rmse_t_ha"]
    fitted = candidates[best_candidate(grid_table)]
    forecast_rows = pd.concat(forecasts, ignore_index=True)
    metrics = {
        "source": str(source), "experiments": len(chosen), "repair": config.repair,
        "repaired_days": {key: sum(run.days for run in runs)
                          for key, runs in experiments.repaired.items()},
        "weather_conversions": {name: text for name, (_, _, text) in CONVERSIONS.items()},
        "weather_left_out": list(LEFT_OUT),
        "pooled": summary,
        "own_parameters_minus_anchor_rmse_t_ha_max": float((own - anchor).abs().max()),
        "calibration": {
            "candidates": len(candidates),
            "all_sites_choice": fitted,
            "held_out_choices": {site: candidates[index] for site, index in
                                 held.groupby("site")["candidate"].first().items()},
            "defaults_are_the_all_sites_choice": follows_candidate(defaults, fitted),
        },
        "forecast": {
            "members": config.forecast.members,
            "pooled": forecast_skill(forecast_rows),
            "per_site": {site: forecast_skill(rows)
                         for site, rows in forecast_rows.groupby("site", sort=True)},
        },
        "per_experiment": per_experiment,
    }
    with staged_outputs() as out:
        write_json(metrics, out.path(catalog.VALIDATION_METRICS))
        frame = pd.concat(series, ignore_index=True)
        write_csv(out.path(catalog.VALIDATION_SERIES),
                  {name: frame[name].tolist() for name in frame.columns})


if __name__ == "__main__":
    run(main)
