"""The forecaster x placement factorial on a small world: the DL rows are the plan stage's
trial, the GP update is the exact posterior, MI's plan is shared, and the tests are paired."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from pasture.forecasting.archive import Archive
from pasture.forecasting.assimilation import Kriging
from pasture.forecasting.gp import GPFieldForecaster
from pasture.forecasting.network import NetworkForecaster
from pasture.gp.forecast import GPForecaster
from pasture.planning.comparison import pipeline_ceilings, pipeline_summary, pipeline_tests
from pasture.planning.mutual_information import MutualInformation
from pasture.planning.objectives import PaperObjective, VarianceReduction
from pasture.planning.pipelines import PipelineSettings, pipeline_trial
from pasture.planning.problem import Plan, Robots
from pasture.planning.trials import TrialDraw, TrialSettings, draw_trial, monte_carlo_trial
from pasture.planning.update import simulate_measurements
from pasture.prediction.models import SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder
from pasture.registry import get_kernel

ALPHA, SIDE, LEADS = 3, 8, 2
PLACEMENTS = ("intermittent", "intermittent_submodular", "mutual_information", "heuristic")
THETA = {"signal_var": 100.0, "length_m": 0.3, "time_scale_days": 5.0, "noise_var": 4.0}
DRAW = TrialDraw(index=0, start=1, days=2, per_day=4, seed=5)


def small_world() -> tuple[dict[str, NetworkForecaster | GPFieldForecaster], Archive]:
    """A small network and a GP (by the factorial's names) and the archive they forecast."""
    torch.manual_seed(0)
    climatology = tuple(float(v) for v in 100 + 20 * np.sin(np.arange(365) / 58.0))
    encoder = FeatureEncoder(ALPHA, 1, 100.0, 20.0, climatology, "climatology")
    shape = SequenceShape(encoder.input_channels, encoder.future_channels, ALPHA, ALPHA)
    module = build_model("simvp", shape, {"patch": 2, "hidden": 8, "blocks": 1, "kernel": 3,
                                          "dropout": 0.1, "climatology_anchor": True,
                                          "level_branch": 0})
    rng = np.random.default_rng(0)
    frames = 3 * ALPHA + 2
    field = rng.normal(0, 8, (SIDE, SIDE))
    heights = (100 + np.arange(frames)[:, None, None] * 2.0 + field[None]
               + rng.normal(0, 2, (frames, SIDE, SIDE)))
    archive = Archive(heights, np.arange(100, 100 + frames), 0.25)
    network = NetworkForecaster(module.eval(), encoder, spread_scale=(1.0,) * ALPHA,
                                kriging=Kriging(1.0, 3.0))
    gp = GPForecaster(get_kernel("product"), THETA, "climatology", 60, 1, archive.cell_m)
    return {"dl": network, "gp": GPFieldForecaster(gp, np.asarray(climatology))}, archive


def settings(forecasters: dict) -> PipelineSettings:
    paper = PaperObjective(w1=5.0, w2=0.1, w3=1.0, distance_floor_m=0.1, variance_scale_mm=10.0)
    reduction = VarianceReduction(footprint_m=0.5, tau_days=3.0, reference_mm=10.0,
                                  emphasis_days=None)
    trial = TrialSettings(alpha=ALPHA, delta=1, mc_samples=4, noise_mm=(2.0, 4.0),
                          cost=(0.5, 1.5),
                          policies=("intermittent", "intermittent_submodular", "heuristic"),
                          objectives={5.0: {"paper": paper, "variance_reduction": reduction}},
                          footprint_cells=0, leads=LEADS)
    gp = forecasters["gp"].gp
    objectives = {"paper": paper, "variance_reduction": reduction,
                  "mutual_information": MutualInformation(gp.kernel, gp.theta, 1.0, 1.0)}
    return PipelineSettings(trial, PLACEMENTS, objectives, ceiling_for=("dl",))


@pytest.fixture(scope="module")
def outcome():
    forecasters, archive = small_world()
    return forecasters, archive, pipeline_trial(DRAW, forecasters, archive,
                                                settings(forecasters), keep_maps=True)


REFERENCES = ("perfect_horizon", "no_deployment")


def test_every_forecaster_meets_every_placement_and_the_references(outcome):
    _, _, result = outcome
    combinations = [row["combination"] for row in result.rows]
    assert combinations == [*(f"dl+{p}" for p in (*REFERENCES, *PLACEMENTS)),
                            *(f"gp+{p}" for p in ("no_deployment", *PLACEMENTS))]
    for row in result.rows:
        expected = 0 if row["placement"] in REFERENCES else 8
        assert row["picks"] == expected and row["days_used"] <= 2
    errors = {row["combination"]: row["post_error_mm"] for row in result.rows}
    # knowing the horizon beats every plan of it
    assert errors["dl+perfect_horizon"] < min(errors[f"dl+{p}"]
                                              for p in ("no_deployment", *PLACEMENTS))


def test_the_ceiling_is_reported_where_the_perfect_horizon_was_scored(outcome):
    _, _, result = outcome
    table = pd.DataFrame(result.rows)
    ceilings = pipeline_ceilings(table)
    assert list(ceilings) == ["dl"]
    dl = table[table["forecaster"] == "dl"].set_index("placement")["post_error_mm"]
    assert ceilings["dl"]["perfect_horizon_mm"] == dl["perfect_horizon"]
    assert ceilings["dl"]["no_deployment_mm"] == dl["no_deployment"]
    assert set(ceilings["dl"]["captured_share"]) == set(PLACEMENTS)


def test_dl_rows_are_the_plan_stages_trial(outcome):
    """Same draw, same streams: the DL pipeline's errors equal monte_carlo_trial's."""
    forecasters, archive, result = outcome
    plan_rows = monte_carlo_trial(DRAW, forecasters["dl"], archive,
                                  settings(forecasters).trial).rows
    plan_errors = {row["policy"]: row["post_error_mm"] for row in plan_rows}
    for row in result.rows:
        if row["forecaster"] == "dl" and row["placement"] in plan_errors:
            assert row["post_error_mm"] == plan_errors[row["placement"]], row["placement"]


def test_any_forecaster_joins_the_factorial_and_changes_no_other_row(outcome):
    """A third forecaster (here a GP with a longer length scale) is one more entry: the
    engine has no branch per forecaster, and the first two keep their numbers."""
    forecasters, archive, result = outcome
    wider = GPFieldForecaster(GPForecaster(get_kernel("product"), THETA | {"length_m": 0.6},
                                           "climatology", 60, 1, archive.cell_m),
                              forecasters["gp"].climatology_mm)
    three = pipeline_trial(DRAW, forecasters | {"gp_wide": wider}, archive,
                           settings(forecasters))
    assert three.rows[:len(result.rows)] == result.rows
    added = three.rows[len(result.rows):]
    assert [row["combination"] for row in added] == [f"gp_wide+{p}" for p in
                                                     ("no_deployment", *PLACEMENTS)]
    gp_errors = [row["post_error_mm"] for row in result.rows if row["forecaster"] == "gp"]
    assert [row["post_error_mm"] for row in added] != gp_errors


def test_the_mi_plan_depends_on_the_kernel_only_and_is_flown_by_both(outcome):
    _, _, result = outcome
    dl, gp = result.plans["dl+mutual_information"], result.plans["gp+mutual_information"]
    assert list(zip(dl.day, dl.row, dl.col)) == list(zip(gp.day, gp.row, gp.col))


def test_the_gp_update_uses_the_measurements():
    """Measuring every cell on every horizon day with a precise robot (1 mm) brings the GP's
    horizon error from several mm down to about the world's 2 mm pixel noise."""
    forecasters, archive = small_world()
    trial = draw_trial(DRAW, forecasters["gp"], archive, settings(forecasters).trial)
    plan = Plan.of([(d, r, c, 0) for d in range(ALPHA) for r in range(SIDE)
                    for c in range(SIDE)])
    measured = simulate_measurements(plan, trial.horizon_truth_mm, Robots(np.ones(1), np.ones(1)),
                                     0, np.random.default_rng(1))
    after = forecasters["gp"].assimilate(trial.inputs, trial.horizon, measured, LEADS,
                                         trial.seed).horizon_mm
    assert np.sqrt(np.mean((trial.horizon.mean_mm - trial.horizon_truth_mm) ** 2)) > 5.0
    assert np.sqrt(np.mean((after - trial.horizon_truth_mm) ** 2)) < 2.0


def test_summary_and_paired_tests_of_the_factorial():
    rows = []
    for trial in range(6):
        for forecaster, offset in (("dl", 0.0), ("gp", 10.0)):
            for placement, extra in (("mutual_information", 1.0), ("heuristic", 2.0)):
                rows.append({"trial": trial, "combination": f"{forecaster}+{placement}",
                             "post_error_mm": offset + extra + 0.1 * trial,
                             "horizon_error_mm": 1.0, "picks": 4})
    table = pd.DataFrame(rows)
    summary = pipeline_summary(table)
    assert summary["gp+heuristic"]["post_error_mm_mean"] == pytest.approx(12.25)
    tests = pipeline_tests(table, ["mutual_information", "heuristic"],
                           ("dl+mutual_information", "gp+heuristic"))
    paper = tests["dl+mutual_information_vs_gp+heuristic"]
    assert paper["mean_difference_mm"] == pytest.approx(-11.0) and paper["wins"] == 6
    assert paper["p_value"] == pytest.approx(2 / 2**6)       # exact Wilcoxon, all of one sign
    assert tests["gp+mutual_information_vs_gp+heuristic"]["mean_difference_mm"] == \
        pytest.approx(-1.0)
    assert "dl+heuristic_vs_dl+heuristic" not in tests
