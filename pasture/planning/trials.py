"""Monte Carlo trials of deployment policies, the paper's comparison, as pure functions.

A trial draws a forecast origin, a budget (l, l_t) and a team of l_t * l robots; the horizon
(the model's alpha frames after the origin) is forecast with MC dropout and calibrated spread;
every policy plans on that same instance; each plan's measurements are simulated on the true
field, the horizon is corrected by kriging (`update`), and a forecaster predicts the frames
after the horizon from the corrected frames, scored against the truth.

Common random numbers: every plan of a trial meets the same measurement-noise stream and every
policy the same policy stream, so paired differences between policies are theirs, not noise.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from pasture.evaluation.forecasts import World, forecast_from_inputs
from pasture.planning.objectives import Objective
from pasture.planning.policies import Policy
from pasture.registry import get_policy
from pasture.planning.problem import Budget, Instance, Plan, Robots
from pasture.planning.update import krige_update, simulate_measurements

NextForecast = Callable[[np.ndarray], np.ndarray]
"""Corrected horizon frames (alpha, M, N) in mm -> the forecast mean of the frames after it."""


@dataclass(frozen=True)
class Trial:
    """What a trial plans on (the instance) and what it is scored against."""

    instance: Instance
    std_mm: np.ndarray                # the horizon forecast's calibrated spread (alpha, M, N)
    horizon_truth_mm: np.ndarray      # the true horizon frames
    after_truth_mm: np.ndarray        # the true frames after the horizon (leads, M, N)


@dataclass(frozen=True)
class Assimilation:
    """How measurements correct the horizon (`update.krige_update`)."""

    footprint_cells: int
    length_m: float
    tau_days: float


@dataclass(frozen=True)
class Outcome:
    plan: Plan
    post_error_mm: float              # RMSE of the forecast made after the deployment
    horizon_error_mm: float           # RMSE of the corrected horizon
    error_map_mm: np.ndarray          # per-pixel RMSE of the forecast after the deployment


def random_team(noise_mm: tuple[float, float], cost: tuple[float, float], count: int,
                rng: np.random.Generator, picks_per_day: int = 1) -> Robots:
    """`count` robots with noise and cost weight drawn uniformly from the ranges, each
    measuring up to `picks_per_day` picks a day."""
    capacity = None if picks_per_day == 1 else np.full(count, picks_per_day)
    return Robots(rng.uniform(*noise_mm, count), rng.uniform(*cost, count), capacity)


def deployment_outcome(trial: Trial, plan: Plan, forecast_next: NextForecast,
                       assimilation: Assimilation, noise_rng: np.random.Generator) -> Outcome:
    """Measure the plan on the true horizon, correct the forecast, forecast on and score."""
    instance = trial.instance
    measured = simulate_measurements(plan, trial.horizon_truth_mm, instance.robots,
                                     assimilation.footprint_cells, noise_rng)
    corrected = krige_update(instance.mean_mm, trial.std_mm, measured, assimilation.length_m,
                             assimilation.tau_days, instance.cell_m)
    leads = len(trial.after_truth_mm)
    error = forecast_next(corrected)[:leads] - trial.after_truth_mm
    return Outcome(plan, float(np.sqrt(np.mean(error**2))),
                   float(np.sqrt(np.mean((corrected - trial.horizon_truth_mm) ** 2))),
                   np.sqrt(np.mean(error**2, axis=0)))


def run_trial(trial: Trial, forecast_next: NextForecast, policy: Policy, objective: Objective,
              assimilation: Assimilation, policy_rng: np.random.Generator,
              noise_rng: np.random.Generator) -> Outcome:
    """One policy on one trial: plan with `objective`, then measure, correct and score."""
    plan = policy.plan(trial.instance, objective, policy_rng)
    return deployment_outcome(trial, plan, forecast_next, assimilation, noise_rng)


@dataclass(frozen=True)
class TrialDraw:
    """The random choices of one trial."""

    index: int
    start: int            # first input frame of the forecast
    days: int             # l
    per_day: int          # l_t
    seed: int


def draw_trials(count: int, starts: np.ndarray, days: tuple[int, int],
                per_day: list[int], seed: int) -> list[TrialDraw]:
    """`count` trials: an origin among `starts`, l ~ U{days}, l_t among `per_day`."""
    rng = np.random.default_rng(seed)
    low, high = days
    return [TrialDraw(i, int(rng.choice(starts)), int(rng.integers(low, high + 1)),
                      int(rng.choice(per_day)), seed * 1000 + i) for i in range(count)]


@dataclass(frozen=True)
class TrialSettings:
    """Everything but the world that a Monte Carlo trial needs, from the plan params."""

    delta: int
    mc_samples: int
    spread_scale: tuple[float, ...]      # per-lead calibration of the MC dropout spread
    noise_mm: tuple[float, float]
    cost: tuple[float, float]
    policies: tuple[str, ...]
    objectives: Mapping[float, Mapping[str, Objective]]   # per waiting weight w1, by name
    assimilation: Assimilation
    leads: int


def horizon_forecast(world: World, start: int, delta: int, mc_samples: int,
                     spread_scale: tuple[float, ...], generator: torch.Generator,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of a trial (alpha inputs, alpha horizon, alpha after) and the horizon's mean and
    calibrated std (mm)."""
    alpha = world.encoder.alpha
    frames = start + delta * np.arange(3 * alpha)
    mean, std = forecast_from_inputs(world.module, world.encoder,
                                     np.asarray(world.heights_mm[frames[:alpha]], np.float64),
                                     world.days_of_year[frames[:2 * alpha]], mc_samples,
                                     mc_samples, None, generator,
                                     world.soil_water_on(int(frames[alpha - 1])))
    return frames, mean, std * np.asarray(spread_scale)[:, None, None]


