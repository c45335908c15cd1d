"""End to end: a copy of the working tree runs `dvc repro` on tiny params, as a user would."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from stages import environment
from stages.io import open_heightmaps
from tests.conftest import copy_working_tree, project_environment

pytestmark = pytest.mark.slow


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def dvc(project: Path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=project, env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def project(tmp_path_factory) -> tuple[Path, dict[str, str], Path]:
    root = tmp_path_factory.mktemp("e2e")
    project = copy_working_tree(root / "project")
    home = root / "home"
    home.mkdir()
    params = yaml.safe_load((project / "params.yaml").read_text())
    params["weather"].update(first_year=2017, last_year=2020)
    params["synthesize"]["grid"].update(rows=24, cols=20)
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    env = project_environment(project, home)
    return project, env, home


def test_repro_runs_the_whole_dag_hermetically(project):
    project, env, home = project
    var_tmp = os.stat("/var/tmp").st_mtime_ns
    result = dvc(project, env, "repro")
    assert result.returncode == 0, result.stdout + result.stderr
    for stage in ("weather", "growth", "height", "synthesize"):
        assert f"Running stage '{stage}'" in result.stdout
    height = json.loads((project / "metrics/height.json").read_text())
    assert height["sites"] == ["central-iowa"] and height["years"] == [2017, 2020]
    assert height["n_days"] == 1461
    assert 80 <= height["growing_season_mean_mm"] <= 250 and height["winter_min_mm"] >= 20
    synth = json.loads((project / "metrics/synthesize.json").read_text())
    assert synth["shape"] == [1461, 24, 20]
    assert synth["max_abs_mean_error_mm"] < 0.5 and synth["min_height_mm"] >= 0
    assert synth["seconds"] > 0
    for plot in ("plots/height/history.png", "plots/synthesize/example_maps.png",
                 "plots/synthesize/mean_vs_history.png"):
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
    assert maps.grid["rows"] == 24 and maps.grid["cols"] == 20
    assert maps.index["frame"].tolist() == list(range(len(maps.index)))
    np.testing.assert_allclose(maps.heights.mean(axis=(1, 2)), maps.index["mean_mm"], atol=1e-3)
    np.testing.assert_allclose(maps.index["mean_mm"], maps.index["history_mm"], atol=0.5)
    assert set(maps.index["split"]) == {"train", "validation", "test"}
    assert maps.index.loc[maps.index["split"] == "test", "year"].unique().tolist() == [2020]


def test_synthesize_run_is_tracked_in_the_repository_mlflow_store(project):
    project, env, home = project
    code = (
        "import mlflow, json;"
        "c = mlflow.MlflowClient();"
        "e = c.get_experiment_by_name('pasture');"
        "runs = c.search_runs([e.experiment_id]);"
        "print(json.dumps({'location': e.artifact_location, 'names': [r.info.run_name for r in runs],"
        " 'metric': runs[0].data.metrics['max_abs_mean_error_mm'],"
        " 'rows': runs[0].data.params['grid.rows'],"
        " 'artifacts': [a.path for a in c.list_artifacts(runs[0].info.run_id)]}))"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=project, env=env,
                            capture_output=True, text=True, check=True)
    info = json.loads(result.stdout.strip().splitlines()[-1])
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
