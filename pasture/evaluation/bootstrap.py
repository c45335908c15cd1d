"""Confidence intervals and paired tests over forecasts.

Forecasts from nearby origins share most of their days and their errors, so forecasts are not
independent: resampling them one by one would make intervals too narrow. The moving-block
bootstrap resamples runs of `block` consecutive forecasts, within each test year (the blocks
never join two years, and every year keeps its number of forecasts), so both the dependence
within a season and the year mix are kept.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

#: Central interval of every reported bootstrap range.
CONFIDENCE = 0.9


def block_resamples(groups: np.ndarray, block: int, draws: int,
                    rng: np.random.Generator) -> np.ndarray:
    """(draws, n) indices into n forecasts in time order; `groups` labels each forecast's year.
    Each draw fills every group with blocks of `block` consecutive forecasts of that group."""
    groups = np.asarray(groups)
    if block < 1 or draws < 1:
        raise ValueError(f"block and draws must be >= 1, got {block} and {draws}")
    columns = []
    for label in dict.fromkeys(groups.tolist()):
        members = np.flatnonzero(groups == label)
        size = len(members)
        length = min(block, size)
        blocks = -(-size // length)
        starts = rng.integers(0, size - length + 1, size=(draws, blocks))
        picks = (starts[:, :, None] + np.arange(length)[None, None, :]).reshape(draws, -1)
        columns.append(members[picks[:, :size]])
    return np.concatenate(columns, axis=1)


def interval(values: np.ndarray) -> list[float]:
    """The central `CONFIDENCE` range of bootstrap values."""
    tail = (1.0 - CONFIDENCE) / 2
    low, high = np.quantile(values, [tail, 1.0 - tail])
    return [float(low), float(high)]


def paired_p_value(differences: np.ndarray) -> float:
    """Two-sided bootstrap p-value that a mean difference is zero, from its bootstrap means:
    twice the share on the far side of zero, at least one draw's worth."""
    differences = np.asarray(differences, np.float64)
    below = np.mean(differences <= 0.0)
    above = np.mean(differences >= 0.0)
    return float(min(1.0, max(2.0 * min(below, above), 1.0 / len(differences))))


def resampled(statistic: Callable[[np.ndarray], float], indices: np.ndarray) -> np.ndarray:
    """`statistic(draw)` for every row of `indices`."""
    return np.array([statistic(row) for row in indices])


def pooled_rmse(totals: Mapping[str, np.ndarray]) -> Callable[[np.ndarray], float]:
    """RMSE over the chosen forecasts, from per-forecast squared-error sums and counts."""
    squared, count = np.asarray(totals["squared"]), np.asarray(totals["count"])
    return lambda chosen: float(np.sqrt(squared[chosen].sum() / count[chosen].sum()))


def pooled_share(totals: Mapping[str, np.ndarray], hits: str) -> Callable[[np.ndarray], float]:
    """Share of hits over the chosen forecasts' pixels (a coverage)."""
    hit, count = np.asarray(totals[hits]), np.asarray(totals["count"])
    return lambda chosen: float(hit[chosen].sum() / count[chosen].sum())


def headline_intervals(totals: Mapping[str, Mapping[str, np.ndarray]], years: np.ndarray,
                       model: str, baselines: list[str], references: list[str], block: int,
                       draws: int, rng: np.random.Generator) -> dict[str, object]:
    """`model`'s RMSE, skill (1 - its RMSE over the best of `baselines`, that baseline fixed by
    the point estimate) and 90% coverage (also each year's, whose range says how far a year's
    coverage may stray by chance: its forecasts' errors come in weather episodes), each with
    its bootstrap range, and the paired bootstrap p-value of its mean squared error against the
    best baseline and each of `references` (per-forecast totals of every forecaster, `years`
    per forecast)."""
    indices = block_resamples(years, block, draws, rng)
    everything = np.arange(len(years))
    rmse = {name: pooled_rmse(totals[name]) for name in [model, *baselines, *references]}
    best = min(baselines, key=lambda name: rmse[name](everything))

    def skill(chosen: np.ndarray) -> float:
        return 1.0 - rmse[model](chosen) / rmse[best](chosen)

    def mse_gap(other: str) -> Callable[[np.ndarray], float]:
        mine, theirs = totals[model], totals[other]
        gap = (np.asarray(mine["squared"]) / np.asarray(mine["count"])
               - np.asarray(theirs["squared"]) / np.asarray(theirs["count"]))
        return lambda chosen: float(gap[chosen].mean())

    result: dict[str, object] = {
        "model": model, "best_baseline": best,
        "rmse_mm": rmse[model](everything), "rmse_mm_ci": interval(resampled(rmse[model],
                                                                             indices)),
        "skill": skill(everything), "skill_ci": interval(resampled(skill, indices)),
    }
    if "hit_90" in totals[model]:
        coverage = pooled_share(totals[model], "hit_90")
        result |= {"coverage_90": coverage(everything),
                   "coverage_90_ci": interval(resampled(coverage, indices)),
                   "coverage_90_by_year_ci": {
                       str(year): interval(resampled(
                           lambda chosen, year=year: coverage(chosen[years[chosen] == year]),
                           indices)) for year in np.unique(years)}}
    result["p_value"] = {other: paired_p_value(resampled(mse_gap(other), indices))
                         for other in dict.fromkeys([best, *references])}
    return result
