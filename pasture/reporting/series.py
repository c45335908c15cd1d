"""The data of the charts that compare: one long table per question, a row per point and a
`series` column naming the forecaster, model, policy or schedule, so one chart draws every
series of a question together (what `dvc plots` and the report draw)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pasture.intervals import student_interval

#: The column that names a chart's series (the templates colour by it).
SERIES = "series"
#: Variants whose forecast mean is another's (only their spread differs): drawn once.
SAME_MEAN_SUFFIX = "_uncalibrated"


def long_series(frames: Mapping[str, pd.DataFrame], x: str, y: str) -> pd.DataFrame:
    """Each named frame's (x, y) points under its name, names in sorted order (a stable file
    for the same inputs)."""
    parts = [frame[[x, y]].assign(**{SERIES: name}) for name, frame in sorted(frames.items())]
    if not parts:
        return pd.DataFrame(columns=[x, y, SERIES])
    return pd.concat(parts, ignore_index=True)


def distinct_means(names: list[str]) -> list[str]:
    """The forecasters whose mean forecasts differ: a calibrated and an uncalibrated spread of
    the same model share their mean, so its lead-time error is drawn once."""
    return [name for name in names if not name.endswith(SAME_MEAN_SUFFIX)]


def mean_with_interval(table: pd.DataFrame, by: str, x: str, y: str) -> pd.DataFrame:
    """The mean of `y` per (`by`, `x`) with its 95% Student t interval over the rows (the
    trials) in `low` and `high`; `by` becomes the series."""
    rows = []
    for (name, at), group in table.groupby([by, x], sort=True):
        values = group[y].to_numpy(np.float64)
        mean, (low, high) = student_interval(values)
        rows.append({x: at, y: mean, "low": low if np.isfinite(low) else mean,
                     "high": high if np.isfinite(high) else mean, SERIES: name,
                     "n": len(values)})
    return pd.DataFrame(rows, columns=[x, y, "low", "high", SERIES, "n"])
