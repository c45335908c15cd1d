"""Stage `validate_growth`: the project's LINGRA path against measured grassland growth (the FAO
lowland-grassland experiments, `data/raw/grassland-fao/`), each experiment with its own weather
and cuts, under each of `pasture.history.experiments.VARIANTS`, beside the anchor (pcse's own
run of the file). Scores per experiment and pooled by experiment type."""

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
from pasture.history.experiments import pooled, score


def main(params: Params) -> None:
    config = params.validate_growth
    source = Path(config.experiments)
    experiments = read_experiments(source, repair=config.repair,
                                   setting="validate_growth.repair", limit=config.limit)
    chosen = experiments.experiments
    jobs = experiment_jobs(experiments, build_lingra_setup(params.growth.lingra))
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))    # before a pool forks: workers inherit it
    tracker = Progress(len(jobs), "validate_growth (experiments)")
    with open_executor(params.runner, config.workers) as executor:
        simulations = map_items(simulate_experiment, jobs, executor=executor,
                                done=tracker.advance)
    scores, series = [], []
    for experiment, simulated in zip(chosen, simulations, strict=True):
        facts = {"experiment": experiment.name, "site": experiment.site,
                 "year": experiment.year, "experiment_type": experiment.experiment_type}
        scores += [facts | {"variant": name} | score(values, experiment)
                   for name, values in simulated.items()]
        days = pd.DatetimeIndex(experiment.observed["date"])
        series.append(pd.DataFrame({
            "experiment": experiment.name, "site": experiment.site,
            "date": days.strftime("%Y-%m-%d"),
            "observed_t_ha": experiment.observed["accumulated_kg_ha"].to_numpy() / 1000.0,
            **{f"{name}_t_ha": values.reindex(days).to_numpy() / 1000.0
               for name, values in simulated.items()}}))
    table = pd.DataFrame(scores)
    summary = {
        name: {kind: pooled(group) for kind, group in by_variant.groupby("experiment_type")}
        | {"all": pooled(by_variant)}
        for name, by_variant in table.groupby("variant", sort=False)
    }
    per_experiment = {
        name: {row.variant: {key: getattr(row, key) for key in
                             ("rmse_t_ha", "bias_t_ha", "season_total_error_pct",
                              "growth_rate_rmse_kg_ha_day")}
               for row in group.itertuples()}
        for name, group in table.groupby("experiment", sort=True)
    }
    own = table[table["variant"] == "own_parameters"].set_index("experiment")["rmse_t_ha"]
    anchor = table[table["variant"] == ANCHOR].set_index("experiment")["rmse_t_ha"]
    metrics = {
        "source": str(source), "experiments": len(chosen), "repair": config.repair,
        "repaired_days": {key: sum(run.days for run in runs)
                          for key, runs in experiments.repaired.items()},
        "weather_conversions": {name: text for name, (_, _, text) in CONVERSIONS.items()},
        "weather_left_out": list(LEFT_OUT),
        "pooled": summary,
        "own_parameters_minus_anchor_rmse_t_ha_max": float((own - anchor).abs().max()),
        "per_experiment": per_experiment,
    }
    with staged_outputs() as out:
        write_json(metrics, out.path(catalog.VALIDATION_METRICS))
        frame = pd.concat(series, ignore_index=True)
        write_csv(out.path(catalog.VALIDATION_SERIES),
                  {name: frame[name].tolist() for name in frame.columns})


if __name__ == "__main__":
    run(main)
