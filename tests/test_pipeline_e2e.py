"""End to end: a copy of the working tree runs `dvc repro` on tiny params, as a user would."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import torch
import pytest
import yaml

from adapters import environment
from adapters.tables import open_heightmaps
from tests.conftest import copy_working_tree, project_environment

pytestmark = pytest.mark.slow


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def dvc(project: Path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=project, env=env,
                          capture_output=True, text=True, timeout=900)


def in_project(project: Path, env: dict[str, str], code: str) -> object:
    """Run `code` with the project's interpreter and environment; the JSON of its last line."""
    result = subprocess.run([sys.executable, "-c", code], cwd=project, env=env,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> tuple[Path, dict[str, str], Path]:
    root = tmp_path_factory.mktemp("e2e")
    project = copy_working_tree(root / "project")
    home = root / "home"
    home.mkdir()
    params = yaml.safe_load((project / "params.yaml").read_text())
    params["weather"].update(first_year=2016, last_year=2020)
    params["validate_growth"].update(limit=3, forecast={"members": 2, "leads_days": [7]})  # 2 sites
    params["height"]["split"].update(validation_years=1, test_years=2)   # 2 training years
    params["synthesize"]["grid"].update(rows=24, cols=20, extent_x_m=12.0)   # square 0.5 m cells
    params["sequences"].update(alpha=3, deltas=[1, 2])
    params["train"]["loop"].update(crop=8, max_epochs=2, batches_per_epoch=3,
                                   validation_batches=2, batch_size=4)
    params["train"]["convlstm_unet"].update(channels=[4, 8], level_branch=8, loop={})
    params["train"]["simvp"].update(hidden=8, blocks=1, level_branch=8, loop={})
    params["evaluate"].update(mc_samples=3, mc_chunk=2, forecast_every_days=40,
                              bootstrap_draws=200, scatter_pixels=500,
                              tiling={"tile": 16, "stride": 8, "pad": 8})
    params["evaluate"]["calibration"].update(forecast_every_days=60, max_pixels=1000)
    params["lidar"].update(origin="06-10", deltas=[1, 2], plants=3000, ring="mowed",
                           gap_fraction=0.5)
    params["plan"].update(trials=4, mc_samples=3, budget={"days": [2, 3], "per_day": [4, 9]},
                          budget_curve={"per_day": 4, "days": [1, 3], "instances": 2})
    params["lidar"]["sensor"].update(horizontal_beams=64, vertical_beams=4, grid_spacing_m=0.5)
    params["perceive"]["growth_deltas"] = [1, 4]     # the flights above: June 6, 8, 9 and 10
    params["season"].update(end="07-09", mc_samples=3)   # 70 days, 10 weeks
    params["gp"].update(points=60)
    params["gp"]["fit"].update(forecasts=2)
    params["gp"]["comparison"].update(trials=3, workers=1, dense_check={
        "side": 4, "per_day": 2, "days": 2, "locations": 5})
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = project_environment(project, home)
    return project, env, home


def test_repro_runs_the_whole_dag_hermetically(project):
    project, env, home = project
    var_tmp = os.stat("/var/tmp").st_mtime_ns
    result = dvc(project, env, "repro")
    assert result.returncode == 0, result.stdout + result.stderr
    for stage in ("weather", "growth", "height", "crop_ensemble", "synthesize",
                  "train@1-convlstm_unet",
                  "train@1-simvp", "train@2-convlstm_unet", "train@2-simvp", "evaluate",
                  "lidar", "perceive", "plan", "gp_fit", "gp", "season"):
        assert f"Running stage '{stage}'" in result.stdout
    log = result.stdout + result.stderr
    for step in (r"plan \(trials and budget curve\): (\d+)/\1 \(", r"gp_fit \(fits\): (\d)/\1 ",
                 r"evaluate delta 1: \d+/\d+ simvp \(\d+ forecasts\) \(",
                 r"gp: structured MI against the dense covariance on 4 x 4 cells",
                 r"lidar \(flights\): 1/4 \(\d+\.\d s, about \d+ s left\)"):
        assert re.search(step, log), step
    assert "Warning" not in log                   # no library's warnings in the stages' log
    height = json.loads((project / "metrics/height.json").read_text())
    assert height["sites"] == ["central-iowa"] and height["years"] == [2016, 2020]
    assert height["n_days"] == 1827
    assert 80 <= height["growing_season_mean_mm"] <= 250 and height["winter_min_mm"] >= 20
    synth = json.loads((project / "metrics/synthesize.json").read_text())
    assert synth["shape"] == [1827, 24, 20]
    assert synth["max_abs_mean_error_mm"] < 0.5 and synth["min_height_mm"] >= 0
    # timings go to MLflow and the log, never to tracked outputs (a rerun leaves git clean)
    tracked = [*(project / "metrics").glob("*.json"),
               *(project / "metrics/train").glob("*-delta[12].json"),
               *(project / "metrics/headline").glob("*.json"),
               *(project / "data/models").rglob("model.json")]
    assert len(tracked) == 12 + 4 + 5 + 4
    for path in tracked:
        assert "second" not in path.read_text(), path
    for table in ("data/lidar/flights.parquet", "data/plan/trials.parquet",
                  "data/gp/comparison/trials.parquet"):
        assert not any("second" in c for c in pd.read_parquet(project / table).columns), table
    for plot in ("plots/height/history.png", "plots/synthesize/example_maps.png",
                 "plots/synthesize/mean_vs_history.png", "plots/evaluate/maps_delta1.png",
                 "plots/evaluate/predicted_true_delta2.png",
                 "plots/evaluate/error_spread_delta1.png",
                 "plots/evaluate/mean_by_lead_delta2.png", "plots/perception/top_view.png",
                 "plots/perception/heightmaps.png", "plots/perception/histograms.png"):
        assert (project / plot).read_bytes()[:4] == b"\x89PNG"
    # nothing written outside the repository
    assert list(home.iterdir()) == []
    assert os.stat("/var/tmp").st_mtime_ns == var_tmp  # nothing created there, even briefly
    assert (project / ".state/pcse/.pcse").is_dir()
    assert (project / "mlflow.db").is_file()


def test_second_repro_does_nothing_and_synthesis_is_bit_identical(project):
    project, env, home = project
    maps = project / "data/processed/heightmaps"
    before = {name: sha256(maps / name) for name in ("heights.npy", "truth.npy", "index.parquet")}
    again = dvc(project, env, "repro")
    assert again.returncode == 0 and "Running stage" not in again.stdout, again.stdout
    forced = dvc(project, env, "repro", "--force", "--single-item", "synthesize")
    assert forced.returncode == 0, forced.stdout + forced.stderr
    after = {name: sha256(maps / name) for name in before}
    assert after == before
    status = dvc(project, env, "status", "--json")
    assert json.loads(status.stdout) == {}


def test_heightmaps_open_lazily_and_agree_with_their_index(project):
    project, env, home = project
    maps = open_heightmaps(project / "data/processed/heightmaps")
    assert isinstance(maps.heights, np.memmap) and isinstance(maps.truth, np.memmap)
    assert maps.heights.shape == (len(maps.index), 24, 20) and maps.heights.dtype == np.float32
    assert (maps.grid.rows, maps.grid.cols, maps.grid.square_cell_m) == (24, 20, 0.5)
    assert maps.index["frame"].tolist() == list(range(len(maps.index)))
    np.testing.assert_allclose(maps.heights.mean(axis=(1, 2)), maps.index["mean_mm"], atol=1e-3)
    np.testing.assert_allclose(maps.index["mean_mm"], maps.index["history_mm"], atol=0.5)
    assert set(maps.index["split"]) == {"train", "validation", "test"}
    assert maps.index.loc[maps.index["split"] == "test", "year"].unique().tolist() == [2019, 2020]


def test_synthesize_run_is_tracked_in_the_repository_mlflow_store(project):
    project, env, home = project
    code = (
        "import mlflow, json;"
        "c = mlflow.MlflowClient();"
        "e = c.get_experiment_by_name('pasture');"
        "runs = c.search_runs([e.experiment_id], \"attributes.run_name = 'synthesize'\");"
        "print(json.dumps({'location': e.artifact_location, 'names': [r.info.run_name for r in runs],"
        " 'metric': runs[0].data.metrics['max_abs_mean_error_mm'],"
        " 'rows': runs[0].data.params['synthesize.grid.rows'],"
        " 'artifacts': [a.path for a in c.list_artifacts(runs[0].info.run_id)]}))"
    )
    info = in_project(project, env, code)
    assert info["location"] == (project / "mlruns" / "pasture").resolve().as_uri()
    assert set(info["names"]) == {"synthesize"} and len(info["names"]) == 2  # run + forced rerun
    assert info["rows"] == "24" and 0 <= info["metric"] < 0.5
    assert "synthesize.json" in info["artifacts"] and "example_maps.png" in info["artifacts"]
    assert list(home.iterdir()) == []


def test_bad_params_stop_a_stage_and_lose_nothing(project):
    project, env, home = project
    heights = project / "data/processed/heightmaps/heights.npy"
    before = sha256(heights)
    params_file = project / "params.yaml"
    original = params_file.read_text()
    params = yaml.safe_load(original)
    params["synthesize"]["grid"]["colz"] = 3
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    try:
        result = subprocess.run([sys.executable, "-m", "stages.synthesize"], cwd=project,
                                env=env, capture_output=True, text=True)
    finally:
        params_file.write_text(original)
    assert result.returncode == 2
    assert "synthesize.grid.colz: unknown key" in result.stderr
    assert "Traceback" not in result.stderr
    assert sha256(heights) == before
    leftovers = [p.name for p in heights.parent.parent.iterdir() if ".tmp-" in p.name]
    assert leftovers == []


def test_a_stage_started_by_hand_still_keeps_home_empty(project, tmp_path):
    """No make, no activated venv: `python -m stages.height` (matplotlib, pyarrow) from a bare
    shell still writes nothing to HOME, because importing `stages` applies hermetic.env."""
    project, env, _ = project
    home = tmp_path / "bare-home"
    home.mkdir()
    bare = {key: value for key, value in env.items()
            if key not in environment.hermetic_environment(project)}
    bare["HOME"] = str(home)
    result = subprocess.run([sys.executable, "-m", "stages.height"], cwd=project, env=bare,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert list(home.iterdir()) == []


def test_evaluation_scores_every_model_and_baseline_per_delta_and_lead(project):
    project, env, home = project
    scores = json.loads((project / "metrics/evaluate.json").read_text())
    assert set(scores) == {"delta_1", "delta_2"}
    for delta_scores in scores.values():
        names = {name for name, value in delta_scores.items()
                 if isinstance(value, dict) and "by_lead" in value}
        assert names == {"convlstm_unet", "convlstm_unet_uncalibrated", "convlstm_unet_no_ue",
                         "simvp", "simvp_uncalibrated", "simvp_no_ue",
                         "persistence", "climatology", "linear_trend", "crop_ensemble",
                         "gp_paper", "gp_product"}
        assert delta_scores["test_years"] == [2019, 2020] and delta_scores["n_forecasts"] > 2
        for name in ("convlstm_unet", "simvp", "crop_ensemble", "gp_paper", "gp_product"):
            entry = delta_scores[name]
            for key in ("rmse", "mae", "mape", "astd", "crps", "coverage_50", "coverage_90",
                        "spread_skill", "spatial_skill"):
                assert np.isfinite(entry[key]), (name, key)
                assert len(entry["by_lead"][key]) == 3
            assert 0 <= entry["coverage_50"] <= entry["coverage_90"] <= 1
            assert set(entry["coverage_90_by_year"]) == {"2019", "2020"}
        for name in ("convlstm_unet", "simvp"):
            assert len(delta_scores[name]["spread_scale"]) == 3
            beside_gp = delta_scores[name]["on_gp_origins"]
            assert beside_gp["n_forecasts"] == delta_scores["gp_paper"]["n_forecasts"]
            assert beside_gp["by_lead"]["truth_mean"] == pytest.approx(
                delta_scores["gp_paper"]["by_lead"]["truth_mean"])
            assert set(delta_scores[name]["calibration"]) == {
                "pixel", "pattern", "field", "field_floor_mm", "coverage", "field_covariates"}
            assert np.shape(delta_scores[name]["calibration"]["field"]) == (3, 3)
        # the field's pattern spread: no longer the flat map a field-level spread alone gives
        assert delta_scores["crop_ensemble"]["spatial_skill"] != 0.0
        assert "astd" not in delta_scores["persistence"]
        assert "crps" not in delta_scores["simvp_no_ue"]
        assert delta_scores["persistence"]["rmse"] > 0
        summary = delta_scores["summary"]
        assert summary["model"] in ("convlstm_unet", "simvp")
        assert summary["rmse_mm"] == pytest.approx(delta_scores[summary["model"]]["rmse"])
        for key in ("rmse_mm", "skill", "coverage_90"):
            low, high = summary[f"{key}_ci"]
            assert low <= summary[key] <= high, key
        assert set(summary["p_value"]) == {summary["best_baseline"], "crop_ensemble"}
        assert all(0 < p <= 1 for p in summary["p_value"].values())
        for name in ("convlstm_unet", "simvp"):         # each model tested, not only the best
            tested = delta_scores[name]["against_baselines"]
            assert set(tested["p_value"]) == {tested["best_baseline"], "crop_ensemble"}
            assert tested["skill_ci"][0] <= tested["skill"] <= tested["skill_ci"][1]
            rmse_best = delta_scores[tested["best_baseline"]]["rmse"]
            # of 6-digit RMSEs: each within 5e-6 relative, so a skill near 0 within about 1e-5
            assert tested["skill"] == pytest.approx(1 - delta_scores[name]["rmse"] / rmse_best,
                                                   rel=1e-4, abs=2e-5)
        champion = delta_scores[summary["model"]]["against_baselines"]
        assert (champion["skill"], champion["p_value"]) == (summary["skill"], summary["p_value"])
    headline = json.loads((project / "metrics/headline/evaluate.json").read_text())
    low, high = headline["ranges_90"]["test_rmse_mm"]
    assert low <= headline["test_rmse_mm"] <= high
    assert headline["test_rmse_mm"] == scores["delta_1"]["summary"]["rmse_mm"]
    series = project / "plots/series/evaluate/rmse_by_lead"
    assert len(list(series.glob("*.csv"))) == 2 * 12
    table = (series / "delta1-simvp.csv").read_text().splitlines()
    assert table[0] == "lead,rmse_mm" and len(table) == 4
    assert float(table[1].split(",")[1]) == pytest.approx(
        scores["delta_1"]["simvp"]["by_lead"]["rmse"][0], abs=1e-4)
    pit = (project / "plots/series/evaluate/pit/delta1-simvp.csv").read_text().splitlines()
    assert pit[0] == "pit,share" and len(pit) == 11
    assert sum(float(line.split(",")[1]) for line in pit[1:]) == pytest.approx(1.0, abs=1e-3)
    reliability = (project / "plots/series/evaluate/reliability/delta2-crop_ensemble.csv")
    rows = reliability.read_text().splitlines()
    assert rows[0] == "nominal,observed" and len(rows) == 10
    crop = json.loads((project / "metrics/crop_ensemble.json").read_text())
    assert crop["members"] == 2 and crop["leads"] == 3 * 2


def test_every_registered_model_forecasts_through_pyfunc_without_the_project(project):
    """Each registered version loads with `mlflow.pyfunc` in a process that cannot import the
    project and forecasts a real test sequence as the project does (MC dropout included)."""
    from adapters.forecast_jobs import open_archive
    from pasture.prediction.sequences import sequence_starts
    from tests.test_model_registry import (FLOAT32, WITHOUT_PROJECT, deterministic_mean,
                                           pyfunc_order_mc)

    project, env, home = project
    maps = open_heightmaps(project / "data/processed/heightmaps")
    archive = open_archive(maps)
    arguments, expected = [], []
    for delta in (1, 2):
        start = int(sequence_starts(maps.index, "test", 3, delta)[0])
        sequence = archive.frames(start, delta, 6)
        frames, days = archive.maps(sequence), archive.days_of_year[sequence]
        inputs = project / f"inputs-{delta}.npz"
        np.savez(inputs, heights_mm=frames[None, :3], days_of_year=days[None])
        for model in ("convlstm_unet", "simvp"):
            outputs = project / f"outputs-{model}-{delta}.npz"
            arguments += [f"models:/pasture-{model}-delta{delta}/latest", str(inputs),
                          str(outputs)]
            expected.append((model, delta, frames, days, outputs))
    result = subprocess.run(   # one interpreter loads all four: its start-up is the dear part
        [sys.executable, "-c", WITHOUT_PROJECT, str(project), *arguments],
        cwd=project / "data", env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    info = json.loads(result.stdout.strip().splitlines()[-1])
    assert info["project_modules"] == [] and len(info["signatures"]) == 4
    from adapters.model_store import load_trained

    for model, delta, frames, days, outputs in expected:
        trained = load_trained(project / f"data/models/{model}-delta{delta}")
        mean = deterministic_mean(trained, frames[:3], days)
        mc_mean, mc_std = pyfunc_order_mc(trained, frames[None, :3], days[None], 6, 4, 3)
        got = np.load(outputs)
        np.testing.assert_allclose(got["mean"][0], mean, rtol=FLOAT32, atol=1e-4)   # mm
        np.testing.assert_allclose(got["mc_mean"][0], mc_mean[0], rtol=FLOAT32, atol=1e-4)
        np.testing.assert_allclose(got["mc_std"][0], mc_std[0], rtol=1e-4, atol=1e-5)


def test_runs_carry_their_lineage_and_versions_their_test_scores(project):
    project, env, home = project
    code = (
        "import json, mlflow;"
        "c = mlflow.MlflowClient();"
        "e = c.get_experiment_by_name('pasture');"
        "r = c.search_runs([e.experiment_id], \"attributes.run_name = 'train@2-simvp'\")[0];"
        "ev = c.search_runs([e.experiment_id], \"attributes.run_name = 'evaluate'\")[0];"
        "kids = c.search_runs([e.experiment_id], \"tags.mlflow.parentRunId = '%s'\""
        " % ev.info.run_id);"
        "v = {f'{m}{d}': c.get_model_version(f'pasture-{m}-delta{d}', '1')"
        " for m in ('simvp', 'convlstm_unet') for d in (1, 2)};"
        "v = {k: {'tags': x.tags, 'aliases': list(x.aliases)} for k, x in v.items()};"
        "lm = c.get_logged_model(v['simvp1']['tags']['logged_model_id']);"
        "print(json.dumps({'tags': r.data.tags, 'params': r.data.params,"
        " 'span_ms': r.info.end_time - r.info.start_time, 'kind': e.tags,"
        " 'inputs': {i.dataset.name: i.dataset.digest for i in r.inputs.dataset_inputs},"
        " 'evaluate_inputs': sorted(i.dataset.name for i in ev.inputs.dataset_inputs),"
        " 'children': {k.info.run_name: sorted(k.data.metrics) for k in kids},"
        " 'versions': v, 'model_metrics': {m.key: m.value for m in lm.metrics}}))"
    )
    info = in_project(project, env, code)
    lock = yaml.safe_load((project / "dvc.lock").read_text())
    maps_md5 = next(out["md5"] for out in lock["stages"]["synthesize"]["outs"]
                    if out["path"] == "data/processed/heightmaps")
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=project, capture_output=True,
                            text=True, check=True).stdout.strip()
    tags = info["tags"]
    # DVC rewrote dvc.lock and the metrics before the later runs: the code is still the commit
    assert tags["mlflow.source.git.commit"] == commit and tags["code_changed"] == "false"
    assert tags["dvc.stage"] == "train@2-simvp"
    yields_md5 = next(out["md5"] for out in lock["stages"]["growth"]["outs"]
                      if out["path"] == "data/interim/yield.parquet")
    assert info["inputs"] == {"data/processed/heightmaps": maps_md5,
                              "data/interim/yield.parquet": yields_md5}
    assert info["params"]["sequences.alpha"] == "3" and info["params"]["train.simvp.hidden"] == "8"
    assert info["span_ms"] > 1000                   # opened before the epochs, not after
    assert info["kind"]["mlflow.experimentKind"] == "custom_model_development"
    assert info["evaluate_inputs"] == ["data/gp/fits", "data/models",
                                       "data/processed/crop_ensemble.parquet",
                                       "data/processed/height.parquet",
                                       "data/processed/heightmaps"]
    # the forecasters side by side under the same metric keys
    scores = json.loads((project / "metrics/evaluate.json").read_text())
    assert len(info["children"]) == 2 * 12
    assert info["children"]["δ1 simvp"] == info["children"]["δ1 gp_paper (baseline)"]
    assert {"rmse", "crps", "coverage_90", "rmse_by_lead"} <= set(info["children"]["δ1 simvp"])
    # each version carries its test scores, and the champion follows the documented rule
    simvp1 = info["versions"]["simvp1"]["tags"]
    assert float(simvp1["test_rmse"]) == pytest.approx(scores["delta_1"]["simvp"]["rmse"],
                                                       abs=1e-4)
    assert info["model_metrics"]["test_rmse"] == pytest.approx(scores["delta_1"]["simvp"]["rmse"])
    assert json.loads(simvp1["spread_scale"]) == pytest.approx(
        scores["delta_1"]["simvp"]["spread_scale"], abs=1e-6)
    from adapters.model_registry import champion

    for delta in (1, 2):
        winner = champion(scores[f"delta_{delta}"], ["convlstm_unet", "simvp"],
                          ["persistence", "climatology", "linear_trend", "crop_ensemble",
                           "gp_paper", "gp_product"])
        holders = [m for m in ("convlstm_unet", "simvp")
                   if "champion" in info["versions"][f"{m}{delta}"]["aliases"]]
        assert holders == ([winner] if winner else [])


def test_dvc_metrics_show_is_a_screen_wide_and_plots_render_offline(project):
    project, env, home = project
    shown = dvc(project, env, "metrics", "show")
    assert shown.returncode == 0, shown.stderr
    lines = shown.stdout.rstrip().splitlines()
    assert len(lines) == 1 + 5 and max(map(len, lines)) <= 120, shown.stdout
    assert {"test_rmse_mm", "map_rmse_mm", "post_deployment_rmse_mm", "nowcast_rmse_mm",
            "gain_mm"} <= set(lines[0].split()), lines[0]
    assert "metrics/headline/evaluate.json" in shown.stdout
    plots = dvc(project, env, "plots", "show", "--out", "offline-plots")
    assert plots.returncode == 0, plots.stderr
    page = (project / "offline-plots/index.html").read_text()
    assert "<script src" not in page and "https://cdn" not in page
    assert "vegaEmbed('#" in page and "/* vega-embed 6.18.2" in page
    assert page.count("<img") >= 10
    # one comparison chart per question: a chart per stride for the per-stride ones
    assert page.count("vegaEmbed('#") == 2 * 2 + 5 + 2, page.count("vegaEmbed('#")


def test_the_report_states_the_findings_and_renders_offline_with_every_figure(project):
    """reports/findings.html opens from any folder without a network: every figure embedded
    and drawn in a headless Chromium, and each finding with its verdict and evidence."""
    from browser import headless_page

    project, env, home = project
    page_file = project / "reports/findings.html"
    text = page_file.read_text()
    assert "<script" not in text and not re.search(r'(src|href)="(?!data:)', text)
    markdown = (project / "reports/findings.md").read_text()
    assert markdown.count("Verdict: **") >= 10
    assert "Table II" in markdown and "Table IV" in markdown and "How this was run" in markdown
    for link in re.findall(r"!\[[^]]*\]\(([^)]+)\)", markdown):
        assert (project / "reports" / link).resolve().is_file(), link
    moved = project.parent / "elsewhere.html"
    moved.write_bytes(page_file.read_bytes())
    with headless_page() as page:
        page.route("**/*", lambda route: route.abort() if not route.request.url.startswith(
            "file:") else route.continue_())
        page.goto(moved.as_uri())
        sizes = page.evaluate("Array.from(document.images).map(i => [i.alt, i.naturalWidth])")
    assert len(sizes) == markdown.count("![") >= 20
    assert all(width > 100 for _, width in sizes), [alt for alt, width in sizes if width <= 100]


def test_a_killed_training_resumes_from_its_checkpoint(project):
    """SIGKILL after the first checkpoint, start again: it resumes from the checkpoint's epoch
    (same MLflow run) and continues the uninterrupted run's training: the same losses up to the
    interruption, the first resumed epoch's to rounding. (Bit-for-bit it is not: in about one
    resume in four under load that epoch's loss differs in the ninth digit and the runs drift
    apart from there; uninterrupted runs are bit-identical.)"""
    import signal
    import time

    project, env, home = project
    params_file = project / "params.yaml"
    original = params_file.read_text()
    params = yaml.safe_load(original)
    params["train"]["loop"].update(max_epochs=4, batches_per_epoch=100)
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    command = [sys.executable, "-m", "stages.train", "--delta", "1", "--model", "simvp"]
    curve = project / "plots/series/train/simvp-delta1.csv"
    checkpoint = project / ".state/checkpoints/simvp-delta1/last.pt"
    try:
        first = subprocess.run(command, cwd=project, env=env, capture_output=True, text=True)
        assert first.returncode == 0, first.stderr
        uninterrupted = pd.read_csv(curve)
        assert not checkpoint.exists()
        process = subprocess.Popen(command, cwd=project, env=env, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 300
        while not checkpoint.exists() and time.monotonic() < deadline:
            assert process.poll() is None, "training ended before it could be interrupted"
            time.sleep(0.05)
        process.send_signal(signal.SIGKILL)
        process.wait()
        assert checkpoint.exists()
        interrupted_at = torch.load(checkpoint, weights_only=True)["state"]["epoch"]
        assert 1 <= interrupted_at < 4
        resumed = subprocess.run(command, cwd=project, env=env, capture_output=True, text=True)
    finally:
        params_file.write_text(original)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming train@1-simvp after epoch {interrupted_at}" in resumed.stderr
    assert not checkpoint.exists()
    resumed_curve = pd.read_csv(curve)
    assert resumed_curve["epoch"].tolist() == [1, 2, 3, 4]
    before = resumed_curve["epoch"] <= interrupted_at
    pd.testing.assert_frame_equal(resumed_curve[before], uninterrupted[before])
    # the first resumed epoch starts from the checkpoint's weights, optimiser moments and
    # generators: a state lost there would move its losses far more than rounding does (3e-9
    # relative in the train loss, 6e-8 in the validation loss seen)
    losses = ["train_loss", "validation_loss"]
    resumed_epoch = resumed_curve["epoch"] == interrupted_at + 1
    np.testing.assert_allclose(resumed_curve[resumed_epoch][losses],
                               uninterrupted[resumed_epoch][losses], rtol=1e-6)
    np.testing.assert_allclose(resumed_curve[losses], uninterrupted[losses], rtol=1e-2)


def test_flights_become_heightmaps_scored_against_the_true_field(project):
    project, env, home = project
    metrics = json.loads((project / "metrics/perception.json").read_text())
    # alpha 3 input days per delta ending 06-10: 06-08..10 (delta 1) and 06-06, 08, 10 (delta 2)
    assert metrics["clouds"] == 4
    assert sorted(metrics["percentiles"]) == ["2019-06-06", "2019-06-08", "2019-06-09",
                                              "2019-06-10"]
    assert set(metrics["by_statistic"]) == {"max_denoised", "max", "p99.5", "p99", "p95"}
    assert metrics["heightmap"] == metrics["by_statistic"][metrics["statistic"]]
    assert metrics["refused"] == {} and 0 <= metrics["bare_share"] < 0.05
    assert (metrics["grid"]["rows"], metrics["grid"]["cols"]) == (24, 20)
    for quality in metrics["quality"].values():
        assert quality["ground_noise_mm"] > 0 and quality["largest_gap_m"] >= 0
    assert 0 < metrics["heightmap"]["rmse_mm"] < 80
    assert 0 < metrics["gap_fraction"] < 1 and metrics["points_per_flight"] > 1000
    assert set(metrics["growth_error_pct_by_delta"]["p99"]) == {"delta_1", "delta_4"}
    assert metrics["growth_error_pct"]["p99"] >= 0
    for delta in ("delta_1", "delta_2"):
        forecast = metrics["prediction"][delta]
        assert forecast["origin"] == "2019-06-10"
        for model in ("convlstm_unet", "simvp"):
            for source in ("point_cloud", "synthetic"):
                scores = forecast[model][source]
                assert set(scores) == {"rmse_mm", "mae_mm", "mape_pct", "astd_mm"}
                assert scores["rmse_mm"] >= scores["mae_mm"] > 0 and scores["astd_mm"] > 0
    maps = np.load(project / "data/perception/heightmaps.npy")
    assert maps.shape == (4, 24, 20)
    flights = pd.read_parquet(project / "data/lidar/flights.parquet")
    assert len(flights) == 4 and (flights["points"] > 1000).all()
    assert (project / "plots/perception/percentile_tables.png").read_bytes()[:4] == b"\x89PNG"


def line_cloud() -> np.ndarray:
    """Points along one line across the plot: no perimeter, no ground around them."""
    t = np.linspace(0.5, 9.5, 700)
    return np.column_stack([t, 0.8 * t, np.zeros_like(t)])


def _write_bad(kind: str, folder: Path) -> str:
    from adapters.pointclouds import write_cloud

    if kind == "empty":
        write_cloud(np.empty((0, 3)), folder / "empty.las")
        return "empty.las: point cloud is empty"
    write_cloud(line_cloud(), folder / "line.laz")
    return "line.laz: flight refused by the quality gates: perimeter points 0 < 100"


# one refusal by the reader and one by the quality gates: each kind's message is a unit test
# (test_perception_processing, test_pointclouds); here the stage's exit and untouched outputs
@pytest.mark.parametrize("kind", ["empty", "line"])
def test_a_bad_cloud_stops_perceive_naming_the_file_and_writes_nothing(project, kind):
    project, env, home = project
    bad = project / f"bad-{kind}"
    bad.mkdir()
    message = _write_bad(kind, bad)
    outputs = [project / "metrics/perception.json",
               project / "data/perception/heightmaps.npy",
               project / "plots/perception/heightmaps.png"]
    before = [sha256(path) for path in outputs]
    params_file = project / "params.yaml"
    original = params_file.read_text()
    params = yaml.safe_load(original)
    params["perceive"]["input_dir"] = bad.name
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    try:
        result = subprocess.run([sys.executable, "-m", "stages.perceive"], cwd=project, env=env,
                                capture_output=True, text=True)
    finally:
        params_file.write_text(original)
    assert result.returncode == 2
    assert f"{bad.name}/{message}" in result.stderr
    assert [sha256(path) for path in outputs] == before


def test_the_monte_carlo_trials_compare_every_policy_on_the_same_instances(project):
    project, env, home = project
    metrics = json.loads((project / "metrics/plan.json").read_text())
    policies = {"intermittent", "intermittent_submodular", "heuristic", "random", "lawnmower"}
    ceiling = metrics["ceiling"]           # knowing the horizon beats not deploying
    assert 0 < ceiling["perfect_horizon_mm"] < ceiling["no_deployment_mm"]
    for w1 in ("w1_5", "w1_10"):
        summary = metrics[w1]
        assert policies | {"no_deployment", "perfect_horizon", "paired_tests"} == set(summary)
        for policy in policies:
            assert summary[policy]["post_error_mm_mean"] > 0
            assert 0 < summary[policy]["days_used_mean"] <= 3
            low, high = summary[policy]["captured_share_ci_95"]
            assert low <= summary[policy]["captured_share"] <= high, policy
        assert summary["paired_tests"]["intermittent_vs_heuristic"]["trials"] == 4
    # only `intermittent` maximises the paper objective, so only its plans change with w1
    planned = pd.read_parquet(project / "data/plan/trials.parquet")
    by_w1 = planned[planned["w1"].notna()].pivot_table(
        index=["trial", "policy"], columns="w1", values="waiting")
    waiting_per_day = by_w1[10.0] / by_w1[5.0]
    others = waiting_per_day.drop(index="intermittent", level="policy").dropna()
    np.testing.assert_allclose(others, 2.0)   # the same plans, penalised twice as hard
    # every policy plans on the same instances, within the same budget
    trials = pd.read_parquet(project / "data/plan/trials.parquet")
    planned = trials[trials["w1"].notna()]
    assert planned.groupby("trial")["per_day"].nunique().max() == 1
    assert (planned["picks"] <= planned["per_day"] * planned["days"]).all()
    assert (planned["days_used"] <= planned["days"]).all()
    assert set(trials["trial"]) == {0, 1, 2, 3}
    for policy in policies:
        curve = pd.read_csv(project / f"plots/series/plan/budget_curve/{policy}.csv")
        assert curve.columns.tolist() == ["days", "post_error_mm"]
        assert curve["days"].tolist() == [1, 3]
    code = ("import json, mlflow; c = mlflow.MlflowClient();"
            "e = c.get_experiment_by_name('pasture');"
            "r = c.search_runs([e.experiment_id], \"attributes.run_name = 'plan'\")[0];"
            "print(json.dumps(r.data.metrics))")
    logged = in_project(project, env, code)
    assert logged["seconds_all_trials"] > 0 and logged["seconds_per_plan_largest_paper"] > 0
    assert logged["w1_5.intermittent.post_error_mm_mean"] == pytest.approx(
        metrics["w1_5"]["intermittent"]["post_error_mm_mean"])
    for plot in ("policies_w1_5.png", "policies_w1_10.png", "deployments.png",
                 "error_raster.png", "budget_curve.png"):
        assert (project / "plots/plan" / plot).read_bytes()[:4] == b"\x89PNG"


def test_the_gp_comparison_crosses_forecasters_and_placements_on_the_plan_trials(project):
    project, env, home = project
    fits = json.loads((project / "metrics/gp_fit.json").read_text())
    assert set(fits) == {f"{k}-delta{d}" for k in ("paper", "product") for d in (1, 2)}
    for report in fits.values():
        assert np.isfinite(report["log_marginal_likelihood"]) and report["theta"]["noise_var"] > 0
    metrics = json.loads((project / "metrics/gp.json").read_text())
    assert {"prediction", "pipeline", "paired_tests", "mi"} <= set(metrics)
    assert set(metrics["prediction"]) == {"alpha_3"}          # steps 5 and 15 beyond alpha 3
    assert set(metrics["prediction"]["alpha_3"]) == {"convlstm_unet", "simvp", "gp_paper",
                                                     "gp_product"}
    # the table's models and GPs forecast from the same origins, so they share the truth
    truths = {row["truth_mean"] for row in metrics["prediction"]["alpha_3"].values()}
    assert len(truths) == 1, truths
    placements = ("no_deployment", "intermittent", "intermittent_submodular",
                  "mutual_information", "heuristic")
    assert set(metrics["pipeline"]) == ({f"{f}+{p}" for f in ("dl", "gp") for p in placements}
                                        | {"dl+perfect_horizon"})     # the DL's ceiling
    assert set(metrics["ceiling"]) == {"dl"}
    assert set(metrics["ceiling"]["dl"]["captured_share"]) == set(placements) - {"no_deployment"}
    for row in metrics["pipeline"].values():
        assert row["post_error_mm_mean"] > 0 and "second" not in json.dumps(row)
    assert metrics["paired_tests"]["dl+intermittent_vs_gp+mutual_information"]["trials"] == 3
    assert metrics["mi"]["grid"] == [24, 20, 3] and metrics["mi"]["dense_grid"] == [4, 4, 3]
    assert metrics["mi"]["dense_max_rel_error"] <= 1e-8
    # the DL rows are the plan stage's trials: same instances, same noise, same numbers
    ours = pd.read_parquet(project / "data/gp/comparison/trials.parquet")
    plan = pd.read_parquet(project / "data/plan/trials.parquet")
    plan = plan[(plan["w1"] == 5.0) | plan["w1"].isna()]
    for placement in ("no_deployment", "intermittent", "intermittent_submodular", "heuristic"):
        mine = ours[ours["combination"] == f"dl+{placement}"].set_index("trial")["post_error_mm"]
        theirs = plan[plan["policy"] == placement].set_index("trial")["post_error_mm"]
        np.testing.assert_allclose(mine, theirs.loc[mine.index], rtol=1e-12)
    tables = (project / "metrics/gp_tables.md").read_text()
    assert "| dl+intermittent |" in tables and "36.09" in tables   # ours beside the paper's
    for plot in ("prediction_maps.png", "pipeline_errors.png", "error_maps.png",
                 "deployments_gp.png"):
        assert (project / "plots/gp" / plot).read_bytes()[:4] == b"\x89PNG"
    series = sorted(p.name for p in (project / "plots/series/gp/pipeline").glob("*.csv"))
    assert len(series) == 11


# The stages whose deps hold the GP fits (dvc.yaml), in DAG order: gp reads evaluate's scores.
GP_READERS = ("evaluate", "gp")
TRACKED_SUFFIXES = (".json", ".csv", ".md")


def _declared_outputs(stage: dict) -> list[str]:
    return [next(iter(out)) if isinstance(out, dict) else out
            for key in ("outs", "metrics", "plots") for out in stage.get(key, [])]


def _tracked_metric_files(root: Path, declared: list[str]) -> dict[str, str]:
    """sha256 of each json, csv and md file among (or under) the declared outputs."""
    files = {}
    for name in declared:
        path = root / name
        for file in ([path] if path.is_file() else sorted(path.rglob("*"))):
            if file.is_file() and file.suffix in TRACKED_SUFFIXES:
                files[file.relative_to(root).as_posix()] = sha256(file)
    return files


def _stale_deps(root: Path, lock: dict, stages: tuple[str, ...]) -> list[str]:
    """The deps of `stages` whose files are not those dvc.lock records."""
    from adapters.tracking import dvc_md5

    return sorted({dep["path"] for stage in stages for dep in lock["stages"][stage]["deps"]
                   if not (root / dep["path"]).exists()
                   or dvc_md5(root / dep["path"]) != dep["md5"]})


def test_a_refit_differing_in_the_last_bits_changes_no_tracked_metric(project, tmp_path):
    """Issue 34: a fit on another CPU differs from ours at ~1e-14 and must change no tracked
    output. Every stored GP hyperparameter, as `load_gp` reads it, is moved by 1e-12 relative
    (a seeded random sign each: below the 9 digits the fits are stored at, so written at full
    precision past that rounding); the stages that read the fits rerun in a copy of the
    project and write the same json, csv and md files, byte for byte, as `dvc repro` did."""
    from adapters.gp_store import THETA_DIGITS
    from adapters.tables import significant
    from adapters.tracking import dvc_md5

    project, env, home = project
    pipeline = yaml.safe_load((project / "dvc.yaml").read_text())["stages"]
    assert tuple(name for name, stage in pipeline.items()
                 if "data/gp/fits" in stage["deps"]) == GP_READERS
    declared = [out for name in GP_READERS for out in _declared_outputs(pipeline[name])]
    before = _tracked_metric_files(project, declared)
    assert {"metrics/evaluate.json", "metrics/headline/evaluate.json", "metrics/gp.json",
            "metrics/headline/gp.json", "metrics/gp_tables.md"} <= set(before)
    series = [name.rsplit("/", 1)[0] for name in before if name.endswith(".csv")]
    assert {folder: series.count(folder) for folder in set(series)} == {
        "plots/series/evaluate/rmse_by_lead": 2 * 12, "plots/series/evaluate/pit": 2 * 7,
        "plots/series/evaluate/reliability": 2 * 7, "plots/series/gp/pipeline": 11}
    # the fixture's outputs are still those `dvc repro` made (dvc.lock), not a later test's
    lock = yaml.safe_load((project / "dvc.lock").read_text())
    recorded = {out["path"]: out["md5"] for name in GP_READERS
                for out in lock["stages"][name]["outs"]}
    assert {path: dvc_md5(project / path) for path in recorded} == recorded

    # the project less its DVC cache and MLflow store (the stages open a fresh one): 25 MB
    copy = tmp_path / "project"
    skipped = {project: {"mlflow.db", "mlruns", ".state", "offline-plots", "plans"},
               project / ".dvc": {"cache", "tmp"}}
    shutil.copytree(project, copy, symlinks=True,
                    ignore=lambda folder, names: skipped.get(Path(folder), set()) & set(names))
    home_copy = tmp_path / "home"
    home_copy.mkdir()
    env_copy = project_environment(copy, home_copy)
    stale = _stale_deps(copy, lock, GP_READERS)
    if stale:   # a test before this one changed an input (a model retrained): dvc.lock's again
        for args in (("config", "--local", "cache.dir", str(project / ".dvc/cache")),
                     ("config", "--local", "cache.type", "copy"),   # never a link into it
                     ("checkout", "--force")):
            restored = dvc(copy, env_copy, *args)
            assert restored.returncode == 0, (stale, restored.stdout + restored.stderr)
        assert _stale_deps(copy, lock, GP_READERS) == [], stale

    rng = np.random.default_rng(34)
    fits = sorted((copy / "data/gp/fits").glob("*.json"))
    assert len(fits) == 2 * 2                                # paper and product, delta 1 and 2
    for fit in fits:
        description = json.loads(fit.read_text())
        theta = description["theta"]
        for name in sorted(theta):
            stored = theta[name]
            theta[name] = stored * (1 + 1e-12 * rng.choice((-1.0, 1.0)))
            assert theta[name] != stored and significant(theta[name], THETA_DIGITS) == stored
        fit.write_text(json.dumps(description, indent=2, sort_keys=True) + "\n")  # every digit
        assert json.loads(fit.read_text())["theta"] == theta

    for name in GP_READERS:                      # as `dvc repro` does: outputs removed first
        for out in _declared_outputs(pipeline[name]):
            path = copy / out
            shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)
        result = subprocess.run([sys.executable, "-m", f"stages.{name}"], cwd=copy,
                                env=env_copy, capture_output=True, text=True, timeout=900)
        assert result.returncode == 0, result.stderr[-3000:]
    after = _tracked_metric_files(copy, declared)
    changed = sorted(name for name in before.keys() | after.keys()
                     if before.get(name) != after.get(name))
    assert changed == [], changed
    assert list(home_copy.iterdir()) == []


def test_pasture_plan_writes_a_deployment_plan_and_its_forecast(project):
    project, env, home = project
    command = [sys.executable, "-m", "flows.cli", "plan", "--origin", "2020-06-10", "--days",
               "2", "--per-day", "4", "--robots", "2", "--out", "plans/0610"]
    result = subprocess.run(command, cwd=project, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    table = pd.read_csv(project / "plans/0610/plan.csv")
    assert len(table) == 8 and table["date"].nunique() <= 2
    # two robots share a day's four picks: each flies a tour of two
    assert (table.groupby(["date", "robot"]).size() == 2).all()
    assert ((table["x_m"] > 0) & (table["x_m"] < 12) & (table["y_m"] > 0)
            & (table["y_m"] < 10)).all()
    assert (pd.to_datetime(table["date"]) > pd.Timestamp("2020-06-10")).all()
    # the simulated field has no CRS: local metres, in a file no GIS takes for GeoJSON
    assert not (project / "plans/0610/plan.geojson").exists()
    features = json.loads((project / "plans/0610/plan.local.json").read_text())["features"]
    np.testing.assert_allclose([f["geometry"]["coordinates"] for f in features],
                               table[["x_m", "y_m"]].to_numpy(), atol=1e-4)
    # a tour per robot and day within the battery; ground-station missions need a CRS
    routed = json.loads((project / "plans/0610/tours.json").read_text())
    assert routed["routing"]["picks_planned"] == 8 and routed["routing"]["picks_dropped"] == 0
    assert routed["routing"]["utility_flown"] == routed["routing"]["utility_planned"]
    tours = routed["tours"]
    assert [len(tour["picks"]) for tour in tours] == [2] * len(tours)
    assert sorted(pick for tour in tours for pick in tour["picks"] + tour["dropped"]) == list(
        range(8))
    assert all(0 < tour["duration_s"] <= tour["battery_s"] for tour in tours)
    assert not (project / "plans/0610/missions").exists()
    import rasterio

    with rasterio.open(project / "plans/0610/forecast_std.tif") as tif:
        assert tif.count == 3 and tif.shape == (20, 24) and tif.crs is None
        assert tif.descriptions[0] > "2020-06-10" and (tif.read() > 0).all()
    team = project / "team.csv"
    team.write_text("noise_mm,speed\n1.0,2.0\n")
    bad = subprocess.run([*command[:-1], "plans/bad", "--team", str(team)], cwd=project,
                         env=env, capture_output=True, text=True)
    assert bad.returncode == 2
    assert "team.csv: missing columns ['cost']" in bad.stderr
    assert not (project / "plans/bad").exists()


def test_the_season_compares_every_schedule_over_the_test_years_in_pairs(project):
    project, env, home = project
    season = json.loads((project / "metrics/season.json").read_text())
    schedules = {"adaptive", "heuristic", "every_7_days", "oracle", "best_phase",
                 # adaptive with each trigger alone and all together (its default: none)
                 "adaptive_with_innovation", "adaptive_with_management",
                 "adaptive_with_growth", "adaptive_with_growth_innovation_management"}
    assert set(season) == schedules | {"by_year", "paired_vs_every_7_days", "seasons", "months",
                                       "years", "calibration"}
    assert season["seasons"] == 2 and season["years"] == [2019, 2020]    # two test years
    assert season["months"] == 2 * 3                      # May to July 9 of each, paired
    for name in schedules:
        entry = season[name]
        assert set(entry) == {"nowcast_rmse_mm", "forecast7_rmse_mm", "deployment_days",
                              "measurements"}, name
        assert 0 < entry["nowcast_rmse_mm"] < 200 and 0 < entry["forecast7_rmse_mm"] < 300
        assert set(season["by_year"]["2020"][name]) == set(entry)
    assert season["every_7_days"]["deployment_days"] == pytest.approx(70 / 7, abs=1)
    for budgeted in schedules - {"every_7_days", "best_phase"}:
        assert season[budgeted]["deployment_days"] <= 70 // 7, budgeted
    calibration = season["calibration"]        # on the one validation year's season
    assert calibration["validation_seasons"] == 1 and calibration["spread_factor"] > 0
    # a smaller spread makes every innovation ratio larger, a larger one smaller
    assert (calibration["spread_factor"] < 1) == (
        calibration["innovation_ratio_median"] > calibration["innovation_ratio_median_uncalibrated"])
    assert season["adaptive"]["measurements"] == 16 * season["adaptive"]["deployment_days"]
    # the best phase in hindsight is never worse than the phases' mean, season by season
    assert season["best_phase"]["nowcast_rmse_mm"] <= season["every_7_days"]["nowcast_rmse_mm"]
    paired = season["paired_vs_every_7_days"]
    assert set(paired) == schedules - {"every_7_days"}
    for name, entry in paired.items():
        low, high = entry["ci95"]
        assert low <= entry["mean_difference_mm"] <= high and entry["n"] == 6, name
    assert paired["best_phase"]["mean_difference_mm"] <= 0
    headline = json.loads((project / "metrics/headline/season.json").read_text())
    assert headline == {"nowcast_rmse_mm": season["adaptive"]["nowcast_rmse_mm"],
                        "gain_mm": -paired["adaptive"]["mean_difference_mm"]}
    table = pd.read_parquet(project / "data/season/seasons.parquet")
    assert len(table) == 2 * (1 + 3) * len(schedules)     # each season whole and by month
    first = table[(table["year"] == 2019) & (table["schedule"] == "adaptive")
                  & (table["period"] == "season")]
    series = pd.read_csv(project / "plots/series/season/nowcast/adaptive.csv")
    assert len(series) == 70 and series["date"].iloc[0] == "2019-05-01"
    assert series["date"].iloc[-1] == "2019-07-09"
    assert (series["flown"] > 0).sum() == first["deployment_days"].item()
    oracle = pd.read_csv(project / "plots/series/season/nowcast/oracle.csv")
    assert 0 < (oracle["flown"] > 0).sum() <= 10
    assert (project / "plots/season/season.png").read_bytes()[:4] == b"\x89PNG"


def test_the_monitor_forecasts_the_pipelines_flights_with_the_champion(project):
    """The monitoring flow against what `dvc repro` made: the lidar stage's flights, and the
    registry's champion of stride 1 where evaluate gave one (else the clear error)."""
    project, env, home = project
    inbox = project / "data/monitor/e2e/inbox"
    inbox.mkdir(parents=True)
    flights = sorted((project / "data/lidar").glob("*.laz"))[-3:]
    for path in flights:
        shutil.copy(path, inbox / path.name)
    last = flights[-1].stem
    champion = in_project(project, env, "import json; from adapters.model_registry import "
                          "champion_uri; print(json.dumps(champion_uri(1)))")
    result = subprocess.run([sys.executable, "-m", "flows.cli", "monitor", "run", "--pasture",
                             "e2e", "--date", last], cwd=project, env=env, capture_output=True,
                            text=True, timeout=600)
    if champion is None:
        assert result.returncode == 2
        assert "no registered model of stride 1 has the alias 'champion'" in result.stderr
        return
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert [row["status"] for row in report["ingested"]] == ["ingested"] * 3
    assert report["forecast"]["model"] == champion
    mission = project / "data/monitor/e2e/missions" / last
    assert {"plan.csv", "plan.local.json", "forecast_mean.tif", "forecast_std.tif",
            "report.md"} <= {p.name for p in mission.iterdir()}
    again = subprocess.run(result.args, cwd=project, env=env, capture_output=True, text=True,
                           timeout=600)
    assert again.returncode == 0
    assert json.loads(again.stdout.strip().splitlines()[-1])["ingested"] == []


def test_a_dvc_experiment_names_its_runs_in_mlflow(project):
    """`dvc exp run` sets DVC_EXP_NAME and DVC_EXP_BASELINE_REV; the run carries both and is
    named after the experiment."""
    project, env, home = project
    for key, value in (("user.name", "test"), ("user.email", "test@example.invalid")):
        subprocess.run(["git", "config", key, value], cwd=project, check=True)  # exp commits
    result = dvc(project, env, "exp", "run", "--name", "lineage-check", "--force",
                 "--single-item", "synthesize")
    assert result.returncode == 0, result.stdout + result.stderr
    code = ("import json, mlflow; c = mlflow.MlflowClient();"
            "e = c.get_experiment_by_name('pasture');"
            "r = c.search_runs([e.experiment_id],"
            " \"tags.`dvc.experiment` = 'lineage-check'\");"
            "print(json.dumps([[x.info.run_name, x.data.tags] for x in r]))")
    ((name, tags),) = in_project(project, env, code)
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=project, capture_output=True,
                          text=True, check=True).stdout.strip()
    assert name == "synthesize (lineage-check)" and tags["dvc.stage"] == "synthesize"
    assert tags["dvc.baseline_rev"] == head and tags["code_changed"] == "false"
