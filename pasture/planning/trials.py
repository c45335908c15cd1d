"""Monte Carlo trials of deployment policies, the paper's comparison, as pure functions.

A trial draws a forecast origin, a budget (l, l_t) and a team of l_t * l robots; any
forecaster with an `assimilate` (`pasture.forecasting`) forecasts the horizon (the alpha
frames after the origin) with its spread; every policy plans on that same instance; each
plan's measurements are simulated on the true field, the forecaster takes them (a network:
kriging of the horizon, then its forecast from the corrected frames; a GP: its exact
posterior) and its corrected horizon and the frames after it are scored against the truth.

Common random numbers: every plan of a trial meets the same measurement-noise stream and every
policy the same policy stream, so paired differences between policies are theirs, not noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pasture.forecasting.archive import Archive
from pasture.forecasting.interface import AssimilatingForecaster, Forecast, Inputs
from pasture.planning.objectives import Objective
from pasture.planning.policies import Policy
from pasture.planning.problem import Budget, Instance, Plan, Robots
from pasture.planning.update import simulate_measurements
from pasture.registry import get_policy

NO_DEPLOYMENT = "no_deployment"
PERFECT_HORIZON = "perfect_horizon"      # the ceiling: the horizon known exactly


@dataclass(frozen=True)
class Trial:
    """What a trial plans on (the instance, from the horizon forecast) and what it is scored
    against; `inputs` cover the inputs, the horizon and the alpha frames after."""

    instance: Instance
    inputs: Inputs
    horizon: Forecast                 # the forecast's mean and (calibrated) spread
    horizon_truth_mm: np.ndarray      # the true horizon frames
    after_truth_mm: np.ndarray        # the true frames after the horizon (leads, M, N)
    seed: int                         # the forecast's, which its assimilation reuses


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


def deployment_outcome(trial: Trial, plan: Plan, forecaster: AssimilatingForecaster,
                       footprint_cells: int, noise_rng: np.random.Generator) -> Outcome:
    """Measure the plan on the true horizon, let the forecaster take the measurements, and
    score its corrected horizon and its forecast after."""
    measured = simulate_measurements(plan, trial.horizon_truth_mm, trial.instance.robots,
                                     footprint_cells, noise_rng)
    result = forecaster.assimilate(trial.inputs, trial.horizon, measured,
                                   len(trial.after_truth_mm), trial.seed)
    error = result.after_mm - trial.after_truth_mm
    return Outcome(plan, float(np.sqrt(np.mean(error**2))),
                   float(np.sqrt(np.mean((result.horizon_mm - trial.horizon_truth_mm) ** 2))),
                   np.sqrt(np.mean(error**2, axis=0)))


def perfect_horizon_outcome(trial: Trial, forecaster: AssimilatingForecaster) -> Outcome:
    """The ceiling of any deployment: the horizon known exactly (every pixel, no noise) and the
    forecaster's deterministic forecast of the frames after it from there. What a plan buys is
    measured against the span from no deployment to this."""
    alpha, inputs = trial.inputs.alpha, trial.inputs
    water = None if inputs.soil_water is None else np.asarray(inputs.soil_water)[alpha:]
    after = forecaster.forecast(Inputs(trial.horizon_truth_mm,
                                       inputs.days_of_year[alpha:3 * alpha], inputs.cell_m,
                                       water), 0, trial.seed).mean_mm[:len(trial.after_truth_mm)]
    error = after - trial.after_truth_mm
    return Outcome(Plan.of([]), float(np.sqrt(np.mean(error**2))), 0.0,
                   np.sqrt(np.mean(error**2, axis=0)))


def run_trial(trial: Trial, forecaster: AssimilatingForecaster, policy: Policy,
              objective: Objective, footprint_cells: int, policy_rng: np.random.Generator,
              noise_rng: np.random.Generator) -> Outcome:
    """One policy on one trial: plan with `objective`, then measure, correct and score."""
    plan = policy.plan(trial.instance, objective, policy_rng)
    return deployment_outcome(trial, plan, forecaster, footprint_cells, noise_rng)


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
    """Everything but the forecaster and the archive that a Monte Carlo trial needs."""

    alpha: int
    delta: int
    mc_samples: int
    noise_mm: tuple[float, float]
    cost: tuple[float, float]
    policies: tuple[str, ...]
    objectives: Mapping[float, Mapping[str, Objective]]   # per waiting weight w1, by name
    footprint_cells: int                  # what a measurement reads around its cell
    leads: int


def draw_trial(draw: TrialDraw, forecaster: AssimilatingForecaster, archive: Archive,
               settings: TrialSettings) -> Trial:
    """The trial's horizon forecast (seeded by the draw), its team and its truth."""
    alpha = settings.alpha
    inputs = archive.inputs(draw.start, alpha, settings.delta, 3 * alpha)
    horizon = forecaster.forecast(inputs, settings.mc_samples, draw.seed)
    if horizon.std_mm is None:
        raise ValueError("a trial plans on the forecast's spread: the forecaster gave none")
    robots = random_team(settings.noise_mm, settings.cost, draw.per_day * draw.days,
                         np.random.default_rng(draw.seed))
    frames = archive.frames(draw.start, settings.delta, 3 * alpha)
    return Trial(Instance(horizon.mean_mm, horizon.std_mm**2, robots,
                          Budget(draw.per_day, draw.days), archive.cell_m),
                 inputs, horizon, archive.maps(frames[alpha:2 * alpha]),
                 archive.maps(frames[2 * alpha:2 * alpha + settings.leads]), draw.seed)


