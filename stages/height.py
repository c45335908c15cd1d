"""Stage `height`: daily dry matter to average sward height, year split, statistics and plots."""

from __future__ import annotations

import pandas as pd

from adapters import catalog
from adapters.figures import height_history_figure
from adapters.params import Params
from adapters.stage import run
from adapters.tables import staged_outputs, write_json, write_parquet
from adapters.settings.height import build_height_relation
from pasture.errors import InputError
from pasture.history.height import (
    day_of_year_statistics,
    height_history,
    season_summary,
    split_years,
)
from pasture.history.sward import sward_summary


def main(params: Params) -> None:
    config = params.height
    yields = pd.read_parquet(catalog.YIELDS)
    relation = build_height_relation(config)
    try:
        split = split_years(
            yields["year"].unique(), config.split.validation_years, config.split.test_years
        )
    except ValueError as exc:
        raise InputError(f"{catalog.YIELDS} with params.yaml height.split", str(exc)) from None
    history = height_history(yields, relation, split)
    stats = day_of_year_statistics(history)
    summary = season_summary(history, config.growing_season_months, config.winter_months)
    years_of = {name: sorted(y for y, s in split.items() if s == name)
                for name in ("train", "validation", "test")}
    metrics = {
        "sites": sorted(history["site"].unique().tolist()),
        "years": [int(history["year"].min()), int(history["year"].max())],
        "n_days": int(history["date"].nunique()),
        "relation": config.relation,
        "split": years_of,
        **{key: round(value, 3) for key, value in summary.items()},
        **{key: round(value, 1) for key, value in
           sward_summary(yields, relation, config.growing_season_months).items()},
    }
    units = {"green_dm_kg_ha": "kg/ha", "height_mm": "mm"}
    with staged_outputs() as out:
        write_parquet(history, out.path(catalog.HEIGHT_HISTORY), units, {"split": years_of})
        write_parquet(stats, out.path(catalog.HEIGHT_BY_DAY_OF_YEAR),
                      {"mean_mm": "mm", "std_mm": "mm"})
        write_json(metrics, out.path(catalog.HEIGHT_METRICS))
        figures = out.path(catalog.HEIGHT_FIGURES)
        figures.mkdir()
        height_history_figure(history, stats, figures / "history.png")
        stats[["site", "doy", "mean_mm", "std_mm"]].round(3).to_csv(
            out.path(catalog.HEIGHT_SERIES), index=False
        )


if __name__ == "__main__":
    run(main)
