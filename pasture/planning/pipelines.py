"""The paper's second comparison, as a factorial: forecaster {dl, gp} x placement, each plan
measured on the truth and taken by its own forecaster (`assimilate`), then the frames after
the horizon forecast and scored.

A trial is the plan stage's trial (`trials.TrialDraw`, `trials.draw_trial`): the same origin,
budget, team, truth, forecast seed and measurement-noise stream, so the network's rows with the
plan stage's policies equal its numbers. Any forecaster takes part: the `gp` forecaster
conditions on random pixels of the alpha input maps (the paper's set-up), plans on its own
posterior mean and spread, and updates exactly. `mutual_information` plans on the GP prior
alone (where the forecast is uncertain does not enter MI), so its plan is made once per trial
and flown by every forecaster.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pasture.forecasting.archive import Archive
from pasture.forecasting.interface import AssimilatingForecaster
from pasture.planning.objectives import Objective
from pasture.planning.problem import Plan
from pasture.planning.trials import (
    NO_DEPLOYMENT,
    PERFECT_HORIZON,
    Outcome,
    TrialDraw,
    TrialSettings,
    deployment_outcome,
    draw_trial,
    perfect_horizon_outcome,
)
from pasture.registry import get_policy


@dataclass(frozen=True)
class PipelineSettings:
    trial: TrialSettings                  # the plan stage's forecast, team, update and leads
    placements: tuple[str, ...]           # policy names
    objectives: Mapping[str, Objective]   # by objective name, mutual_information included
    ceiling_for: tuple[str, ...] = ()     # forecasters scored on the perfect horizon too: those
                                          # that forecast from every pixel of their inputs (a
                                          # GP conditions on a sample of them, so the true
                                          # horizon read that way is no ceiling: worse than its
                                          # own posterior with the measurements)


@dataclass(frozen=True)
class PipelineResult:
    rows: list[dict[str, object]]         # one per forecaster and placement (and the two
                                          # references: none and the perfect horizon)
    error_maps: dict[str, np.ndarray]     # per "<forecaster>+<placement>"
    plans: dict[str, Plan] | None = None
    horizon: dict[str, tuple[np.ndarray, np.ndarray]] | None = None   # mean, std per forecaster


def combination(forecaster: str, placement: str) -> str:
    return f"{forecaster}+{placement}"


def _row(draw: TrialDraw, forecaster: str, placement: str, plan: Plan,
         outcome: Outcome) -> dict[str, object]:
    return {"trial": draw.index, "start": draw.start, "days": draw.days,
            "per_day": draw.per_day, "forecaster": forecaster, "placement": placement,
            "combination": combination(forecaster, placement), "picks": len(plan),
            "days_used": len(set(plan.day.tolist())), "post_error_mm": outcome.post_error_mm,
            "horizon_error_mm": outcome.horizon_error_mm}


def pipeline_trial(draw: TrialDraw, forecasters: Mapping[str, AssimilatingForecaster],
                   archive: Archive, settings: PipelineSettings,
                   keep_maps: bool = False) -> PipelineResult:
    """Every forecaster (by name, in order) and placement on trial `draw` (see the module
    docstring)."""
    trials = {name: draw_trial(draw, forecaster, archive, settings.trial)
              for name, forecaster in forecasters.items()}

    def noise() -> np.random.Generator:
        return np.random.default_rng(draw.seed + 1)

    rows, error_maps, plans = [], {}, {}
    shared: dict[str, Plan] = {}        # plans that do not depend on the forecast (MI)
    for forecaster, trial in trials.items():
        if forecaster in settings.ceiling_for:
            perfect = perfect_horizon_outcome(trial, forecasters[forecaster])
            rows.append(_row(draw, forecaster, PERFECT_HORIZON, Plan.of([]), perfect))
            error_maps[combination(forecaster, PERFECT_HORIZON)] = perfect.error_map_mm
        for placement in (NO_DEPLOYMENT, *settings.placements):
            if placement == NO_DEPLOYMENT:
                plan = Plan.of([])
            elif placement in shared:
                plan = shared[placement]
            else:
                policy = get_policy(placement)
                plan = policy.plan(trial.instance, settings.objectives[policy.objective],
                                   np.random.default_rng(draw.seed + 2))
                if policy.objective == "mutual_information":
                    shared[placement] = plan
            outcome = deployment_outcome(trial, plan, forecasters[forecaster],
                                         settings.trial.footprint_cells, noise())
            key = combination(forecaster, placement)
            rows.append(_row(draw, forecaster, placement, plan, outcome))
            error_maps[key], plans[key] = outcome.error_map_mm, plan
    if not keep_maps:
        return PipelineResult(rows, error_maps)
    return PipelineResult(rows, error_maps, plans,
                          {name: (trial.horizon.mean_mm, trial.horizon.std_mm)
                           for name, trial in trials.items()})
