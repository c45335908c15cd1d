"""One experiment of the `validate_growth` stage as a job a worker can run: the project's LINGRA
path under each variant and pcse's own run of the file (the anchor), from what the job carries
(the experiment's year of checked weather, the site's weather as given, the file's
agromanagement), so a process pool or a Dask cluster needs no files."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from adapters.pcse import load_pcse
from adapters.pcse_experiments import ExperimentSet, run_as_pcse
from pasture.errors import InputError
from pasture.history.experiments import (
    VARIANTS,
    GrowthExperiment,
    accumulated_biomass,
    experiment_setup,
)
from pasture.history.lingra import LingraSetup, simulate_site

ANCHOR = "anchor"


@dataclass(frozen=True)
class ExperimentJob:
    experiment: GrowthExperiment
    weather: pd.DataFrame              # the experiment's year, checked (the weather table's)
    given: pd.DataFrame                # the site's weather as the file gives it
    agromanagement: list
    defaults: LingraSetup


def experiment_jobs(experiments: ExperimentSet, defaults: LingraSetup) -> list[ExperimentJob]:
    jobs = []
    for experiment in experiments.experiments:
        weather = experiments.weather[experiment.weather]
        jobs.append(ExperimentJob(
            experiment, weather[weather["year"] == experiment.year].reset_index(drop=True),
            experiments.as_given[experiment.weather],
            experiments.agromanagement[experiment.name], defaults))
    return jobs


def simulate_experiment(job: ExperimentJob) -> dict[str, pd.Series]:
    """Accumulated biomass (kg/ha by date) of the anchor and of every variant."""
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))
    experiment = job.experiment
    simulated = {ANCHOR: run_as_pcse(experiment, job.given, job.agromanagement)}
    for variant in VARIANTS:
        try:
            yields = simulate_site(job.weather, experiment.site, experiment.latitude,
                                   experiment.longitude,
                                   experiment_setup(experiment, job.defaults, variant))
        except ValueError as exc:
            raise InputError(experiment.name, str(exc)) from None
        simulated[variant] = accumulated_biomass(yields)
    return simulated
