"""One Monte Carlo trial of the `plan` stage, run in a worker process.

A trial draws a forecast origin in the test year, a budget (l, l_t) and a team of l_t * l
robots; forecasts the horizon (the model's alpha frames) with MC dropout, calibrated by the
evaluate stage's spread factors; plans with every policy; simulates each plan's measurements on
the synthesised field, corrects the horizon by kriging, and forecasts `update.leads` further
steps from the corrected frames, scored against the field. The model and the maps are loaded
once per worker process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from pasture.evaluation.forecasts import forecast_from_inputs
from pasture.planning.objectives import PaperObjective, VarianceReduction
from pasture.planning.policies import POLICIES
from pasture.planning.problem import Budget, Instance, Plan, Robots
from pasture.planning.update import krige_update, simulate_measurements
from pasture.prediction.sequences import calendar_days
from stages.io import Heightmaps, open_heightmaps
from stages.models import TrainedModel, load_trained, model_folder
from stages.params import PlanParams

HEIGHTMAPS = Path("data/processed/heightmaps")

# Which objective a policy maximises (intermittent ones) or takes its robot order from.
POLICY_OBJECTIVE = {"intermittent": "paper", "intermittent_submodular": "variance_reduction",
                    "heuristic": "paper", "random": "paper", "lawnmower": "paper"}
POLICY_FUNCTION = {"intermittent_submodular": "intermittent"}


@dataclass(frozen=True)
class TrialSpec:
    index: int
    start: int                     # first input frame of the forecast
    days: int                      # l
    per_day: int                   # l_t
    seed: int
    settings: PlanParams
    spread_scale: tuple[float, ...]
    keep_maps: bool = False        # also return the plans and horizon maps (figures, timing)


@lru_cache(maxsize=1)
def _model(model: str, delta: int) -> TrainedModel:
    torch.set_num_threads(1)
    return load_trained(model_folder(model, delta))


@lru_cache(maxsize=1)
def _maps() -> Heightmaps:
    return open_heightmaps(HEIGHTMAPS)


@lru_cache(maxsize=1)
def _days_of_year() -> np.ndarray:
    return calendar_days(_maps().index["date"])


def random_team(settings: PlanParams, count: int, rng: np.random.Generator) -> Robots:
    """`count` robots with noise and cost drawn uniformly from the params' ranges."""
    return Robots(rng.uniform(*settings.robots.noise_mm, count),
                  rng.uniform(*settings.robots.cost, count))


def cell_size_m(mean_mm: np.ndarray) -> float:
    return float(_maps().grid["extent_x_m"]) / mean_mm.shape[1]


def objectives(settings: PlanParams, w1: float) -> dict[str, object]:
    paper = settings.paper
    return {"paper": PaperObjective(w1, paper.w2, paper.w3, paper.distance_floor_m,
                                    paper.variance_scale_mm),
            "variance_reduction": VarianceReduction(**settings.variance_reduction.model_dump())}


def horizon_forecast(spec: TrialSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of the trial (inputs, horizon, after), the horizon's mean and calibrated std."""
    settings, trained, maps = spec.settings, _model(spec.settings.model, spec.settings.delta), _maps()
    alpha = trained.encoder.alpha
    frames = spec.start + settings.delta * np.arange(3 * alpha)
    days_of_year = _days_of_year()
    torch.manual_seed(spec.seed)
    mean, std = forecast_from_inputs(trained.module, trained.encoder,
                                     np.asarray(maps.heights[frames[:alpha]], np.float64),
                                     days_of_year[frames[:2 * alpha]], settings.mc_samples,
                                     settings.mc_samples, None)
    return frames, mean, std * np.asarray(spec.spread_scale)[:, None, None]


def run_trial(spec: TrialSpec) -> dict[str, object]:
    """Rows (one per policy and w1) of utility, its parts, plan size and post-deployment
    errors, and per-policy maps of the post-deployment RMSE; with `keep_maps`, also the plans
    and the horizon's mean and std maps."""
    settings = spec.settings
    trained, maps = _model(settings.model, settings.delta), _maps()
    alpha, leads = trained.encoder.alpha, settings.update.leads
    frames, mean, std = horizon_forecast(spec)
    days_of_year = _days_of_year()
    horizon_truth = np.asarray(maps.heights[frames[alpha:2 * alpha]], np.float64)
    after_truth = np.asarray(maps.heights[frames[2 * alpha:2 * alpha + leads]], np.float64)
    rng = np.random.default_rng(spec.seed)
    robots = random_team(settings, spec.per_day * spec.days, rng)
    instance = Instance(mean, std**2, robots, Budget(spec.per_day, spec.days),
                        cell_size_m(mean))

    def after_deployment(plan: Plan) -> tuple[float, float, np.ndarray]:
        measured = simulate_measurements(plan, horizon_truth, robots,
                                         settings.update.footprint_cells,
                                         np.random.default_rng(spec.seed + 1))
        corrected = krige_update(mean, std, measured, settings.update.length_m,
                                 settings.update.tau_days, instance.cell_m)
        next_mean, _ = forecast_from_inputs(trained.module, trained.encoder, corrected,
                                            days_of_year[frames[alpha:3 * alpha]], 0, 1, None)
        error = next_mean[:leads] - after_truth
        return (float(np.sqrt(np.mean(error**2))),
                float(np.sqrt(np.mean((corrected - horizon_truth) ** 2))),
                np.sqrt(np.mean(error**2, axis=0)))

    rows, error_maps, plans = [], {}, {}
    none_error, none_horizon, none_map = after_deployment(Plan.of([]))
    rows.append({"policy": "no_deployment", "w1": None, "post_error_mm": none_error,
                 "horizon_error_mm": none_horizon})
    error_maps["no_deployment"] = none_map
    cached: dict[str, tuple] = {}
    for w1 in settings.paper.w1:
        chosen = objectives(settings, w1)
        for policy in settings.policies:
            depends_on_w1 = policy == "intermittent"
            if depends_on_w1 or policy not in cached:
                started = time.perf_counter()
                plan = POLICIES[POLICY_FUNCTION.get(policy, policy)](
                    instance, chosen[POLICY_OBJECTIVE[policy]],
                    np.random.default_rng(spec.seed + 2))
                seconds = time.perf_counter() - started
                post, horizon, error_map = after_deployment(plan)
                cached[policy] = (plan, seconds, post, horizon, error_map)
            plan, seconds, post, horizon, error_map = cached[policy]
            parts = chosen["paper"].parts(instance, plan)
            rows.append({"policy": policy, "w1": w1,
                         "utility": parts["uncertainty"] - parts["waiting"],
                         "uncertainty": parts["uncertainty"], "waiting": parts["waiting"],
                         "picks": len(plan), "days_used": len(set(plan.day.tolist())),
                         "plan_seconds": seconds, "post_error_mm": post,
                         "horizon_error_mm": horizon})
            key = f"{policy}@w1={w1:g}" if depends_on_w1 else policy
            error_maps[key], plans[key] = error_map, plan
    for row in rows:
        row |= {"trial": spec.index, "start": spec.start, "days": spec.days,
                "per_day": spec.per_day}
    result: dict[str, object] = {"rows": rows, "error_maps": error_maps}
    if spec.keep_maps:
        result |= {"plans": plans, "mean": mean, "std": std}
    return result
