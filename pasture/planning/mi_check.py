"""The dense reference of mutual-information placement: gains from the full covariance of a
small ground set, and the check that the structured gains of `mutual_information` (and the
greedy plan they give) match it. A module of its own: it runs the greedy, which imports the
objectives, so the objective's module cannot hold it."""

from __future__ import annotations

import numpy as np

from pasture.planning.greedy import greedy
from pasture.planning.mutual_information import MutualInformation
from pasture.planning.problem import Instance, Plan, replay


def dense_gains(covariance: np.ndarray, selected: list[int],
                locations: np.ndarray | None = None) -> np.ndarray:
    """MI gains from a dense covariance at `locations` (default: all), conditioning on A and
    on the complement directly, with no precision identity (O(N^3) a location: the
    reference)."""
    size = len(covariance)
    chosen = np.zeros(size, dtype=bool)
    chosen[list(selected)] = True
    where = np.arange(size) if locations is None else np.asarray(locations, np.int64)
    gains = np.full(len(where), -np.inf)
    a = np.flatnonzero(chosen)
    for i, y in enumerate(where):
        if chosen[y]:
            continue
        given_a = covariance[y, y]
        if len(a):
            given_a -= covariance[y, a] @ np.linalg.solve(covariance[np.ix_(a, a)],
                                                          covariance[a, y])
        rest = np.flatnonzero(~chosen)
        rest = rest[rest != y]
        given_rest = covariance[y, y]
        if len(rest):
            given_rest -= covariance[y, rest] @ np.linalg.solve(
                covariance[np.ix_(rest, rest)], covariance[rest, y])
        gains[i] = 0.5 * np.log(given_a / given_rest)
    return gains


def dense_check(objective: MutualInformation, instance: Instance, locations: int,
                rng: np.random.Generator) -> tuple[float, int]:
    """The greedy MI plan of `instance` by structure, and the largest relative difference
    between structured and dense gains at `locations` random cells, before the first pick and
    after the last. Returns (max relative error, picks): the paper's reduced ground sets
    (10 x 10 cells x 15 days) are small enough to check densely."""
    covariance = objective.covariance(instance)
    dense = covariance.dense()
    state = objective.state(instance)
    result = greedy(instance, objective, lazy=True)
    errors = []
    for plan in (Plan.of([]), result.plan):
        replay(state, plan)
        free = np.flatnonzero(~state.chosen)
        where = rng.choice(free, size=min(locations, len(free)), replace=False)
        reference = dense_gains(dense, state.selected, where)
        errors.append(np.max(np.abs(state.gains_at(where) - reference) / np.abs(reference)))
    return float(max(errors)), len(result.plan)