@dataclass(frozen=True)
class TrialResult:
    rows: list[dict[str, object]]        # one per policy and w1, plus no deployment
    error_maps: dict[str, np.ndarray]    # per policy (and w1 for `intermittent`)
    plans: dict[str, Plan] | None = None
    mean_mm: np.ndarray | None = None
    std_mm: np.ndarray | None = None


def _key(policy: str, w1: float, depends_on_w1: bool) -> str:
    return f"{policy}@w1={w1:g}" if depends_on_w1 else policy


def monte_carlo_trial(draw: TrialDraw, world: World, settings: TrialSettings,
                      keep_maps: bool = False) -> TrialResult:
    """Every policy of `settings` on the trial `draw`, scored under the paper's objective for
    each w1 (a policy that does not maximise that objective plans once). With `keep_maps`,
    the result also holds the plans and the horizon's mean and std maps (for figures)."""
    alpha = world.encoder.alpha
    frames, mean, std = horizon_forecast(world, draw.start, settings.delta,
                                         settings.mc_samples, settings.spread_scale,
                                         torch.Generator().manual_seed(draw.seed))
    robots = random_team(settings.noise_mm, settings.cost, draw.per_day * draw.days,
                         np.random.default_rng(draw.seed))
    trial = Trial(Instance(mean, std**2, robots, Budget(draw.per_day, draw.days), world.cell_m),
                  std, np.asarray(world.heights_mm[frames[alpha:2 * alpha]], np.float64),
                  np.asarray(world.heights_mm[frames[2 * alpha:2 * alpha + settings.leads]],
                             np.float64))
    after_days = world.days_of_year[frames[alpha:3 * alpha]]

    def forecast_next(corrected: np.ndarray) -> np.ndarray:
        return forecast_from_inputs(world.module, world.encoder, corrected, after_days, 0, 1,
                                    None, None, world.soil_water_on(int(frames[2 * alpha - 1])))[0]

    def noise() -> np.random.Generator:
        return np.random.default_rng(draw.seed + 1)

    none = deployment_outcome(trial, Plan.of([]), forecast_next, settings.assimilation, noise())
    rows: list[dict[str, object]] = [{"policy": "no_deployment", "w1": None,
                                      "post_error_mm": none.post_error_mm,
                                      "horizon_error_mm": none.horizon_error_mm}]
    error_maps, plans = {"no_deployment": none.error_map_mm}, {}
    outcomes: dict[str, Outcome] = {}
    for w1, objectives in settings.objectives.items():
        paper = objectives["paper"]
        for name in settings.policies:
            policy = get_policy(name)
            depends_on_w1 = policy.maximises and policy.objective == "paper"
            key = _key(name, w1, depends_on_w1)
            if depends_on_w1 or name not in outcomes:
                outcomes[name] = run_trial(trial, forecast_next, policy,
                                           objectives[policy.objective], settings.assimilation,
                                           np.random.default_rng(draw.seed + 2), noise())
            outcome = outcomes[name]
            parts = paper.parts(trial.instance, outcome.plan)
            rows.append({"policy": name, "w1": w1,
                         "utility": parts["uncertainty"] - parts["waiting"],
                         "uncertainty": parts["uncertainty"], "waiting": parts["waiting"],
                         "picks": len(outcome.plan),
                         "days_used": len(set(outcome.plan.day.tolist())),
                         "post_error_mm": outcome.post_error_mm,
                         "horizon_error_mm": outcome.horizon_error_mm})
            error_maps[key], plans[key] = outcome.error_map_mm, outcome.plan
    for row in rows:
        row |= {"trial": draw.index, "start": draw.start, "days": draw.days,
                "per_day": draw.per_day}
    if not keep_maps:
        return TrialResult(rows, error_maps)
    return TrialResult(rows, error_maps, plans, mean, std)
