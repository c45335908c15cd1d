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
from pasture.intervals import student_interval

VARIANTS = ("own_parameters", "generic", "defaults")
"""How an experiment is simulated by the project's LINGRA path, always on its own weather, cut
dates, production level and soil (the soil is the field's, not a default to judge): with the
experiment's own parameters and residual; with LINGRA's generic RyeGrass parameters and the
residual the pipeline used before calibration (`GENERIC_RESIDUAL_KG_HA`); with the pipeline's
defaults (`growth.lingra`: crop overrides and mowing residual)."""
GENERIC_RESIDUAL_KG_HA = 1700.0
"""The mowing residual the pipeline defaulted to before its calibration on these experiments:
as green leaf, LAI 4.25, above LINGRA's LAIcrit of 4, so regrowth after a cut was suppressed."""
SOIL_TEMPERATURE_RAMP = 5.0
"""A candidate's soil-temperature reduction of light-use efficiency rises from 0 at TempBase to
1 at TempBase + 5 degC, as in the FAO experiments' own parameter sets (3 -> 8 degC)."""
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
    level (irrigation is its treatment), cut dates, elevation, soil and site always; crop
    parameters and residual as the variant says."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; known: {VARIANTS}")
    residuals = {residual for _, residual in experiment.cuts}
    if len(residuals) > 1:
        raise ValueError(f"experiment {experiment.name}: cuts to different residuals "
                         f"{sorted(residuals)}; one residual per season is supported")
    own_crop, soil, site = split_parameters(experiment.parameters)
    residual, crop = {
        "own_parameters": (residuals.pop() if residuals else defaults.management.residual_kg_ha,
                           own_crop),
        "generic": (GENERIC_RESIDUAL_KG_HA, {}),
        "defaults": (defaults.management.residual_kg_ha, defaults.crop),
    }[variant]
    management = Management(
        mowing_dates=tuple((day.month, day.day) for day, _ in experiment.cuts),
        residual_kg_ha=residual, nitrogen_dates=(), nitrogen_kg_ha=0.0, nitrogen_recovery=0.0)
    co2 = float(crop.get("CO2A", defaults.co2_ppm))
    return replace(defaults, production_level=experiment.production_level,
                   management=management, elevation_m=experiment.elevation_m, crop=dict(crop),
                   soil=soil, site=site, co2_ppm=co2, farm=None)


def candidate_setup(setup: LingraSetup, candidate: dict[str, float]) -> LingraSetup:
    """`setup` with a calibration candidate applied: `residual_kg_ha` is the mowing residual,
    every other name a crop parameter; a TempBase moves the soil-temperature reduction with it
    (`SOIL_TEMPERATURE_RAMP`)."""
    values = dict(candidate)
    residual = values.pop("residual_kg_ha", setup.management.residual_kg_ha)
    unknown = sorted(set(values) - set(DEFAULT_CROP))
    if unknown:
        raise ValueError(f"calibration candidates name {unknown}: not LINGRA crop parameters")
    crop = {**setup.crop, **values}
    if "TempBase" in values:
        base = values["TempBase"]
        crop["LUEreductionSoilTempTB"] = [-20.0, 0.0, base, 0.0,
                                          base + SOIL_TEMPERATURE_RAMP, 1.0, 40.0, 1.0]
    return replace(setup, crop=crop,
                   management=replace(setup.management, residual_kg_ha=float(residual)))


def follows_candidate(setup: LingraSetup, candidate: dict[str, float]) -> bool:
    """Whether `setup`'s crop overrides and mowing residual are what `candidate_setup` makes of
    the candidate on LINGRA's generic parameters: a pipeline's defaults checked against the
    calibration's choice."""
    fitted = candidate_setup(replace(setup, crop={}), candidate)
    return (fitted.management.residual_kg_ha == setup.management.residual_kg_ha
            and all(setup.crop.get(name) == value for name, value in fitted.crop.items()))


def climatology_record(experiment: GrowthExperiment,
                       experiments: list[GrowthExperiment]) -> list[GrowthExperiment]:
    """The farm's own record climatology averages for `experiment`: the site's other years of
    the same treatment (the same year's other treatment saw the same weather)."""
    return [other for other in experiments if other.site == experiment.site
            and other.year != experiment.year
            and other.experiment_type == experiment.experiment_type]


def accumulated_biomass(yields: pd.DataFrame) -> pd.Series:
    """Standing green leaf plus everything harvested since 1 January, by date (kg/ha)."""
    harvested = yields.groupby(yields["date"].dt.year)["harvested_kg_ha"].cumsum()
    return pd.Series((yields["green_dm_kg_ha"] + harvested).to_numpy(),
                     index=pd.DatetimeIndex(yields["date"]), name="accumulated_kg_ha")


SCORES = ("rmse_t_ha", "bias_t_ha", "season_total_error_pct", "growth_rate_rmse_kg_ha_day")
"""What `score` measures of a simulation (beside the count of observations)."""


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


FORECASTERS = ("crop_ensemble", "climatology")
"""How accumulated biomass is forecast from an observation on a real experiment: the crop
ensemble adds the growth each member year made over the lead's calendar days (each member the
experiment's cuts on another year of the site's weather); climatology adds the growth the site's
experiments of other years measured over those days (the farm's own record of a typical
season)."""


