"""Calibrating the growth model's defaults on measured experiments, judged on sites it never saw.

A grid of candidate parameter sets is simulated on every experiment once; a fit is then only a
choice among the candidates, so site-held-out cross-validation costs nothing more: each site's
experiments are scored with the candidate that does best on every other site (the mean of the
experiments' RMSE of accumulated biomass; ties to the earlier candidate). The held-out scores
are the result to report: the all-site choice, the one a pipeline adopts, has seen every site.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import pandas as pd

LOSS = "rmse_t_ha"
"""What a fit minimises (its mean over the training experiments)."""


def candidate_grid(values: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    """Every combination of the values, the first name varying slowest (a fixed order, so a
    tie goes to the same candidate on any machine)."""
    names = list(values)
    return [dict(zip(names, combination, strict=True))
            for combination in itertools.product(*(values[name] for name in names))]


def best_candidate(scores: pd.DataFrame) -> int:
    """The candidate with the lowest mean loss over the experiments of `scores` (columns
    `candidate`, `LOSS`); a tie goes to the lower candidate number."""
    means = scores.groupby("candidate")[LOSS].mean()
    return int(means.index[means.to_numpy().argmin()])


def held_out(scores: pd.DataFrame) -> pd.DataFrame:
    """Each site's experiments under the candidate chosen without that site: the rows of
    `scores` (one per experiment and candidate, with `site`) for the chosen candidates."""
    sites = sorted(scores["site"].unique())
    if len(sites) < 2:
        raise ValueError(f"site-held-out calibration needs two sites or more, got {sites}")
    chosen = []
    for site in sites:
        candidate = best_candidate(scores[scores["site"] != site])
        chosen.append(scores[(scores["site"] == site) & (scores["candidate"] == candidate)])
    return pd.concat(chosen, ignore_index=True)
