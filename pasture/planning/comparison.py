"""What the Monte Carlo trials say: per-policy summaries, paired tests against the baselines,
and the deployment days a policy saves at the heuristic's error (tables of `trials` rows in)."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import wilcoxon

from pasture.intervals import student_interval, units_for_half_width
from pasture.planning.trials import NO_DEPLOYMENT, PERFECT_HORIZON

INTERMITTENT = ("intermittent", "intermittent_submodular")
HALF_WIDTH_MM = 0.5               # the interval a comparison is sized for
BASELINE_POLICIES = ("heuristic", "random", "lawnmower")


def policy_summary(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Mean and spread of the post-deployment error per policy (and of the utility and its
    parts where the policy has them: not the no-deployment rows)."""
    summary = {}
    for policy, rows in table.groupby("policy", sort=False):
        values = {"post_error_mm_mean": float(rows["post_error_mm"].mean()),
                  "post_error_mm_std": float(rows["post_error_mm"].std(ddof=0)),
                  "horizon_error_mm_mean": float(rows["horizon_error_mm"].mean())}
        if rows["utility"].notna().all():
            values |= {"utility_mean": float(rows["utility"].mean()),
                       "utility_std": float(rows["utility"].std(ddof=0)),
                       "uncertainty_mean": float(rows["uncertainty"].mean()),
                       "waiting_mean": float(rows["waiting"].mean()),
                       "picks_mean": float(rows["picks"].mean()),
                       "days_used_mean": float(rows["days_used"].mean())}
        summary[str(policy)] = values
    return summary


def paired_difference(ours: pd.Series, other: pd.Series) -> dict[str, object]:
    """Paired by trial: mean difference (negative: `ours` better) with its 95% Student t
    interval, trials won, Wilcoxon p, and the trials a 0.5 mm interval would need."""
    difference = ours - other
    p = float(wilcoxon(difference).pvalue) if np.any(difference != 0) else 1.0
    mean, interval = student_interval(difference.to_numpy())
    return {"mean_difference_mm": mean, "ci_95_mm": interval,
            "wins": int((difference < 0).sum()), "trials": len(difference), "p_value": p,
            "trials_for_half_mm": units_for_half_width(difference.to_numpy(), HALF_WIDTH_MM)}


def ceiling(table: pd.DataFrame) -> dict[str, float]:
    """The span a deployment can buy: the mean post-deployment error with no deployment and
    with the horizon known exactly (`trials.PERFECT_HORIZON`)."""
    means = table.groupby("policy")["post_error_mm"].mean()
    return {"no_deployment_mm": float(means[NO_DEPLOYMENT]),
            "perfect_horizon_mm": float(means[PERFECT_HORIZON])}


def captured_share(table: pd.DataFrame, policy: str, draws: int = 2000,
                   seed: int = 0) -> dict[str, object]:
    """The share of the ceiling's span (no deployment -> perfect horizon) that `policy`'s
    plans capture: a ratio of the trial means, with a 95% interval from a paired bootstrap
    over trials (each draw resamples whole trials, all three errors together; the seed fixes
    the draws, so the interval is reproducible)."""
    errors = table.pivot_table(index="trial", columns="policy", values="post_error_mm")
    none, perfect = errors[NO_DEPLOYMENT].to_numpy(), errors[PERFECT_HORIZON].to_numpy()
    ours = errors[policy].to_numpy()

    def share(rows: np.ndarray) -> np.ndarray:
        bought = none[rows].mean(axis=-1) - ours[rows].mean(axis=-1)
        span = none[rows].mean(axis=-1) - perfect[rows].mean(axis=-1)
        return bought / np.where(span > 0, span, np.nan)

    resampled = np.random.default_rng(seed).integers(0, len(ours), (draws, len(ours)))
    low, high = np.nanpercentile(share(resampled), [2.5, 97.5])
    return {"captured_share": float(share(np.arange(len(ours)))),
            "captured_share_ci_95": [float(low), float(high)], "trials": len(ours)}


def paired_tests(table: pd.DataFrame, policies: list[str]) -> dict[str, dict[str, float]]:
    """Post-deployment error of each intermittent policy against each baseline, paired by
    trial."""
    errors = table.pivot_table(index="trial", columns="policy", values="post_error_mm")
    return {f"{ours}_vs_{other}": paired_difference(errors[ours], errors[other])
            for ours in INTERMITTENT for other in BASELINE_POLICIES
            if ours in policies and other in policies}


def pipeline_summary(table: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per forecaster+placement: the post-deployment error's mean and spread over trials."""
    return {str(key): {"post_error_mm_mean": float(rows["post_error_mm"].mean()),
                       "post_error_mm_std": float(rows["post_error_mm"].std(ddof=0)),
                       "horizon_error_mm_mean": float(rows["horizon_error_mm"].mean()),
                       "picks_mean": float(rows["picks"].mean())}
            for key, rows in table.groupby("combination", sort=False)}


def pipeline_ceilings(table: pd.DataFrame) -> dict[str, dict[str, object]]:
    """Per forecaster with perfect-horizon rows: its ceiling (`ceiling`) and each placement's
    captured share of it."""
    result = {}
    for forecaster, rows in table.groupby("forecaster", sort=False):
        if PERFECT_HORIZON not in set(rows["placement"]):
            continue
        by_policy = rows.rename(columns={"placement": "policy"})
        placements = [p for p in dict.fromkeys(by_policy["policy"])
                      if p not in (NO_DEPLOYMENT, PERFECT_HORIZON)]
        result[str(forecaster)] = ceiling(by_policy) | {
            "captured_share": {p: captured_share(by_policy, p) for p in placements}}
    return result


def pipeline_tests(table: pd.DataFrame, placements: list[str],
                   paper_pair: tuple[str, str]) -> dict[str, dict[str, float]]:
    """Paired tests of the factorial: the paper's pipelines (`paper_pair`), each placement's
    forecasters against each other, and each placement against the heuristic per
    forecaster."""
    errors = table.pivot_table(index="trial", columns="combination", values="post_error_mm")
    pairs = [paper_pair]
    pairs += [(f"dl+{p}", f"gp+{p}") for p in placements]
    pairs += [(f"{f}+{p}", f"{f}+heuristic") for f in ("dl", "gp") for p in placements
              if p != "heuristic" and "heuristic" in placements]
    return {f"{a}_vs_{b}": paired_difference(errors[a], errors[b]) for a, b in pairs
            if a in errors and b in errors}


def days_saved(curve: pd.DataFrame, ours: str) -> float | None:
    """Deployment days `ours` saves at the heuristic's error with the most days: the most
    days minus the fewest days at which `ours` is at least as accurate (None: never)."""
    means = curve.groupby(["policy", "days"])["post_error_mm"].mean()
    if ours not in means.index.get_level_values(0):
        return None
    most = int(curve["days"].max())
    target = means.loc[("heuristic", most)]
    enough = [d for d, error in means.loc[ours].items() if error <= target]
    return float(most - min(enough)) if enough else None
