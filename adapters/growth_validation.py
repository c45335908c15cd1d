"""One experiment of the `validate_growth` stage as a job a worker can run: the project's LINGRA
path under each variant and each calibration candidate, the crop ensemble's member years, and
pcse's own run of the file (the anchor), from what the job carries (the checked weather, the
site's weather as given, the file's agromanagement), so a process pool or a Dask cluster needs
no files."""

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
    candidate_setup,
    experiment_setup,
    member_years,
)
from pasture.history.lingra import LingraSetup, simulate_site

ANCHOR = "anchor"


@dataclass(frozen=True)
class ExperimentJob:
    experiment: GrowthExperiment
    weather: pd.DataFrame              # the site's checked weather, every year
    given: pd.DataFrame                # the site's weather as the file gives it
    agromanagement: list
    defaults: LingraSetup
    candidates: tuple[dict[str, float], ...]
    members: tuple[int, ...]           # the crop ensemble's years


@dataclass(frozen=True)
class ExperimentRun:
    """Accumulated biomass (kg/ha by date) of one experiment's every simulation."""

    variants: dict[str, pd.Series]     # `VARIANTS` and the anchor
    candidates: list[pd.Series]        # in the order of the job's candidates
    members: dict[int, pd.Series]      # the defaults on each member year, the experiment's cuts


def experiment_jobs(experiments: ExperimentSet, defaults: LingraSetup,
                    candidates: list[dict[str, float]], members: int) -> list[ExperimentJob]:
    jobs = []
    for experiment in experiments.experiments:
        weather = experiments.weather[experiment.weather]
        years = member_years(weather["year"].unique().tolist(), experiment.year, members)
        jobs.append(ExperimentJob(
            experiment, weather, experiments.as_given[experiment.weather],
            experiments.agromanagement[experiment.name], defaults, tuple(candidates),
            tuple(years)))
    return jobs


def simulate_experiment(job: ExperimentJob) -> ExperimentRun:
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))
    experiment = job.experiment

    def simulated(setup: LingraSetup, year: int) -> pd.Series:
        weather = job.weather[job.weather["year"] == year].reset_index(drop=True)
        try:
            yields = simulate_site(weather, experiment.site, experiment.latitude,
                                   experiment.longitude, setup)
        except ValueError as exc:
            raise InputError(experiment.name, str(exc)) from None
        return accumulated_biomass(yields)

    setups = {variant: experiment_setup(experiment, job.defaults, variant)
              for variant in VARIANTS}
    variants = {ANCHOR: run_as_pcse(experiment, job.given, job.agromanagement)}
    variants |= {variant: simulated(setup, experiment.year) for variant, setup in setups.items()}
    # candidates apply to the generic parameters: a calibration starts from LINGRA's own set
    candidates = [simulated(candidate_setup(setups["generic"], candidate), experiment.year)
                  for candidate in job.candidates]
    members = {year: simulated(setups["defaults"], year) for year in job.members}
    return ExperimentRun(variants, candidates, members)
