"""Stage `crop_ensemble`: the growth model's ensemble forecast of field-mean height from every
day of every year (`pasture.history.ensemble`), for every lead the sequences reach.

Members are the training years (a training year's origins leave its own year out), so a
validation or test forecast uses no held-out weather; they are weighted by their soil water on
the origin day (`crop_ensemble.soil_water_bandwidth`) where the yield table has it. Writes the
ensemble's mean and spread per site, origin and lead, and its field-mean errors against the
shifted climatology on the held-out years (metrics/crop_ensemble.json).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from adapters import catalog
from adapters.params import Params
from adapters.stage import run
from adapters.tables import staged_outputs, write_json, write_parquet
from adapters.settings.height import build_height_relation
from pasture.errors import InputError
from pasture.history.ensemble import GrowthYears
from pasture.days import calendar_days

#: Leads (days) whose errors metrics/crop_ensemble.json reports.
REPORTED_LEADS = (1, 4, 15, 30, 60)


def site_ensemble(growth: GrowthYears, history: pd.DataFrame, leads: int,
                  to_height: Callable[[np.ndarray], np.ndarray],
                  soil_water_bandwidth: float | None) -> pd.DataFrame:
    """Mean and std per origin (every day of one site's history) and lead."""
    split_of = history.groupby("year")["split"].first()
    train = np.array(sorted(split_of.index[split_of == "train"]), dtype=np.int64)
    if len(train) < 2:
        raise InputError(str(catalog.HEIGHT_HISTORY),
                         "the crop ensemble needs at least 2 training years as members")
    years = pd.to_datetime(history["date"]).dt.year.to_numpy()
    days = calendar_days(history["date"])   # February 29 starts from February 28's state
    mean, std = growth.forecast(years, days, leads, lambda year: train[train != year],
                                to_height, soil_water_bandwidth)
    return pd.DataFrame({
        "site": np.repeat(history["site"].to_numpy(), leads),
        "date": np.repeat(pd.to_datetime(history["date"]).to_numpy(), leads),
        "lead": np.tile(np.arange(1, leads + 1, dtype=np.int16), len(history)),
        "mean_mm": mean.reshape(-1),
        "std_mm": std.reshape(-1),
    })


def held_out_errors(ensemble: pd.DataFrame, history: pd.DataFrame) -> dict[str, object]:
    """Field-mean (history) RMSE of the ensemble mean and of the shifted climatology, per
    reported lead, over the validation and test origins."""
    truth = history.set_index(["site", "date"])["height_mm"]
    split = history.set_index(["site", "date"])["split"]
    train = history[history["split"] == "train"]
    climatology = train.groupby(calendar_days(train["date"]))["height_mm"].mean()
    report: dict[str, object] = {}
    for name in ("validation", "test"):
        rows = ensemble[ensemble["lead"].isin(REPORTED_LEADS)]
        keys = pd.MultiIndex.from_arrays([rows["site"], rows["date"]])
        rows = rows[(split.reindex(keys).to_numpy() == name)]
        target = pd.MultiIndex.from_arrays(
            [rows["site"], rows["date"] + pd.to_timedelta(rows["lead"].astype(int), "D")])
        observed = truth.reindex(target).to_numpy()
        origin = truth.reindex(pd.MultiIndex.from_arrays([rows["site"], rows["date"]])
                               ).to_numpy()
        change = (climatology.reindex(calendar_days(target.get_level_values(1))).to_numpy()
                  - climatology.reindex(calendar_days(rows["date"])).to_numpy())
        frame = pd.DataFrame({"lead": rows["lead"].to_numpy(),
                              "crop_ensemble": rows["mean_mm"].to_numpy() - observed,
                              "climatology": origin + change - observed}).dropna()
        rmse = frame.groupby("lead")[["crop_ensemble", "climatology"]].apply(
            lambda errors: np.sqrt(np.square(errors).mean()))
        report[name] = {"lead_days": [int(lead) for lead in rmse.index]} | {
            method: [round(float(value), 3) for value in rmse[method]]
            for method in ("crop_ensemble", "climatology")}
    return report


def main(params: Params) -> None:
    yields = pd.read_parquet(catalog.YIELDS)
    history = pd.read_parquet(catalog.HEIGHT_HISTORY)
    config = params.height
    relation = build_height_relation(config)
    leads = params.sequences.alpha * max(params.sequences.deltas)
    growth = {site: GrowthYears.from_yields(site_yields)
              for site, site_yields in yields.groupby("site", sort=True)}
    bandwidth = params.crop_ensemble.soil_water_bandwidth
    ensemble = pd.concat([site_ensemble(years, history[history["site"] == site], leads, relation,
                                        bandwidth) for site, years in growth.items()],
                         ignore_index=True)
    metrics = {
        "members": int((history.groupby("year")["split"].first() == "train").sum()),
        "weighted_by_soil_water": {site: bool(bandwidth is not None
                                              and np.isfinite(g.soil_water).any())
                                   for site, g in growth.items()},
        "leads": leads,
        "mowing_days": {site: [int(day) for day in g.mowing_days] for site, g in growth.items()},
        "residual_kg_ha": {site: round(g.residual_kg_ha, 1) for site, g in growth.items()},
        "field_mean_rmse_mm": held_out_errors(ensemble, history),
    }
    with staged_outputs() as out:
        write_parquet(ensemble, out.path(catalog.CROP_ENSEMBLE),
                      {"mean_mm": "mm", "std_mm": "mm", "lead": "days"})
        write_json(metrics, out.path(catalog.CROP_ENSEMBLE_METRICS))


if __name__ == "__main__":
    run(main)
