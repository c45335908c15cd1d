"""The Prefect flow runs DVC's own stage graph: order from DVC, independent stages together."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flows.pipeline import execution_order, stage_dependencies
from tests.conftest import REPO_ROOT, project_environment

STAGE = textwrap.dedent("""
    import json, sys, time
    name, inputs = sys.argv[1], sys.argv[2:]
    start = time.time()
    time.sleep(3.0)
    data = "".join(open(p).read() for p in inputs) + name
    open(f"{name}.out", "w").write(data)
    json.dump({"start": start, "end": time.time()}, open(f"{name}.time.json", "w"))
""")
DVC_YAML = textwrap.dedent("""
    stages:
      left:
        cmd: python stage.py left
        deps: [stage.py]
        outs: [left.out, {left.time.json: {cache: false}}]
      right:
        cmd: python stage.py right
        deps: [stage.py]
        outs: [right.out, {right.time.json: {cache: false}}]
      join:
        cmd: python stage.py join left.out right.out
        deps: [left.out, right.out]
        outs: [join.out, {join.time.json: {cache: false}}]
""")


def test_stage_graph_comes_from_dvc():
    dependencies = stage_dependencies(REPO_ROOT)
    assert dependencies["synthesize"] == ["growth", "height", "weather"]
    assert dependencies["weather"] == []
    assert dependencies["crop_ensemble"] == ["growth", "height", "weather"]
    assert "crop_ensemble" in dependencies["evaluate"]
    assert dependencies["validate_growth"] == []          # reads only its experiment files
    order = [name for name in execution_order(dependencies) if name != "validate_growth"]
    assert order[:5] == ["weather", "growth", "height", "crop_ensemble", "synthesize"]


def test_execution_order_rejects_cycles():
    assert execution_order({"b": ["a"], "a": [], "c": ["a"]}) == ["a", "b", "c"]
    with pytest.raises(ValueError, match="cycle"):
        execution_order({"a": ["b"], "b": ["a"]})


def dvc_project(tmp_path: Path, dvc_yaml: str,
                api: str | None = None) -> tuple[Path, dict[str, str], Path]:
    """A git + DVC project of three tiny stages, with its own Prefect home and an empty HOME;
    its flows report to the Prefect server at `api` (None: an ephemeral one, as `make flow`)."""
    project = tmp_path / "project"
    project.mkdir()
    (project / "stage.py").write_text(STAGE)
    (project / "dvc.yaml").write_text(dvc_yaml)
    home = tmp_path / "home"
    home.mkdir()
    env = project_environment(REPO_ROOT, home)
    env["PREFECT_HOME"] = str(tmp_path / "prefect")
    env["DVC_SITE_CACHE_DIR"] = str(tmp_path / "dvc-site")
    if api is not None:
        env["PREFECT_API_URL"] = api
    for command in (["git", "init", "-q"], [sys.executable, "-m", "dvc", "init", "-q"]):
        subprocess.run(command, cwd=project, env=env, check=True)
    return project, env, home


@pytest.mark.slow
def test_flow_runs_independent_stages_concurrently(tmp_path, prefect_api):
    project, env, home = dvc_project(tmp_path, DVC_YAML, prefect_api)
    var_tmp = os.stat("/var/tmp").st_mtime_ns
    run_flow = [sys.executable, "-c", "from flows.pipeline import pipeline; "
                "print('ORDER', pipeline(root='.', parallel=2))"]
    result = subprocess.run(run_flow, cwd=project, env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "ORDER ['left', 'right', 'join']" in result.stdout
    times = {name: json.loads((project / f"{name}.time.json").read_text())
             for name in ("left", "right", "join")}
    assert times["left"]["start"] < times["right"]["end"]
    assert times["right"]["start"] < times["left"]["end"]  # the two overlapped
    assert times["join"]["start"] >= max(times["left"]["end"], times["right"]["end"])
    assert (project / "join.out").read_text() == "leftrightjoin"
    assert "Running stage 'join'" in result.stdout + result.stderr
    lock = (project / "dvc.lock").read_text()
    assert all(f"  {name}:" in lock for name in ("left", "right", "join"))
    # a second run finds every stage up to date and reruns none
    again = subprocess.run(run_flow, cwd=project, env=env, capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    assert "Running stage" not in again.stdout + again.stderr
    assert json.loads((project / "left.time.json").read_text()) == times["left"]
    assert list(home.iterdir()) == []
    assert os.stat("/var/tmp").st_mtime_ns == var_tmp  # nothing created there, even briefly


@pytest.mark.slow
def test_a_failing_stage_fails_the_flow_and_skips_downstream(tmp_path):
    failing = DVC_YAML.replace("python stage.py right", "python -c 'raise SystemExit(3)'")
    project, env, _ = dvc_project(tmp_path, failing)
    result = subprocess.run([sys.executable, "-m", "flows.pipeline"], cwd=project, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode != 0
    assert "DVC stage 'right' failed with exit code" in result.stdout + result.stderr
    assert (project / "left.out").exists() and not (project / "join.out").exists()


@pytest.mark.slow
def test_parallel_one_runs_stages_one_at_a_time(tmp_path, prefect_api):
    """CPU-bound stages (training) thrash when more run than there are cores to spare."""
    project, env, home = dvc_project(tmp_path, DVC_YAML, prefect_api)
    run_flow = [sys.executable, "-c", "from flows.pipeline import pipeline; "
                "pipeline(root='.', parallel=1)"]
    result = subprocess.run(run_flow, cwd=project, env=env, capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    times = {name: json.loads((project / f"{name}.time.json").read_text())
             for name in ("left", "right")}
    first, second = sorted(times.values(), key=lambda span: span["start"])
    assert first["end"] <= second["start"]
