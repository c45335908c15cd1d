"""Crop-model ensemble cost: the growth-rate ensemble of every origin day against re-running
LINGRA for each origin and member (the naive way), in one process.

Prints (1) pcse's LINGRA speed in simulated days per second on the project's weather,
(2) the seconds the ensemble takes for every day of every year as origin, every training
year as member and the longest horizon of `sequences`, and (3) the seconds the naive way would
take (each origin and member simulated from 1 January to the horizon's end, at the measured
speed), with the ratio. Needs `data/interim/yield.parquet` and `data/interim/weather.parquet`
(`dvc repro growth`).
Run: `python bench/crop_ensemble.py [--years 2]`.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.params import load_params
from adapters.pcse import load_pcse
from adapters.tables import parquet_metadata
from pasture.history.ensemble import GrowthYears
from pasture.history.lingra import simulate_site
from pasture.prediction.sequences import calendar_days


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--years", type=int, default=2, help="years LINGRA is timed on")
    arguments = parser.parse_args()
    params = load_params()
    yields = pd.read_parquet(catalog.YIELDS)
    weather = pd.read_parquet(catalog.WEATHER)
    site = sorted(yields["site"].unique())[0]
    site_weather = weather[weather["site"] == site]
    first_years = sorted(site_weather["year"].unique())[:arguments.years]
    load_pcse(Path(os.environ["PASTURE_PCSE_HOME"]))
    facts = parquet_metadata(catalog.WEATHER)["sites"][site]
    setup = params.growth.lingra.build_setup()
    sample = site_weather[site_weather["year"].isin(first_years)].reset_index(drop=True)
    started = time.perf_counter()
    simulate_site(sample, site, facts["latitude"], float(facts["longitude"] or "nan"), setup)
    days_per_second = len(sample) / (time.perf_counter() - started)

    site_yields = yields[yields["site"] == site]
    leads = params.sequences.alpha * max(params.sequences.deltas)
    config = params.height
    relation = config.build_relation()
    started = time.perf_counter()
    growth = GrowthYears.from_yields(site_yields)
    years = pd.to_datetime(site_yields["date"]).dt.year.to_numpy()
    members = growth.years[: -(params.height.split.validation_years
                               + params.height.split.test_years)]
    growth.forecast(years, calendar_days(site_yields["date"]), leads,
                    lambda year: members[members != year], relation)
    ensemble_seconds = time.perf_counter() - started
    origins = len(site_yields)
    mean_days = float(np.mean(calendar_days(site_yields["date"]))) + leads
    naive_seconds = origins * (len(members) - 1) * mean_days / days_per_second
    print(f"LINGRA: {days_per_second:.0f} simulated days per second")
    print(f"ensemble: {origins} origins x {len(members) - 1} members x {leads} leads in "
          f"{ensemble_seconds:.2f} s")
    print(f"naive (LINGRA from 1 January per origin and member): {naive_seconds:,.0f} s "
          f"(x{naive_seconds / ensemble_seconds:,.0f} the ensemble's time)")


if __name__ == "__main__":
    main()
