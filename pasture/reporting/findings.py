"""What the pipeline found, claim by claim: each of the paper's claims (and the project's own
question, whether flying on the policy's days beats a weekly schedule) set against the metric
it rests on, with the metric's interval and n, and a verdict read off the interval.

A comparison's verdict comes from its paired 95% interval: an interval that includes 0 cannot
tell the two rows apart (NOT_SEPARABLE, whatever the means say); otherwise the sign says
whether the paper's claim holds or is contradicted. A figure without a comparison (an error
level, a coverage) holds or not against the stated target.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import t

from pasture.intervals import student_interval

HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
CONTRADICTS = "contradicts the paper"
NOT_SEPARABLE = "too few trials to separate"
VERDICTS = (HOLDS, DOES_NOT_HOLD, CONTRADICTS, NOT_SEPARABLE)

#: The nominal coverage of the forecasters' central interval the report checks.
NOMINAL_COVERAGE = 0.9


@dataclass(frozen=True)
class Evidence:
    """One figure a finding rests on: where it is, its value, its interval and how many
    independent units (forecasts, trials, seasons, experiments) it comes from."""

    metric: str
    value: float
    unit: str
    n: int
    interval: tuple[float, float] | None = None
    level: str = ""

    def text(self) -> str:
        parts = [f"{self.value:.3g}", self.unit]
        if self.interval is not None:
            parts.append(f"[{self.interval[0]:.3g}, {self.interval[1]:.3g}] ({self.level})")
        return " ".join(p for p in parts if p) + f", n = {self.n} (`{self.metric}`)"


@dataclass(frozen=True)
class Finding:
    """A claim (the paper's, or the project's own), what our run says of it, and why."""

    claim: str
    ours: str
    verdict: str
    evidence: tuple[Evidence, ...]


def interval_of_mean(mean: float, std: float, n: int, level: float = 0.9) -> tuple[float, float]:
    """The Student t interval of a mean from its sample's std and size (`level`: 0.9 for the
    tables' 90% ranges); unbounded for one value."""
    if n < 2:
        return (float("-inf"), float("inf"))
    half = float(t.ppf(0.5 + level / 2, n - 1) * std / np.sqrt(n))
    return (mean - half, mean + half)


def paired_verdict(interval: tuple[float, float], paper_expects_negative: bool) -> str:
    """The verdict on a paired difference (ours minus theirs, as the paper orders it)."""
    low, high = interval
    if low <= 0 <= high:
        return NOT_SEPARABLE
    return HOLDS if (high < 0) == paper_expects_negative else CONTRADICTS


def _paired(metric: str, test: Mapping[str, Any], unit: str = "mm") -> Evidence:
    """A paired test as evidence, from any of the layouts the stages write."""
    low, high = next(test[k] for k in ("ci_95_mm", "ci95", "ci_95") if k in test)
    mean = next(test[k] for k in ("mean_difference_mm", "mean_difference") if k in test)
    return Evidence(metric, float(mean), unit,
                    int(test.get("trials", test.get("n", 0))), (float(low), float(high)),
                    "paired 95%")


def _trial_pairs(trials: pd.DataFrame, value: str, ours: str, other: str,
                 w1: float) -> Mapping[str, Any]:
    """A paired test of `value` between two plan policies over the same trials (the policies
    without a waiting weight, no deployment and the perfect horizon, pair with either w1)."""
    rows = trials[(trials["w1"] == w1) | trials["w1"].isna()]
    table = rows.pivot_table(index="trial", columns="policy", values=value)
    mean, interval = student_interval((table[ours] - table[other]).to_numpy())
    return {"mean_difference": mean, "ci_95": interval, "trials": len(table)}


