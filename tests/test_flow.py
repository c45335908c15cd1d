"""The Prefect flow runs DVC's own stage graph: order from DVC, independent stages together, each
task waiting for its upstream ones, and stages DVC finds up to date finished without DVC."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flows.pipeline import StageSlots, execution_order, read_pipeline, stage_dependencies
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


def test_read_pipeline_gives_direct_upstream_and_matrix_addresses():
    dependencies, changed = read_pipeline(REPO_ROOT)
    assert dependencies["synthesize"] == ["height"]
    assert dependencies["height"] == ["growth"] and dependencies["weather"] == []
    trained = sorted(name for name in dependencies if name.startswith("train@"))
    assert trained and all(dependencies[name] == ["growth", "synthesize"] for name in trained)
    assert changed <= set(dependencies)       # status keys are the stages' addresses


def test_stage_slots_start_ready_stages_in_run_order():
    """A free slot goes to the first ready stage in the order, whichever thread asks first;
    a stage whose task ended without finishing (a failed upstream) holds nothing up."""
    import threading

    slots = StageSlots(1, ["a", "b", "c", "d"], {"a": [], "b": [], "c": ["a"], "d": []})
    started: list[str] = []

    def run(stage: str) -> None:
        with slots.slot(stage):
            started.append(stage)

    threads = {stage: threading.Thread(target=run, args=(stage,)) for stage in "dcb"}
    for thread in threads.values():
        thread.start()
    slots.forget("a")                       # a never ran: c, downstream of it, never is ready
    for stage in "bd":
        threads[stage].join(timeout=30)
        assert not threads[stage].is_alive()
    assert started == ["b", "d"]
    assert threads["c"].is_alive()
    slots.finish("a")                       # (as if a had been up to date after all)
    threads["c"].join(timeout=30)
    assert started == ["b", "d", "c"]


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


LOGGED_STAGE = textwrap.dedent("""
    import sys
    name, inputs = sys.argv[1], sys.argv[2:]
    with open("commands.log", "a") as log:
        log.write(name + "\\n")
    data = "".join(open(p).read() for p in inputs) + name
    open(f"{name}.out", "w").write(data)
""")
CHAIN_YAML = textwrap.dedent("""
    stages:
      a:
        cmd: python logged.py a a.in
        deps: [logged.py, a.in]
        params: [chain.size]
        outs: [a.out]
      b:
        cmd: python logged.py b a.out
        deps: [a.out]
        outs: [b.out]
      c:
        cmd: python logged.py c b.out
        deps: [b.out]
        outs: [c.out]
      lone:
        cmd: python logged.py lone lone.in
        deps: [logged.py, lone.in]
        params: [lone.size]
        outs: [lone.out]
