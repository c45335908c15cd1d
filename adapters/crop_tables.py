"""The crop_ensemble and height stages' tables read as the crop ensemble at every heightmap
frame (`FrameEnsemble`): what `evaluate` scores as a forecaster and the season's growth
trigger reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pasture.errors import InputError
from pasture.forecasting.crop_ensemble import FrameEnsemble


def open_frame_ensemble(index: pd.DataFrame, ensemble: Path, history: Path) -> FrameEnsemble:
    """The crop ensemble (`ensemble`, the crop_ensemble stage's table) and the growth model's
    height (`history`, the height stage's) at every frame of `index` (its site and date);
    only the rows of its dates are read (a season's frames are a small part of the table)."""
    dates = pd.to_datetime(index["date"])
    within = [("date", ">=", dates.min()), ("date", "<=", dates.max())]
    table = pd.read_parquet(ensemble, filters=within)
    heights = pd.read_parquet(history, columns=["site", "date", "height_mm"], filters=within)
    keys = pd.MultiIndex.from_arrays([index["site"].astype(str), dates])
    leads = int(table["lead"].max())
    wide = table.assign(site=table["site"].astype(str)).pivot_table(
        index=["site", "date"], columns="lead", values=["mean_mm", "std_mm"])
    wide = wide.reindex(keys)
    origin = heights.assign(site=heights["site"].astype(str)).set_index(
        ["site", "date"])["height_mm"].reindex(keys).to_numpy()
    mean = wide["mean_mm"].to_numpy()
    if np.isnan(origin).any() or mean.shape[1] != leads:
        raise InputError(str(ensemble), "the crop ensemble does not cover every heightmap "
                         "frame: run the crop_ensemble stage on the same history")
    return FrameEnsemble(mean, wide["std_mm"].to_numpy(), origin)
