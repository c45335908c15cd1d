"""The scoring protocol of the test years, one loop over every forecaster.

Each forecaster is scored on the test origins with its pixel spread, if it has one, and with
its spread calibrated on the validation years where its `Scoring` asks for it (the spread
calibration's field covariates and pattern spread, `pasture.prediction.calibration`). A
network (`mc_dropout`) is also scored with its raw MC dropout spread (`<name>_uncalibrated`),
without it (`<name>_no_ue`, the deterministic pass) and on the sparse origins alone
(`on_gp_origins`), where the dearest forecasters (`sparse`, the GPs) forecast from every
`sparse_every`-th test origin. Then every network's skill and coverage get their block-bootstrap
intervals against the best simple baseline and the references (`headline_intervals`).

Every random draw comes from the design's generator in forecaster order (a sparse forecaster's
figures from their own), so adding a forecaster at the end changes no other's numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pasture.evaluation.bootstrap import headline_intervals
from pasture.evaluation.metrics import MetricAccumulator
from pasture.forecasting.archive import OriginForecast
from pasture.prediction.calibration import (
    FIELD_COVARIATES,
    CalibrationFit,
    SpreadCalibration,
    spread_scales,
    standardised_errors,
)

#: The metrics' key of a network's scores on the sparse forecasters' origins.
SPARSE_ORIGINS = "on_gp_origins"


@dataclass(frozen=True)
class Scoring:
    """How one forecaster is scored."""

    name: str
    has_spread: bool = False           # its forecasts carry a pixel spread
    calibrated: bool = False           # a spread calibrated on the validation years
    mc_dropout: bool = False           # a network: raw, deterministic and sparse-origin scores
    sparse: bool = False               # forecasts from every `sparse_every`-th origin only
    baseline: bool = False             # a simple baseline the networks' skill is measured on


#: How each kind of forecaster (`pasture.registry.FORECASTERS`) is scored.
SCORING_BY_KIND: dict[str, dict[str, bool]] = {
    "network": {"has_spread": True, "calibrated": True, "mc_dropout": True},
    "baseline": {"baseline": True},
    "crop_ensemble": {"calibrated": True},
    "gp": {"has_spread": True, "sparse": True},
}


def scoring(name: str, kind: str) -> Scoring:
    """How the forecaster `name` of `kind` is scored."""
    if kind not in SCORING_BY_KIND:
        raise KeyError(f"forecaster {name!r}: no scoring for kind {kind!r}; known: "
                       f"{', '.join(SCORING_BY_KIND)}")
    return Scoring(name, **SCORING_BY_KIND[kind])


class FigureObserver(Protocol):
    def add(self, forecast: OriginForecast, std: np.ndarray | None, per_forecast: int) -> None:
        ...


Forecasts = Callable[[str, np.ndarray, int, int], Iterable[OriginForecast]]
"""(forecaster name, sequence starts, MC samples, seed) -> its forecasts from those starts."""


@dataclass(frozen=True)
class Design:
    """The origins, samples and calibration settings of one stride's scoring."""

    alpha: int
    delta: int
    test_starts: np.ndarray
    validation_starts: np.ndarray
    origin_year: np.ndarray            # the year of every test origin
    sparse_every: int
    mc_samples: int
    seed: int                          # test forecasts; validation ones seed + 1
    level: float                       # calibration's nominal coverage
    pixels: int                        # calibration pixels per validation forecast
    pattern_mm: np.ndarray             # the field's pattern spread (leads, M, N)
    field_spread: Callable[[int], np.ndarray]   # a start's field covariates (leads, C)
    per_forecast: int                  # figure pixels per forecast
    bootstrap_block: int
    bootstrap_draws: int
    references: tuple[str, ...]        # besides the best baseline, what networks are tested on

    @property
    def sparse_starts(self) -> np.ndarray:
        return self.test_starts[::self.sparse_every]


@dataclass(frozen=True)
class StrideScores:
    scores: dict[str, object]
    figures: dict[str, FigureObserver]
    curves: dict[str, dict]            # PIT and reliability of every forecaster with spread


def calibration_entry(calibration: SpreadCalibration) -> dict[str, list]:
    """A fitted calibration as the metrics list it: `field` per lead holds one coefficient per
    name in `FIELD_COVARIATES`."""
    return calibration.as_dict() | {"field_covariates": list(FIELD_COVARIATES)}