@dataclass(frozen=True)
class TrialResult:
    rows: list[dict[str, object]]        # one per policy and w1, plus the two references
    error_maps: dict[str, np.ndarray]    # per policy (and w1 for `intermittent`)
    plans: dict[str, Plan] | None = None
    mean_mm: np.ndarray | None = None
    std_mm: np.ndarray | None = None


def _key(policy: str, w1: float, depends_on_w1: bool) -> str:
    return f"{policy}@w1={w1:g}" if depends_on_w1 else policy


def monte_carlo_trial(draw: TrialDraw, forecaster: AssimilatingForecaster, archive: Archive,
                      settings: TrialSettings, keep_maps: bool = False) -> TrialResult:
    """Every policy of `settings` on the trial `draw`, scored under the paper's objective for
    each w1 (a policy that does not maximise that objective plans once). With `keep_maps`,
    the result also holds the plans and the horizon's mean and std maps (for figures)."""
    trial = draw_trial(draw, forecaster, archive, settings)

    def noise() -> np.random.Generator:
        return np.random.default_rng(draw.seed + 1)

    none = deployment_outcome(trial, Plan.of([]), forecaster, settings.footprint_cells, noise())
    perfect = perfect_horizon_outcome(trial, forecaster)
    rows: list[dict[str, object]] = [{"policy": name, "w1": None,
                                      "post_error_mm": outcome.post_error_mm,
                                      "horizon_error_mm": outcome.horizon_error_mm}
                                     for name, outcome in ((NO_DEPLOYMENT, none),
                                                           (PERFECT_HORIZON, perfect))]
    error_maps = {NO_DEPLOYMENT: none.error_map_mm, PERFECT_HORIZON: perfect.error_map_mm}
    plans: dict[str, Plan] = {}
    outcomes: dict[str, Outcome] = {}
    for w1, objectives in settings.objectives.items():
        paper = objectives["paper"]
        for name in settings.policies:
            policy = get_policy(name)
            depends_on_w1 = policy.maximises and policy.objective == "paper"
            key = _key(name, w1, depends_on_w1)
            if depends_on_w1 or name not in outcomes:
                outcomes[name] = run_trial(trial, forecaster, policy,
                                           objectives[policy.objective], settings.footprint_cells,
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
    return TrialResult(rows, error_maps, plans, trial.horizon.mean_mm, trial.horizon.std_mm)
