"""The 365-day calendar every stage counts days of year in."""

from __future__ import annotations

import numpy as np
import pandas as pd

DAYS_IN_YEAR = 365


def calendar_days(dates: pd.Series | np.ndarray) -> np.ndarray:
    """Day of a 365-day calendar (1..365): in leap years February 29 shares February 28's day
    and later days move back by one, so fixed-date management (mowing on 15 May) falls on the
    same day every year."""
    stamps = pd.DatetimeIndex(pd.to_datetime(dates))
    day = stamps.day_of_year.to_numpy().astype(np.int64)
    late_in_leap_year = stamps.is_leap_year & (stamps.month > 2)
    return day - late_in_leap_year.astype(np.int64) - (
        stamps.is_leap_year & (stamps.month == 2) & (stamps.day == 29)).astype(np.int64)