def score_stride(design: Design, scorings: Sequence[Scoring], forecasts: Forecasts,
                 figures: Callable[[np.random.Generator], FigureObserver],
                 rng: np.random.Generator) -> StrideScores:
    """Every forecaster of `scorings`, in order (see the module docstring)."""
    d = design
    year_of = dict(zip(d.test_starts.tolist(), d.origin_year.tolist(), strict=True))
    sparse_origins = set(d.sparse_starts.tolist())
    scores: dict[str, object] = {}
    observers: dict[str, FigureObserver] = {}
    scored: dict[str, MetricAccumulator] = {}
    for scoring in scorings:
        name = scoring.name
        calibration, scales = None, None
        if scoring.calibrated:
            calibration, scales = _calibrate(d, scoring, forecasts, rng)
        starts = d.sparse_starts if scoring.sparse else d.test_starts
        samples = d.mc_samples if scoring.mc_dropout else 0
        main = MetricAccumulator(d.alpha,
                                 with_uncertainty=scoring.calibrated or scoring.has_spread)
        raw = MetricAccumulator(d.alpha, with_uncertainty=True)
        beside_sparse = MetricAccumulator(d.alpha, with_uncertainty=False)
        observers[name] = figures(np.random.default_rng((d.seed, d.delta)) if scoring.sparse
                                  else rng)
        for forecast in forecasts(name, starts, samples, d.seed):
            year = [year_of[forecast.start]]
            std = (calibration.std(forecast.std_mm, d.field_spread(forecast.start))
                   if calibration is not None else forecast.std_mm)
            main.update(forecast.mean_mm[None], forecast.truth_mm[None],
                        None if std is None else std[None], year)
            if scoring.mc_dropout:
                raw.update(forecast.mean_mm[None], forecast.truth_mm[None],
                           forecast.std_mm[None], year)
                if forecast.start in sparse_origins:
                    beside_sparse.update(forecast.mean_mm[None], forecast.truth_mm[None],
                                         labels=year)
            observers[name].add(forecast, std, d.per_forecast)
        scores[name], scored[name] = main.summary(), main
        if calibration is not None:
            scores[name]["calibration"] = calibration_entry(calibration)
        if scoring.sparse:
            scores[name]["n_forecasts"] = int(len(starts))
        if scoring.mc_dropout:
            deterministic = MetricAccumulator(d.alpha, with_uncertainty=False)
            for forecast in forecasts(name, d.test_starts, 0, d.seed):
                deterministic.update(forecast.mean_mm[None], forecast.truth_mm[None],
                                     labels=[year_of[forecast.start]])
            scores[name] |= {"spread_scale": [float(s) for s in scales],
                             SPARSE_ORIGINS: {"by_lead": beside_sparse.summary()["by_lead"],
                                              "n_forecasts": int(len(d.sparse_starts))}}
            scores[f"{name}_uncalibrated"], scored[f"{name}_uncalibrated"] = raw.summary(), raw
            scores[f"{name}_no_ue"] = deterministic.summary()
            scored[f"{name}_no_ue"] = deterministic
    _test_networks(d, scorings, scores, scored)
    curves = {name: accumulator.calibration_curves() for name, accumulator in scored.items()
              if accumulator.with_uncertainty}
    return StrideScores(scores, observers, curves)


def _calibrate(d: Design, scoring: Scoring, forecasts: Forecasts, rng: np.random.Generator,
               ) -> tuple[SpreadCalibration, np.ndarray | None]:
    """The spread calibration fitted on the validation forecasts and, for a network, the
    per-lead scale of its raw spread that reaches the nominal coverage."""
    fit = CalibrationFit(max(1, d.pixels), d.pattern_mm, rng)
    single: list[np.ndarray] = []
    samples = d.mc_samples if scoring.mc_dropout else 0
    for forecast in forecasts(scoring.name, d.validation_starts, samples, d.seed + 1):
        fit.add(forecast.truth_mm - forecast.mean_mm, forecast.std_mm,
                d.field_spread(forecast.start))
        if forecast.std_mm is not None:
            single.append(standardised_errors(forecast.mean_mm[None], forecast.std_mm[None],
                                              forecast.truth_mm[None], max(1, d.pixels), rng))
    return fit.fit(d.level), spread_scales(single, d.level) if single else None


def _test_networks(d: Design, scorings: Sequence[Scoring], scores: dict[str, object],
                   scored: dict[str, MetricAccumulator]) -> None:
    """Every network's skill against the best baseline, with its bootstrap interval and
    p-value; the best network's whole test is the stride's `summary`."""
    totals = {name: accumulator.forecast_totals() for name, accumulator in scored.items()}
    networks = [s.name for s in scorings if s.mc_dropout]
    baselines = [s.name for s in scorings if s.baseline]

    def intervals(model: str) -> dict[str, object]:
        return headline_intervals(totals, d.origin_year, model, baselines, list(d.references),
                                  block=d.bootstrap_block, draws=d.bootstrap_draws,
                                  rng=np.random.default_rng((d.seed, d.delta, 2)))

    tested = {name: intervals(name) for name in networks}   # every network's, not only the best's
    for name, tests in tested.items():
        scores[name]["against_baselines"] = {key: tests[key] for key in (
            "best_baseline", "skill", "skill_ci", "p_value")}
    best = min(networks, key=lambda name: scores[name]["rmse"])
    scores["summary"] = tested[best]
