"""Grassland experiments with measured growth, and how a simulation is scored against them.

An experiment is one site-year: its weather, its cuts (date and residual), the accumulated
above-ground biomass measured through the season (harvested material included, so it only
grows) and the model parameters its authors used. The growth model is scored on what the
measurements are: accumulated biomass is the standing green leaf plus everything harvested so
far (pcse's `WeightABG`), not the standing mass.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from pasture.history.lingra import LingraSetup, Management
from pasture.history.lingra_parameters import (
    DEFAULT_CROP,
    DEFAULT_CROP_NITROGEN,
    DEFAULT_SITE,
    DEFAULT_SITE_NITROGEN,
    DEFAULT_SOIL,
    ProductionLevel,
)

VARIANTS = ("own_parameters", "defaults", "defaults_own_residual")
"""How an experiment is simulated by the project's LINGRA path: with the experiment's own
parameters and cuts; with the project's defaults (parameters and mowing residual) on the
experiment's cut dates; with the defaults and the experiment's own residual."""
GROWTH_RATE_WEEKS = 4
"""Growth rates are scored over 4-weekly intervals: week to week, even the model its authors
calibrated errs by about 45 kg DM/ha/day, measurement noise mostly."""


@dataclass(frozen=True)
class GrowthExperiment:
    name: str                                  # the file's stem
    site: str                                  # site code, e.g. UK2
    location: str
    year: int
    latitude: float
    longitude: float
    elevation_m: float
    experiment_type: str                       # e.g. "Irrigated (potential)"
    production_level: ProductionLevel
    cuts: tuple[tuple[dt.date, float], ...]    # (date, residual green mass kg/ha)
    observed: pd.DataFrame                     # date, accumulated_kg_ha
    season_total_kg_ha: float | None
    parameters: dict[str, float | list[float]]
    weather: str                               # key of the site's daily weather table


def split_parameters(parameters: dict[str, float | list[float]]) -> tuple[dict, dict, dict]:
    """A flat LINGRA parameter set as (crop, soil, site); names LINGRA does not read (the FAO
    files' `LAIafterHarvest`) are left out."""
    crop_names = {**DEFAULT_CROP, **DEFAULT_CROP_NITROGEN}
    site_names = {**DEFAULT_SITE, **DEFAULT_SITE_NITROGEN}
    crop = {k: v for k, v in parameters.items() if k in crop_names}
    soil = {k: v for k, v in parameters.items() if k in DEFAULT_SOIL}
    site = {k: v for k, v in parameters.items() if k in site_names}
    return crop, soil, site


def experiment_setup(experiment: GrowthExperiment, defaults: LingraSetup,
                     variant: str) -> LingraSetup:
    """The LINGRA set-up of one experiment under one of `VARIANTS`: the experiment's production
    level (irrigation is its treatment), cut dates and elevation always; parameters and
    residual as the variant says."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {VARIANTS}")
    residuals = {residual for _, residual in experiment.cuts}
    if len(residuals) > 1:
        raise ValueError(f"experiment {experiment.name}: cuts to different residuals "
                         f"{sorted(residuals)}; one residual per season is supported")
    own_residual = residuals.pop() if residuals else defaults.management.residual_kg_ha
    management = Management(
        mowing_dates=tuple((day.month, day.day) for day, _ in experiment.cuts),
        residual_kg_ha=(defaults.management.residual_kg_ha if variant == "defaults"
                        else own_residual),
        nitrogen_dates=(), nitrogen_kg_ha=0.0, nitrogen_recovery=0.0)
    setup = replace(defaults, production_level=experiment.production_level,
                    management=management, elevation_m=experiment.elevation_m)
    if variant != "own_parameters":
        return setup
    crop, soil, site = split_parameters(experiment.parameters)
    return replace(setup, crop=crop, soil=soil, site=site,
                   co2_ppm=float(crop.get("CO2A", defaults.co2_ppm)))


def accumulated_biomass(yields: pd.DataFrame) -> pd.Series:
    """Standing green leaf plus everything harvested since 1 January, by date (kg/ha)."""
    harvested = yields.groupby(yields["date"].dt.year)["harvested_kg_ha"].cumsum()
    return pd.Series((yields["green_dm_kg_ha"] + harvested).to_numpy(),
                     index=pd.DatetimeIndex(yields["date"]), name="accumulated_kg_ha")


def score(simulated: pd.Series, experiment: GrowthExperiment) -> dict[str, float]:
    """Simulated accumulated biomass against the experiment's observations: RMSE and bias
    (simulated minus observed, t/ha), the season total's error (% of the observed total, at the
    last observation) and the RMSE of 4-weekly growth rates (kg DM/ha/day)."""
    observed = experiment.observed
    days = pd.DatetimeIndex(observed["date"])
    missing = days.difference(simulated.index)
    if len(missing):
        raise ValueError(f"experiment {experiment.name}: no simulated day {missing[0].date()}")
    sim = simulated.reindex(days).to_numpy()
    obs = observed["accumulated_kg_ha"].to_numpy(np.float64)
    error = sim - obs
    total = experiment.season_total_kg_ha or float(obs[-1])
    every = slice(None, None, GROWTH_RATE_WEEKS)
    span = np.diff(days[every].to_numpy()).astype("timedelta64[D]").astype(np.float64)
    rate_error = (np.diff(sim[every]) - np.diff(obs[every])) / span
    return {
        "rmse_t_ha": float(np.sqrt(np.mean(error ** 2)) / 1000.0),
        "bias_t_ha": float(np.mean(error) / 1000.0),
        "season_total_error_pct": float(100.0 * (sim[-1] - total) / total),
        "growth_rate_rmse_kg_ha_day": (float(np.sqrt(np.mean(rate_error ** 2)))
                                       if rate_error.size else float("nan")),
        "observations": int(obs.size),
    }


def pooled(scores: pd.DataFrame) -> dict[str, float]:
    """What the scores of a group of experiments say together: medians (RMSE, bias, the season
    total's absolute error, growth-rate RMSE), the RMSE's 90th percentile and the count."""
    return {
        "experiments": int(len(scores)),
        "rmse_t_ha_median": float(scores["rmse_t_ha"].median()),
        "rmse_t_ha_p90": float(scores["rmse_t_ha"].quantile(0.9)),
        "bias_t_ha_median": float(scores["bias_t_ha"].median()),
        "season_total_error_pct_median": float(scores["season_total_error_pct"].abs().median()),
        "growth_rate_rmse_kg_ha_day_median": float(
            scores["growth_rate_rmse_kg_ha_day"].median()),
    }