def forecast_findings(evaluate: Mapping[str, Any]) -> list[Finding]:
    """The forecaster against its baselines, and whether its spread can be trusted."""
    summary = evaluate["delta_1"]["summary"]
    model = summary["model"]
    scores = evaluate["delta_1"]
    n = int(scores["n_forecasts"])
    skill = Evidence("metrics/evaluate.json: delta_1.summary.skill", summary["skill"],
                     "(1 - RMSE / best baseline's)", n, tuple(summary["skill_ci"]),
                     "90% bootstrap")
    beats = summary["skill_ci"][0] > 0
    crop_p = float(summary["p_value"].get("crop_ensemble", float("nan")))
    findings = [Finding(
        "A trained network predicts the pasture's heightmaps well (Table II).",
        f"{model} beats the best simple baseline ({summary['best_baseline']}) on the test "
        f"years by a skill of {summary['skill']:.2f}, at a test RMSE of "
        f"{summary['rmse_mm']:.1f} mm (the paper reports 6.91 mm on its own field).",
        HOLDS if beats else DOES_NOT_HOLD,
        (skill, Evidence("metrics/evaluate.json: delta_1.summary.rmse_mm", summary["rmse_mm"],
                         "mm", n, tuple(summary["rmse_mm_ci"]), "90% bootstrap")))]
    if np.isfinite(crop_p):
        crop = scores["crop_ensemble"]["rmse"]
        findings.append(Finding(
            "Beyond the paper: the network adds to a crop-model forecast.",
            f"{model}'s test RMSE is {summary['rmse_mm']:.2f} mm against the crop-model "
            f"ensemble's {crop:.2f} mm; the paired test gives p = {crop_p:.2f}.",
            HOLDS if crop_p < 0.05 and summary["rmse_mm"] < crop else NOT_SEPARABLE,
            (Evidence("metrics/evaluate.json: delta_1.summary.p_value.crop_ensemble", crop_p,
                      "(p)", n),)))
    raw = scores.get(f"{model}_uncalibrated")
    coverage = Evidence("metrics/evaluate.json: delta_1.summary.coverage_90",
                        summary["coverage_90"], "", n, tuple(summary["coverage_90_ci"]),
                        "90% bootstrap")
    low, high = summary["coverage_90_ci"]
    if raw is not None:
        findings.append(Finding(
            "MC dropout's spread tracks the forecast error (Fig. 15).",
            f"MC dropout alone is far too narrow: its 90% interval holds the truth "
            f"{raw['coverage_90']:.0%} of the time. Rescaled on validation years, it holds it "
            f"{summary['coverage_90']:.0%} of the time on the test years (nominal 90%).",
            HOLDS if low <= NOMINAL_COVERAGE <= high else DOES_NOT_HOLD,
            (Evidence(f"metrics/evaluate.json: delta_1.{model}_uncalibrated.coverage_90",
                      raw["coverage_90"], "", n), coverage)))
    return findings


def planning_findings(plan: Mapping[str, Any], trials: pd.DataFrame,
                      w1: float) -> list[Finding]:
    """The paper's deployment policy against the heuristic, random plans and no deployment:
    on its own objective (utility) and on what matters after deployment (the forecast error)."""
    key = f"w1_{w1:g}"
    tests = plan[key]["paired_tests"]
    utility = _trial_pairs(trials, "utility", "intermittent", "heuristic", w1)
    error_vs_none = _trial_pairs(trials, "post_error_mm", "intermittent", "no_deployment", w1)
    ours_vs_none = _trial_pairs(trials, "post_error_mm", "intermittent_submodular",
                                "no_deployment", w1)
    where = f"metrics/plan.json: {key}.paired_tests"
    return [
        Finding(
            "The intermittent policy collects the highest utility (Figs. 16-19).",
            f"On the paper's objective the intermittent policy collects "
            f"{utility['mean_difference']:+.4g} more utility than the heuristic on average "
            f"(w1 = {w1:g}), over the same trials.",
            paired_verdict(tuple(utility["ci_95"]), paper_expects_negative=False),
            (_paired(f"data/plan/trials.parquet: utility, intermittent - heuristic (w1 {w1:g})",
                     utility, ""),)),
        Finding(
            "After deployment, the intermittent pipeline's error is the lowest "
                        "(Fig. 21).",
            f"The intermittent policy's measurements leave a forecast error "
            f"{tests['intermittent_vs_heuristic']['mean_difference_mm']:+.2f} mm against the "
            f"heuristic's, over the same trials.",
            paired_verdict(tuple(tests["intermittent_vs_heuristic"]["ci_95_mm"]), True),
            (_paired(f"{where}.intermittent_vs_heuristic", tests["intermittent_vs_heuristic"]),)),
        Finding(
            "Deploying on the intermittent plan beats not deploying.",
            f"Its error after deployment is {error_vs_none['mean_difference']:+.2f} mm "
            f"against no deployment at all.",
            paired_verdict(tuple(error_vs_none["ci_95"]), True),
            (_paired(f"data/plan/trials.parquet: post_error_mm, intermittent - no_deployment "
                     f"(w1 {w1:g})", error_vs_none),)),
        Finding(
            "Beyond the paper: the variance-reduction objective "
                        "(intermittent_submodular) beats the heuristic and no deployment.",
            f"Against the heuristic: "
            f"{tests['intermittent_submodular_vs_heuristic']['mean_difference_mm']:+.2f} mm; "
            f"against no deployment: {ours_vs_none['mean_difference']:+.2f} mm.",
            paired_verdict(tuple(tests["intermittent_submodular_vs_heuristic"]["ci_95_mm"]),
                           True),
            (_paired(f"{where}.intermittent_submodular_vs_heuristic",
                     tests["intermittent_submodular_vs_heuristic"]),
             _paired(f"data/plan/trials.parquet: post_error_mm, intermittent_submodular - "
                     f"no_deployment (w1 {w1:g})", ours_vs_none))),
    ]


