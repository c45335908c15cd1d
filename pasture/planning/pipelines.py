"""The paper's second comparison, as a factorial: forecaster {dl, gp} x placement, each plan
measured on the truth and followed by its own forecaster's update, then the frames after the
horizon forecast and scored.

A trial is the plan stage's trial (`trials.TrialDraw`): the same origin, budget, team, truth,
DL forecast and measurement-noise stream, so `dl` rows with the plan stage's policies equal its
numbers. The `gp` forecaster conditions on random pixels of the alpha input maps (the paper's
set-up), plans on its own posterior mean and spread, and updates exactly: the posterior given
the training pixels and the measurements (each with its robot's noise) predicts the horizon
and the frames after it. `mutual_information` plans on the GP prior alone (where the forecast
is uncertain does not enter MI), so its plan is made once per trial and flown by both.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from pasture.gp.forecast import GPForecaster
from pasture.planning.objectives import Objective
from pasture.registry import get_policy
from pasture.planning.problem import Budget, Instance, Plan
from pasture.planning.trials import (
    Trial,
    TrialDraw,
    TrialSettings,
    deployment_outcome,
    horizon_forecast,
    random_team,
)
from pasture.planning.update import simulate_measurements
from pasture.evaluation.forecasts import World, forecast_from_inputs

FORECASTERS = ("dl", "gp")
NO_DEPLOYMENT = "no_deployment"


@dataclass(frozen=True)
class PipelineSettings:
    trial: TrialSettings                  # the plan stage's forecast, team, update and leads
    placements: tuple[str, ...]           # policy names
    objectives: Mapping[str, Objective]   # by objective name, mutual_information included
    gp: GPForecaster
    climatology_mm: np.ndarray


@dataclass(frozen=True)
class PipelineResult:
    rows: list[dict[str, object]]         # one per forecaster and placement (and none)
    error_maps: dict[str, np.ndarray]     # per "<forecaster>+<placement>"
    plans: dict[str, Plan] | None = None
    horizon: dict[str, tuple[np.ndarray, np.ndarray]] | None = None   # mean, std per forecaster


def combination(forecaster: str, placement: str) -> str:
    return f"{forecaster}+{placement}"


def pipeline_trial(draw: TrialDraw, world: World, settings: PipelineSettings,
                   keep_maps: bool = False) -> PipelineResult:
    """Every forecaster and placement on trial `draw` (see the module docstring)."""
    alpha, delta = world.encoder.alpha, settings.trial.delta
    leads = settings.trial.leads
    frames, dl_mean, dl_std = horizon_forecast(world, draw.start, delta,
                                               settings.trial.mc_samples,
                                               settings.trial.spread_scale,
                                               torch.Generator().manual_seed(draw.seed))
    robots = random_team(settings.trial.noise_mm, settings.trial.cost,
                         draw.per_day * draw.days, np.random.default_rng(draw.seed))
    budget = Budget(draw.per_day, draw.days)
    horizon_truth = np.asarray(world.heights_mm[frames[alpha:2 * alpha]], np.float64)
    after_truth = np.asarray(world.heights_mm[frames[2 * alpha:2 * alpha + leads]], np.float64)
    dl_trial = Trial(Instance(dl_mean, dl_std**2, robots, budget, world.cell_m), dl_std,
                     horizon_truth, after_truth)
    after_days = world.days_of_year[frames[alpha:3 * alpha]]

    def dl_next(corrected: np.ndarray) -> np.ndarray:
        return forecast_from_inputs(world.module, world.encoder, corrected, after_days, 0, 1,
                                    None, None, world.soil_water_on(int(frames[2 * alpha - 1])))[0]

    gp = settings.gp
    inputs = np.asarray(world.heights_mm[frames[:alpha]], np.float64)
    shape = inputs.shape[1:]
    prior = np.broadcast_to(gp.prior_mean(inputs, world.days_of_year[frames],
                                          settings.climatology_mm), (len(frames), *shape))
    training = gp.training_points(inputs, prior, np.random.default_rng(draw.seed + 3))
    horizon_frames = np.arange(alpha, 2 * alpha)
    after_frames = np.arange(2 * alpha, 2 * alpha + len(after_truth))   # leads <= alpha
    gp_mean, gp_std = gp.predict(gp.posterior(training), horizon_frames, alpha, shape, prior)
    instances = {"dl": dl_trial.instance,
                 "gp": Instance(gp_mean, gp_std**2, robots, budget, world.cell_m)}

    def noise() -> np.random.Generator:
        return np.random.default_rng(draw.seed + 1)

    def gp_outcome(plan: Plan) -> tuple[float, float, np.ndarray]:
        measured = simulate_measurements(plan, horizon_truth, robots,
                                         settings.trial.assimilation.footprint_cells, noise())
        points = [training]
        if len(measured):
            points.append(gp.measurement_points(alpha + measured.day, measured.row,
                                                measured.col, measured.value_mm,
                                                measured.noise_mm, prior, alpha, shape))
        posterior = gp.posterior(*points)
        horizon = gp.predict(posterior, horizon_frames, alpha, shape, prior, variance=False)[0]
        after = gp.predict(posterior, after_frames, alpha, shape, prior, variance=False)[0]
        error = after - after_truth
        return (float(np.sqrt(np.mean(error**2))),
                float(np.sqrt(np.mean((horizon - horizon_truth) ** 2))),
                np.sqrt(np.mean(error**2, axis=0)))

    def outcome(forecaster: str, plan: Plan) -> tuple[float, float, np.ndarray]:
        if forecaster == "gp":
            return gp_outcome(plan)
        result = deployment_outcome(dl_trial, plan, dl_next, settings.trial.assimilation,
                                    noise())
        return result.post_error_mm, result.horizon_error_mm, result.error_map_mm

    rows, error_maps, plans = [], {}, {}
    shared: dict[str, Plan] = {}        # plans that do not depend on the forecast (MI)
    for forecaster in FORECASTERS:
        for placement in (NO_DEPLOYMENT, *settings.placements):
            if placement == NO_DEPLOYMENT:
                plan = Plan.of([])
            elif placement in shared:
                plan = shared[placement]
            else:
                policy = get_policy(placement)
                plan = policy.plan(instances[forecaster], settings.objectives[policy.objective],
                                   np.random.default_rng(draw.seed + 2))
                if policy.objective == "mutual_information":
                    shared[placement] = plan
            post, horizon, error_map = outcome(forecaster, plan)
            key = combination(forecaster, placement)
            rows.append({"trial": draw.index, "start": draw.start, "days": draw.days,
                         "per_day": draw.per_day, "forecaster": forecaster,
                         "placement": placement, "combination": key, "picks": len(plan),
                         "days_used": len(set(plan.day.tolist())), "post_error_mm": post,
                         "horizon_error_mm": horizon})
            error_maps[key], plans[key] = error_map, plan
    if not keep_maps:
        return PipelineResult(rows, error_maps)
    return PipelineResult(rows, error_maps, plans,
                          {"dl": (dl_mean, dl_std), "gp": (gp_mean, gp_std)})
