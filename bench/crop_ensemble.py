"""Crop-model ensemble cost: the growth-rate ensemble of every origin day against re-running
LINGRA for each origin and member (the naive way), in one process.

Prints (1) pcse's LINGRA speed in simulated days per second on the project's weather,
(2) the seconds the ensemble takes for every day of every year as origin, every training
year as member and the longest horizon of `sequences`, with its members weighted by soil
water (`crop_ensemble.soil_water_bandwidth`, as the stage runs it) and with equal weights,
and (3) the seconds the naive way would
take (each origin and member simulated from 1 January to the horizon's end, at the measured
speed), with the ratio, and (4) what the prior adds to a training batch: encoding 64 windows
of 15 frames with `crop_ensemble` conditioning against `climatology`, milliseconds a batch at
the longest stride. Needs `data/interim/yield.parquet` and `data/interim/weather.parquet`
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
from adapters.settings.height import build_height_relation
from adapters.settings.growth import build_lingra_setup
from pasture.history.ensemble import GrowthYears, crop_prior
from pasture.history.lingra import simulate_site
from pasture.days import calendar_days
from pasture.prediction.sequences import FeatureEncoder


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
    setup = build_lingra_setup(params.growth.lingra)
    sample = site_weather[site_weather["year"].isin(first_years)].reset_index(drop=True)
    started = time.perf_counter()
    simulate_site(sample, site, facts["latitude"], float(facts["longitude"] or "nan"), setup)
    days_per_second = len(sample) / (time.perf_counter() - started)

    site_yields = yields[yields["site"] == site]
    leads = params.sequences.alpha * max(params.sequences.deltas)
    config = params.height
    relation = build_height_relation(config)
    bandwidth = params.crop_ensemble.soil_water_bandwidth
    seconds = {}
    for name, width in (("weighted", bandwidth), ("equal", None)):
        started = time.perf_counter()
        growth = GrowthYears.from_yields(site_yields)
        years = pd.to_datetime(site_yields["date"]).dt.year.to_numpy()
        members = growth.years[: -(params.height.split.validation_years
                                   + params.height.split.test_years)]
        growth.forecast(years, calendar_days(site_yields["date"]), leads,
                        lambda year: members[members != year], relation, width)
        seconds[name] = time.perf_counter() - started
    ensemble_seconds = seconds["weighted"]
    origins = len(site_yields)
    mean_days = float(np.mean(calendar_days(site_yields["date"]))) + leads
    naive_seconds = origins * (len(members) - 1) * mean_days / days_per_second
    print(f"LINGRA: {days_per_second:.0f} simulated days per second")
    print(f"ensemble: {origins} origins x {len(members) - 1} members x {leads} leads in "
          f"{ensemble_seconds:.2f} s weighted by soil water (bandwidth {bandwidth}), "
          f"{seconds['equal']:.2f} s with equal weights")
    print(f"naive (LINGRA from 1 January per origin and member): {naive_seconds:,.0f} s "
          f"(x{naive_seconds / ensemble_seconds:,.0f} the ensemble's time)")
    alpha, delta = params.sequences.alpha, max(params.sequences.deltas)
    prior = crop_prior([growth], members.tolist(), alpha * delta, relation, bandwidth)
    climatology = tuple(float(h) for h in relation(np.full(365, 2500.0)))
    rng = np.random.default_rng(0)
    windows = 60.0 + 40.0 * rng.random((64, alpha, 16, 16))
    days = rng.integers(1, 366 - 2 * alpha * delta, 64)[:, None] + delta * np.arange(2 * alpha)
    per_batch = {}
    for condition in ("climatology", "crop_ensemble"):
        encoder = FeatureEncoder(alpha, delta, 80.0, 40.0, climatology, condition,
                                 prior if condition == "crop_ensemble" else None)
        water = rng.uniform(0.15, 0.45, 64) if condition == "crop_ensemble" else None
        encoder.encode(windows, days, origin_soil_water=water)   # untimed: imports torch
        started = time.perf_counter()
        for _ in range(50):
            encoder.encode(windows, days, origin_soil_water=water)
        per_batch[condition] = (time.perf_counter() - started) / 50 * 1000
    print(f"training batch encode (64 x {alpha} frames of 16 x 16, delta {delta}, members "
          f"weighted by soil water): "
          f"crop_ensemble {per_batch['crop_ensemble']:.1f} ms, climatology "
          f"{per_batch['climatology']:.1f} ms "
          f"(x{per_batch['crop_ensemble'] / per_batch['climatology']:.2f})")


if __name__ == "__main__":
    main()
