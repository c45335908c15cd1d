"""The plan stage's Monte Carlo trials as jobs for worker processes: what each trial draws, the
settings it plans with, and the function a worker runs. Shared by the `plan` stage and the
`pasture trials` flow, so both run the very same trials; a job names its model and heightmaps
by folder, so any worker that sees the project's files can run it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from adapters.forecast_jobs import StoredForecaster, worker_forecaster
from adapters.params import Params, PlanParams
from adapters.settings.planning import build_kriging, build_objectives
from adapters.tables import Heightmaps
from pasture.errors import InputError
from pasture.planning.trials import (
    TrialDraw,
    TrialResult,
    TrialSettings,
    draw_trials,
    monte_carlo_trial,
)
from pasture.prediction.sequences import window_starts


def build_trial_settings(section: PlanParams, alpha: int,
                         w1s: list[float] | None = None) -> TrialSettings:
    """The trials' settings, scored for each of `w1s` (default: every `paper.w1`)."""
    return TrialSettings(
        alpha=alpha, delta=section.delta, mc_samples=section.mc_samples,
        noise_mm=tuple(section.robots.noise_mm), cost=tuple(section.robots.cost),
        policies=tuple(section.policies),
        objectives={w1: build_objectives(section, w1) for w1 in (w1s or section.paper.w1)},
        footprint_cells=section.update.footprint_cells, leads=section.update.leads)


def trial_network(section: PlanParams, model: Path,
                  spread_scale: tuple[float, ...]) -> StoredForecaster:
    """The plan's network as the trials forecast with it: its MC spread calibrated by
    `spread_scale`, and measurements kriged into its horizon (`plan.update`)."""
    return StoredForecaster("network", model, spread_scale=spread_scale,
                            kriging=build_kriging(section.update))


@dataclass(frozen=True)
class TrialJob:
    draw: TrialDraw
    settings: TrialSettings
    forecaster: StoredForecaster
    heightmaps: Path         # a synthesize output folder (catalog.HEIGHTMAPS)
    keep_maps: bool = False


def picks(job: TrialJob) -> int:
    """A trial's plan size, which its cost grows with: the pool starts the largest first."""
    return job.draw.days * job.draw.per_day


def run_job(job: TrialJob) -> TrialResult:
    forecaster, archive = worker_forecaster(job.forecaster, job.heightmaps)
    return monte_carlo_trial(job.draw, forecaster, archive, job.settings, job.keep_maps)


def plan_jobs(params: Params, maps: Heightmaps, model: Path, heightmaps: Path,
              scale: tuple[float, ...]) -> list[TrialJob]:
    """The `plan.trials` trials (the first keeps its maps, for the figures), then the budget
    curve's: `plan.budget_curve.instances` of those origins at each of its deployment days;
    `maps` opened from `heightmaps`, `scale` the model's spread calibration."""
    settings, alpha = params.plan, params.sequences.alpha
    starts = window_starts(maps.index, "test", 3 * alpha, settings.delta)
    if len(starts) == 0:
        raise InputError(str(heightmaps / "index.parquet"), f"the test years hold no "
                         f"run of {3 * alpha} frames at stride {settings.delta} (inputs, "
                         "horizon, after)")
    if max(settings.budget.days[1], *settings.budget_curve.days) > alpha:
        raise InputError("params.yaml", f"plan.budget.days and plan.budget_curve.days must "
                         f"not exceed the horizon of {alpha} days")
    jobs_settings = build_trial_settings(settings, alpha)
    curve_settings = build_trial_settings(settings, alpha, settings.paper.w1[:1])
    network = trial_network(settings, model, scale)
    draws = draw_trials(settings.trials, starts, tuple(settings.budget.days),
                        settings.budget.per_day, settings.seed)
    jobs = [TrialJob(d, jobs_settings, network, heightmaps, keep_maps=d.index == 0)
            for d in draws]
    return jobs + [
        TrialJob(TrialDraw(d.index, d.start, days, settings.budget_curve.per_day, d.seed),
                 curve_settings, network, heightmaps)
        for d in draws[:settings.budget_curve.instances] for days in settings.budget_curve.days]