""")


def task_runs_of_flow_run(env: dict[str, str], flow_run_id: str) -> dict[str, dict]:
    """Each task run of the flow run, by name: its id and the task run ids it waited for, read
    from the Prefect API at `env["PREFECT_API_URL"]`."""
    code = textwrap.dedent(f"""
        import json
        from prefect.client.orchestration import get_client
        from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterId
        with get_client(sync_client=True) as client:
            runs = client.read_task_runs(flow_run_filter=FlowRunFilter(
                id=FlowRunFilterId(any_=["{flow_run_id}"])))
        print(json.dumps({{run.name: {{
            "id": str(run.id), "state": run.state.type.value,
            "wait_for": sorted(str(i.id) for i in run.task_inputs.get("wait_for", []))}}
            for run in runs}}))
    """)
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                            text=True, timeout=120, check=True)
    return json.loads(result.stdout)


def reproduced_chain(tmp_path: Path, api: str | None = None) -> tuple[Path, dict[str, str]]:
    """The chain a -> b -> c and the independent stage `lone`, each logging its command to
    commands.log, reproduced once (every stage up to date)."""
    project, env, _ = dvc_project(tmp_path, CHAIN_YAML, api)
    (project / "logged.py").write_text(LOGGED_STAGE)
    (project / "a.in").write_text("1")
    (project / "lone.in").write_text("1")
    (project / "params.yaml").write_text("chain: {size: 1}\nlone: {size: 1}\n")
    subprocess.run([sys.executable, "-m", "dvc", "repro", "-q"], cwd=project, env=env,
                   check=True)
    return project, env


@pytest.mark.slow
def test_up_to_date_stages_skip_dvc_and_tasks_wait_for_their_upstream(tmp_path, prefect_api):
    project, env = reproduced_chain(tmp_path, prefect_api)
    log = project / "commands.log"
    assert sorted(log.read_text().split()) == ["a", "b", "c", "lone"]
    log.unlink()
    run_flow = [sys.executable, "-c", textwrap.dedent(f"""
        from flows.pipeline import pipeline
        state = pipeline(root={str(project)!r}, parallel=2, return_state=True)
        print('FLOW_RUN', state.state_details.flow_run_id)
        print('ORDER', state.result())
    """)]

    # (a) everything up to date: no stage command and no DVC started, each task says so (the
    # flow runs in another folder: stage addresses are the project's, `a` not `project/...:a`)
    result = subprocess.run(run_flow, cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=300)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "ORDER ['a', 'lone', 'b', 'c']" in result.stdout
    assert not log.exists()
    for stage in ("a", "b", "c", "lone"):
        assert f"{stage}: up to date" in output
    assert "didn't change" not in output and "Running stage" not in output

    # (b) a's dependency changed: a, b and c run in that order, the independent stage does not
    (project / "a.in").write_text("2")
    result = subprocess.run(run_flow, cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=300)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert log.read_text().split() == ["a", "b", "c"]
    assert (project / "c.out").read_text() == "2abc"
    assert "lone: up to date" in output and "Running stage 'lone'" not in output
    status = subprocess.run([sys.executable, "-m", "dvc", "status", "--json"], cwd=project,
                            env=env, capture_output=True, text=True, check=True)
    assert json.loads(status.stdout) == {}

    # (c) the task runs carry their upstream task runs as `wait_for` in the Prefect API
    flow_run_id = next(line.split()[1] for line in result.stdout.splitlines()
                       if line.startswith("FLOW_RUN "))
    runs = task_runs_of_flow_run(env, flow_run_id)
    assert sorted(runs) == ["a", "b", "c", "lone"]
    assert all(run["state"] == "COMPLETED" for run in runs.values())
    assert runs["a"]["wait_for"] == [] and runs["lone"]["wait_for"] == []
    assert runs["b"]["wait_for"] == [runs["a"]["id"]]
    assert runs["c"]["wait_for"] == [runs["b"]["id"]]

    # (d) DVC's status, params included (each params file parsed once), names what changed
    (project / "params.yaml").write_text("chain: {size: 1}\nlone: {size: 2}\n")
    read = [sys.executable, "-c", "from pathlib import Path; from flows.pipeline import "
            f"read_pipeline; print(sorted(read_pipeline(Path({str(project)!r}))[1]))"]
    changed = subprocess.run(read, cwd=tmp_path, env=env, capture_output=True, text=True,
                             timeout=120, check=True)
    assert changed.stdout.split("\n")[-2] == "['lone']"


def test_pasture_run_with_nothing_to_do_and_no_server_says_so_without_a_flow(tmp_path):
    """No PREFECT_API_URL and every stage up to date: one line, no temporary Prefect server
    and no stage command; with a changed input the same command runs the flow."""
    project, env = reproduced_chain(tmp_path)
    (project / "commands.log").unlink()
    env.pop("PREFECT_API_URL", None)
    result = subprocess.run([sys.executable, "-m", "flows.cli", "run", "--root", str(project)],
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ("pasture run: all 4 stages are up to date: nothing to run "
                                     "(set PREFECT_API_URL to record the run in a Prefect "
                                     "server)")
    assert "Starting temporary server" not in result.stderr + result.stdout
    assert not (project / "commands.log").exists()
    assert list((tmp_path / "prefect").glob("*")) == []   # no server's database was made