def gp_findings(gp: Mapping[str, Any], dl: str, gp_forecaster: str,
                n_origins: int) -> list[Finding]:
    """The paper's second comparison: its DL forecast and pipeline against the GP's (the
    forecasters `dl` and `gp_forecaster` from the same `n_origins` forecast origins)."""
    pair = gp["paired_tests"]["dl+intermittent_vs_gp+mutual_information"]
    prediction = gp["prediction"]
    steps = sorted(prediction, key=lambda name: int(name.split("_")[-1]))

    def error(step: str, name: str) -> float:
        row = prediction[step][name]
        return abs(row["prediction_mean"] - row["truth_mean"])

    dl_better = all(prediction[s][dl]["rmse"] < prediction[s][gp_forecaster]["rmse"]
                    for s in steps)
    return [
        Finding(
            "The DL forecast is closer to the truth than the GP's (Table III).",
            f"At forecast steps {', '.join(s.split('_')[-1] for s in steps)} the DL forecast "
            f"({dl}) is " + ", ".join(f"{prediction[s][dl]['rmse']:.1f}" for s in steps)
            + f" mm RMSE from the truth against the GP's ({gp_forecaster}) "
            + ", ".join(f"{prediction[s][gp_forecaster]['rmse']:.1f}" for s in steps)
            + " mm; the paper's error of the mean: " + ", ".join(
                f"{error(s, dl):.1f} against {error(s, gp_forecaster):.1f}" for s in steps)
            + " mm.",
            HOLDS if dl_better else DOES_NOT_HOLD,
            tuple(Evidence(f"metrics/gp.json: prediction.{s}.{name}.rmse",
                           prediction[s][name]["rmse"], "mm", n_origins)
                  for s in steps for name in (dl, gp_forecaster))),
        Finding(
            "After deployment, the DL pipeline beats the GP + mutual information pipeline "
                  "(Table IV: 11.39 against 36.09 mm).",
            f"Over the same trials the DL pipeline's error minus the GP pipeline's is "
            f"{pair['mean_difference_mm']:+.2f} mm.",
            paired_verdict(tuple(pair["ci_95_mm"]), True),
            (_paired("metrics/gp.json: paired_tests.dl+intermittent_vs_gp+mutual_information",
                     pair),)),
    ]


def season_findings(season: Mapping[str, Any]) -> list[Finding]:
    """The project's own question: flying on the policy's days against flying every 7 days."""
    adaptive = season["paired_vs_every_7_days"]["adaptive"]
    return [Finding(
        "The project's question: a closed-loop season flown when and where the "
                  "policy says beats flying every 7 days.",
        f"Per month of the test seasons, the adaptive schedule's nowcast error is "
        f"{adaptive['mean_difference_mm']:+.2f} mm against the weekly one's, with the same "
        f"flying budget.",
        paired_verdict(tuple(adaptive["ci95"]), True),
        (_paired("metrics/season.json: paired_vs_every_7_days.adaptive", adaptive),))]


def perception_findings(perception: Mapping[str, Any]) -> list[Finding]:
    """The simulated LiDAR's heightmaps against the synthesised truth (Figs. 9-10)."""
    heightmap = perception["heightmap"]
    if heightmap.get("rmse_mm") is None:
        return []
    return [Finding(
        "A LiDAR flight's heightmap reproduces the pasture (Figs. 9-10).",
        f"The processed flights' heightmaps are {heightmap['rmse_mm']:.1f} mm RMSE from the "
        f"truth, with a bias of {heightmap['bias_mm']:+.1f} mm.",
        HOLDS if heightmap["rmse_mm"] < 10 else DOES_NOT_HOLD,
        (Evidence("metrics/perception.json: heightmap.rmse_mm", heightmap["rmse_mm"], "mm",
                  int(perception["clouds"])),))]


def growth_findings(validation: Mapping[str, Any]) -> list[Finding]:
    """The growth model against the FAO experiments' measured biomass (beyond the paper)."""
    pooled = validation["pooled"]["defaults"]["all"]
    return [Finding(
        "Beyond the paper: the growth model that makes the history matches measured "
                  "grassland.",
        f"With the project's default parameters, LINGRA's accumulated biomass is "
        f"{pooled['rmse_t_ha_median']:.2f} t/ha RMSE from the measurements (median over "
        f"experiments), its season total {pooled['season_total_error_pct_median']:.0f}% off.",
        HOLDS if pooled["season_total_error_pct_median"] < 20 else DOES_NOT_HOLD,
        (Evidence("metrics/validation.json: pooled.defaults.all.rmse_t_ha_median",
                  pooled["rmse_t_ha_median"], "t/ha", int(pooled["experiments"])),))]
