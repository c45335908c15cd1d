"""How `plan.update`'s kriging was chosen: the plan stage's trials, drawn on the validation
years instead of the test years, played for a grid of kriging settings (correlation length,
time and field-level share), each printed with the default placement's captured share of the
perfect-horizon ceiling (`pasture.planning.comparison.captured_share`). Run it after
`dvc repro evaluate` (it reads the trained model, its spread calibration and the heightmaps):

    python tools/kriging_choice.py [--split validation] [--workers 2]

It writes nothing. The default is the best setting on the validation years, where one within
0.01 of it without a field-level share is preferred (a difference inside the trials' interval,
and one assumption fewer); docs/planning.md has the table.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adapters import catalog  # noqa: E402
from adapters.model_store import spread_scale  # noqa: E402
from adapters.params import load_params  # noqa: E402
from adapters.tables import open_heightmaps  # noqa: E402
from adapters.trials import TrialJob, build_trial_settings, run_job, trial_network  # noqa: E402
from pasture.planning.comparison import captured_share  # noqa: E402
from pasture.planning.trials import draw_trials  # noqa: E402
from pasture.prediction.sequences import window_starts  # noqa: E402

LENGTHS_M = (1.0, 2.0, 4.0, 6.0, 10.0)
TAUS_DAYS = (3.0, 6.0)
LEVEL_SHARES = (0.0, 0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="validation")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    params = load_params()
    plan, alpha = params.plan, params.sequences.alpha
    maps = open_heightmaps(catalog.HEIGHTMAPS)
    starts = window_starts(maps.index, args.split, 3 * alpha, plan.delta)
    draws = draw_trials(plan.trials, starts, tuple(plan.budget.days), plan.budget.per_day,
                        plan.seed)
    scale = spread_scale(catalog.EVALUATE_METRICS, plan.model, plan.delta)
    model = catalog.TRAINED_MODEL(model=plan.model, delta=plan.delta)
    policy = params.monitor.policy
    grid = list(itertools.product(LENGTHS_M, TAUS_DAYS, LEVEL_SHARES))
    jobs = []
    for length, tau, level in grid:
        section = plan.model_copy(update={"policies": [policy], "update": plan.update.model_copy(
            update={"length_m": length, "tau_days": tau, "level_share": level})})
        settings = build_trial_settings(section, alpha, plan.paper.w1[:1])
        jobs += [TrialJob(draw, settings, trial_network(section, model, scale),
                          catalog.HEIGHTMAPS) for draw in draws]
    with ProcessPoolExecutor(args.workers) as executor:
        results = list(executor.map(run_job, jobs))
    print(f"{len(draws)} {args.split} trials, policy {policy}")
    print("length_m tau_days level_share post_error_mm captured_share [95% interval]")
    for k, (length, tau, level) in enumerate(grid):
        rows = pd.DataFrame([row for result in results[k * len(draws):(k + 1) * len(draws)]
                             for row in result.rows])
        share = captured_share(rows, policy)
        error = rows.loc[rows["policy"] == policy, "post_error_mm"].mean()
        print(f"{length:8.1f} {tau:8.1f} {level:11.1f} {error:13.3f} "
              f"{share['captured_share']:14.3f} {share['captured_share_ci_95']}")


if __name__ == "__main__":
    main()