def member_years(available: list[int], year: int, count: int) -> list[int]:
    """The `count` years of the site's weather nearest the experiment's, its own left out (a
    tie goes to the earlier year): the crop ensemble's members."""
    others = sorted((abs(other - year), other) for other in set(available) if other != year)
    return sorted(other for _, other in others[:count])


def _by_day_of_year(days: pd.DatetimeIndex, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A curve by day of its first year, its gaps left out (pcse's own run ends on 1 January
    of the next year and leaves days without a crop empty)."""
    values = np.asarray(values, np.float64)
    keep = np.isfinite(values) & (days.year == days.year[0])
    return days[keep].day_of_year.to_numpy(np.float64), values[keep]


def _growth_between(curve: tuple[np.ndarray, np.ndarray], start: np.ndarray,
                    end: np.ndarray) -> np.ndarray:
    """The curve's rise from day `start` to day `end` (NaN where either is outside it)."""
    doy, values = curve
    inside = (start >= doy[0]) & (end <= doy[-1])
    rise = np.interp(end, doy, values) - np.interp(start, doy, values)
    return np.where(inside, rise, np.nan)


def _mean_where_given(curves: list[np.ndarray], size: int) -> np.ndarray:
    """The mean over the curves that have a value (NaN where none has)."""
    if not curves:
        return np.full(size, np.nan)
    stacked = np.array(curves)
    given = np.isfinite(stacked).sum(axis=0)
    total = np.where(np.isfinite(stacked), stacked, 0.0).sum(axis=0)
    return np.where(given > 0, total / np.maximum(given, 1), np.nan)


def real_sequence_forecasts(experiment: GrowthExperiment, members: dict[int, pd.Series],
                            others: list[GrowthExperiment], leads_days: tuple[int, ...],
                            references: dict[str, pd.Series] | None = None) -> pd.DataFrame:
    """From each observation, the accumulated biomass `lead` days on by each of `FORECASTERS`
    beside the observation then; only origins and leads where both forecasters have a value
    and the experiment an observation. `members`: accumulated biomass by date of each member
    year (kg/ha); `others`: the experiments climatology averages (the site's other years);
    `references`: simulations of the experiment's own year (its real weather, which no
    forecast knows), whose growth is added the same way: the most a better weather forecast
    could bring the ensemble."""
    days = pd.DatetimeIndex(experiment.observed["date"])
    observed = pd.Series(experiment.observed["accumulated_kg_ha"].to_numpy(np.float64),
                         index=days)
    ensemble = [_by_day_of_year(pd.DatetimeIndex(series.index), series.to_numpy())
                for series in members.values()]
    climate = [_by_day_of_year(pd.DatetimeIndex(other.observed["date"]),
                               other.observed["accumulated_kg_ha"].to_numpy())
               for other in others]
    known = {name: _by_day_of_year(pd.DatetimeIndex(series.index), series.to_numpy())
             for name, series in (references or {}).items()}
    rows = []
    for lead in leads_days:
        targets = days + pd.Timedelta(days=lead)
        present = targets.isin(days)
        origins, targets = days[present], targets[present]
        start = origins.day_of_year.to_numpy(np.float64)
        end = start + lead
        growth = {
            "crop_ensemble": np.mean([_growth_between(c, start, end) for c in ensemble], axis=0)
            if ensemble else np.full(len(start), np.nan),
            "climatology": _mean_where_given([_growth_between(c, start, end) for c in climate],
                                             len(start)),
        } | {name: _growth_between(curve, start, end) for name, curve in known.items()}
        frame = pd.DataFrame({
            "origin": origins, "lead_days": lead,
            "observed_kg_ha": observed.reindex(targets).to_numpy(),
            **{name: observed.reindex(origins).to_numpy() + rise
               for name, rise in growth.items()},
        })
        rows.append(frame.dropna())
    return pd.concat(rows, ignore_index=True)


def forecast_skill(forecasts: pd.DataFrame) -> dict[str, object]:
    """Per lead: each forecaster's RMSE (kg DM/ha) over every origin, the ensemble's skill
    against climatology (1 - RMSE ratio), and the per-experiment RMSE difference paired by
    experiment (ensemble minus climatology, negative: the ensemble better) with its 95%
    interval; the RMSE of any reference column beside them. `forecasts`:
    `real_sequence_forecasts` rows with `experiment`."""
    summary = {}
    given = ("origin", "lead_days", "observed_kg_ha", "experiment", "site")
    names = [*FORECASTERS, *(name for name in forecasts.columns
                             if name not in (*given, *FORECASTERS))]
    for lead, rows in forecasts.groupby("lead_days"):
        errors = {name: rows[name] - rows["observed_kg_ha"] for name in names}
        rmse = {name: float(np.sqrt(np.mean(error ** 2))) for name, error in errors.items()}
        per_experiment = pd.DataFrame(
            {name: (error ** 2).groupby(rows["experiment"]).mean() ** 0.5
             for name, error in errors.items()})
        difference = (per_experiment["crop_ensemble"] - per_experiment["climatology"]).to_numpy()
        mean, interval = student_interval(difference)
        summary[str(lead)] = {
            **{f"{name}_rmse_kg_ha": value for name, value in rmse.items()},
            "skill": 1.0 - rmse["crop_ensemble"] / rmse["climatology"],
            "forecasts": int(len(rows)),
            "paired_by_experiment": {
                "mean_rmse_difference_kg_ha": mean, "ci_95_kg_ha": interval,
                "ensemble_better": int((difference < 0).sum()),
                "experiments": int(len(difference))},
        }
    return summary
