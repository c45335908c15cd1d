"""The monitoring flow of one pasture, on real files and a real MLflow registry: flights in a
drop folder to a state, a forecast by the registry's alias, a plan and mission files; bad
files quarantined; crash safety (a process killed at every step, then run again); one run at a
time; and a real Prefect server serving the flow on a cron schedule."""

from __future__ import annotations

import datetime
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyproj
import pytest
import torch
import yaml

from adapters import catalog
from adapters.model_registry import register_forecaster
from adapters.model_store import load_trained, save_trained
from adapters.monitor_store import MonitorStore, PastureBusy, pasture_folder
from adapters.params import PARAMS_FILE, load_params
from adapters.pointclouds import write_cloud
from adapters.tracking import configure_tracking
from flows.monitor import MonitorRun
from pasture.errors import InputError
from pasture.prediction.models import SequenceShape, build_model
from pasture.prediction.sequences import FeatureEncoder
from tests.conftest import REPO_ROOT, project_environment
from tests.field_project import GRID, UTM_15N, UTM_ORIGIN, flight_points, to_map

ALPHA = 3
FLIGHT_DAYS = [datetime.date(2020, 6, 1), datetime.date(2020, 6, 3), datetime.date(2020, 6, 6)]
AS_OF = datetime.date(2020, 6, 6)


def field_on(day: datetime.date) -> np.ndarray:
    """The pasture's true heights (mm) on `day`: a relief that grows 3 mm a day."""
    x = np.linspace(0, np.pi, GRID.rows)[:, None]
    y = np.linspace(0, np.pi, GRID.cols)[None, :]
    return (120 + 30 * np.sin(x) * np.cos(y) + 3 * (day - FLIGHT_DAYS[0]).days).astype(
        np.float32)


def flight_file(folder: Path, day: datetime.date, name: str | None = None,
                crs: bool = True) -> Path:
    points = flight_points(field_on(day), seed=day.toordinal())
    path = folder / (name or f"{day.isoformat()}.laz")
    if crs:
        write_cloud(to_map(points, UTM_ORIGIN, 0.0), path, acquired=day,
                    crs_wkt=pyproj.CRS(UTM_15N).to_wkt())
    else:
        write_cloud(points, path, acquired=day)
    return path


@pytest.fixture(scope="module")
def registry(tmp_path_factory) -> dict[str, str]:
    """A real MLflow store with a small SimVP of this field registered as the champion of
    stride 1, its spread calibration tagged as `evaluate` tags it."""
    import mlflow

    root = tmp_path_factory.mktemp("registry")
    env = {"MLFLOW_TRACKING_URI": f"sqlite:///{root}/mlflow.db",
           "PASTURE_MLFLOW_ARTIFACT_ROOT": str(root / "mlruns")}
    with pytest.MonkeyPatch.context() as patch:
        for key, value in env.items():
            patch.setenv(key, value)
        configure_tracking("monitor-test")
        climatology = tuple(120.0 + 20.0 * np.sin(np.arange(365) / 58.0))
        encoder = FeatureEncoder(ALPHA, 1, 120.0, 25.0, climatology, "climatology")
        shape = SequenceShape(encoder.input_channels, encoder.future_channels, ALPHA, ALPHA)
        hyperparameters = {"patch": 2, "hidden": 8, "blocks": 1, "kernel": 3, "dropout": 0.2,
                           "climatology_anchor": True, "level_branch": 8}
        torch.manual_seed(0)
        module = build_model("simvp", shape, hyperparameters)
        with torch.no_grad():                   # as trained: no zero-initialised head
            for parameter in module.parameters():
                parameter.add_(0.05 * torch.randn_like(parameter))
        folder = root / "simvp-delta1"
        save_trained(folder, "simvp", shape, hyperparameters, encoder, module.state_dict(), {})
        example = np.stack([field_on(FLIGHT_DAYS[0])] * ALPHA)[None].astype(np.float64)
        with mlflow.start_run():
            name, version = register_forecaster(load_trained(folder), folder, example,
                                                np.arange(150, 150 + 2 * ALPHA)[None])
        client = mlflow.MlflowClient()
        client.set_registered_model_alias(name, "champion", version)
        client.set_model_version_tag(name, version, "spread_scale", json.dumps([1.5] * ALPHA))
        yield env


@pytest.fixture
def project(tmp_path, registry, monkeypatch) -> Path:
    """A project folder: the default params on this 20 x 20 field in UTM 15N, a small
    season budget, and the pasture `north` with an empty inbox."""
    for key, value in registry.items():
        monkeypatch.setenv(key, value)
    params = yaml.safe_load((REPO_ROOT / PARAMS_FILE).read_text())
    params["synthesize"]["grid"] = {"rows": GRID.rows, "cols": GRID.cols,
                                    "extent_x_m": GRID.extent_x_m,
                                    "extent_y_m": GRID.extent_y_m}
    params["perceive"]["plot"] |= {"origin_m": list(UTM_ORIGIN), "crs": None}
    params["monitor"] |= {"budget": {"days": 3, "per_day": 4}, "statistic": 99.0,
                          "mc_samples": 4, "robots": 2}
    (tmp_path / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def monitor_run(project: Path, pasture: str, as_of: datetime.date, store: MonitorStore
                ) -> MonitorRun:
    params = load_params(project / PARAMS_FILE)
    return MonitorRun(pasture, as_of, params, project, store,
                      pasture_folder(params, project, pasture) / catalog.MONITOR_INBOX,
                      log=lambda _: None)


def run_once(project: Path, pasture: str, as_of: datetime.date = AS_OF) -> dict:
    params = load_params(project / PARAMS_FILE)
    with MonitorStore.open(pasture_folder(params, project, pasture)) as store:
        return monitor_run(project, pasture, as_of, store).run_steps()


def inbox(project: Path, pasture: str) -> Path:
    folder = project / "data" / "monitor" / pasture / catalog.MONITOR_INBOX
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def test_a_morning_run_takes_new_flights_to_a_forecast_and_a_mission(project):
    drop = inbox(project, "north")
    for day in FLIGHT_DAYS:
        flight_file(drop, day)
    (drop / "2020-06-04.laz").write_bytes(b"LASF" + b"\0" * 300)     # a corrupt upload
    flight_file(drop, FLIGHT_DAYS[1], name="2020-06-05-local.laz", crs=False)  # no CRS
    (drop / "2020-06-05.laz.part").write_bytes(b"still copying")
    report = run_once(project, "north")

    statuses = {row["file"]: row["status"] for row in report["ingested"]}
    assert statuses == {"2020-06-01.laz": "ingested", "2020-06-03.laz": "ingested",
                        "2020-06-06.laz": "ingested", "2020-06-04.laz": "quarantined",
                        "2020-06-05-local.laz": "quarantined"}
    folder = project / "data" / "monitor" / "north"
    assert sorted(p.name for p in drop.iterdir()) == ["2020-06-05.laz.part"]
    assert len(list((folder / "archive").iterdir())) == 3
    reasons = {p.name: p.read_text() for p in (folder / "quarantine").glob("*.reason.txt")}
    assert "LAS header: header size 0" in reasons["2020-06-04.laz.reason.txt"]
    assert "local metres" in reasons["2020-06-05-local.laz.reason.txt"]
    with MonitorStore.open(folder) as store:
        nowcast = store.nowcast()
        last = FLIGHT_DAYS[-1].toordinal()
        assert nowcast.last_day == last
        assert nowcast.first_day == FLIGHT_DAYS[0].toordinal() - (ALPHA - 1)
        # the flight days are the perceived maps fused with the prior: near the true field
        for day in FLIGHT_DAYS:
            error = nowcast.mean_mm[day.toordinal() - nowcast.first_day] - field_on(day)
            assert np.sqrt(np.mean(error**2)) < 8.0
        dates, mean, std, model = store.forecast(AS_OF.isoformat())
    assert dates == ["2020-06-07", "2020-06-08", "2020-06-09"]
    assert mean.shape == (ALPHA, GRID.rows, GRID.cols) and (std > 0).all()
    assert model["uri"] == "models:/pasture-simvp-delta1@champion"
    plan = report["plan"]
    assert plan["days_flown"] == 3 and plan["budget_days"] == 3
    assert plan["status"].startswith("no budget left")       # 3 of 3 days flown
    mission = folder / "missions" / AS_OF.isoformat()
    assert sorted(p.name for p in mission.iterdir()) == [
        "forecast_mean.tif", "forecast_std.tif", "plan.csv", "plan.geojson", "report.md"]
    report_md = (mission / "report.md").read_text()
    assert "| 2020-06-04.laz | 2020-06-04 | quarantined |" in report_md
    assert "no budget left" in report_md


def test_a_plan_within_the_budget_goes_to_wgs84_mission_files(project):
    drop = inbox(project, "east")
    flight_file(drop, FLIGHT_DAYS[0])
    report = run_once(project, "east", as_of=FLIGHT_DAYS[0])
    plan = report["plan"]
    assert plan["status"] == "planned" and plan["days_left"] == 2
    assert 1 <= len(plan["deployment_days"]) <= 2 and plan["picks"] <= 4 * 2
    mission = project / "data" / "monitor" / "east" / "missions" / FLIGHT_DAYS[0].isoformat()
    geojson = json.loads((mission / "plan.geojson").read_text())
    assert len(geojson["features"]) == plan["picks"]
    lon, lat = geojson["features"][0]["geometry"]["coordinates"]
    assert -93.7 < lon < -93.5 and 41.9 < lat < 42.1             # near Ames, Iowa
    table = pd.read_csv(mission / "plan.csv")
    assert set(table["date"]) == set(plan["deployment_days"])
    import rasterio

    with rasterio.open(mission / "forecast_std.tif") as raster:
        assert raster.count == ALPHA and raster.crs.to_epsg() == 32615
    # two robots share each day's 4 picks: a tour of up to 2 a robot, as ground-station files
    tours = json.loads((mission / "tours.json").read_text())
    assert tours["routing"]["picks_planned"] == plan["picks"] == plan["routing"]["picks_planned"]
    assert sorted(pick for tour in tours["tours"] for pick in tour["picks"] + tour["dropped"]) \
        == list(range(plan["picks"]))
    assert max(len(tour["picks"]) for tour in tours["tours"]) == 2
    for tour in tours["tours"]:
        assert tour["duration_s"] <= tour["battery_s"]
        items = json.loads((mission / "missions" / tour["date"] / f"robot{tour['robot']}.plan"
                            ).read_text())["mission"]["items"]
        assert [item["command"] for item in items] == [22] + [16] * len(tour["picks"]) + [20]
        assert (mission / "missions" / tour["date"] / f"robot{tour['robot']}.waypoints"
                ).read_text().startswith("QGC WPL 110\n")
    lines = json.loads((mission / "tours.geojson").read_text())["features"]
    assert len(lines) == len(tours["tours"])
    assert "picks dropped for the batteries" in (mission / "report.md").read_text()


def test_refiled_and_late_flights_are_not_ingested_twice(project):
    drop = inbox(project, "west")
    flight_file(drop, FLIGHT_DAYS[1])
    run_once(project, "west", as_of=FLIGHT_DAYS[1])
    archived = next((project / "data/monitor/west/archive").iterdir())
    shutil.copy(archived, drop / "renamed-copy-2020-06-03.laz")        # the same bytes again
    flight_file(drop, FLIGHT_DAYS[0])                                   # flown before the last
    report = run_once(project, "west", as_of=FLIGHT_DAYS[1])
    statuses = {row["file"]: row["status"] for row in report["ingested"]}
    assert statuses == {"renamed-copy-2020-06-03.laz": "already ingested",
                        "2020-06-01.laz": "quarantined"}
    reason = (project / "data/monitor/west/quarantine/2020-06-01.laz.reason.txt").read_text()
    assert "before the last ingested flight (2020-06-03)" in reason
    with MonitorStore.open(project / "data/monitor/west") as store:
        flights = store.flights()
    assert (flights["status"] == "ingested").sum() == 1 and len(flights) == 2
    assert list(drop.iterdir()) == []


def test_the_same_bytes_twice_in_one_inbox_and_empty_uploads_are_handled_per_file(project):
    """Two copies of a flight and two zero-byte uploads dropped together: one flight ingested,
    its copy archived as seen, the first empty upload (by date, then name) quarantined with its
    reason and the other archived as its copy; the run goes on to its forecast."""
    drop = inbox(project, "east")
    first = flight_file(drop, FLIGHT_DAYS[1])
    shutil.copy(first, drop / "copy-2020-06-03.laz")
    (drop / "2020-06-02.laz").write_bytes(b"")
    (drop / "2020-06-02-again.laz").write_bytes(b"")
    report = run_once(project, "east", as_of=FLIGHT_DAYS[1])
    rows = {row["file"]: row for row in report["ingested"]}
    assert {name: row["status"] for name, row in rows.items()} == {
        "2020-06-02-again.laz": "quarantined", "2020-06-02.laz": "already quarantined",
        first.name: "ingested", "copy-2020-06-03.laz": "already ingested"}
    assert rows["copy-2020-06-03.laz"]["detail"] == f"the same bytes as {first.name}"
    reason = (project / "data/monitor/east/quarantine/2020-06-02-again.laz.reason.txt"
              ).read_text()
    assert reason.startswith("an empty file (0 bytes)")
    assert report["assimilated"] == [FLIGHT_DAYS[1].isoformat()]
    assert list(drop.iterdir()) == []


def test_a_flight_dated_after_the_run_is_held_until_its_day(project):
    """A flight dated after the run's date neither blocks the flights before it nor is lost:
    it stays in the inbox, and the run on its day ingests it."""
    drop = inbox(project, "south")
    later = flight_file(drop, FLIGHT_DAYS[1])
    flight_file(drop, FLIGHT_DAYS[0])
    report = run_once(project, "south", as_of=FLIGHT_DAYS[0])
    rows = {row["file"]: row for row in report["ingested"]}
    assert rows[later.name]["status"] == "held" and "dated after" in rows[later.name]["detail"]
    assert rows[f"{FLIGHT_DAYS[0].isoformat()}.laz"]["status"] == "ingested"
    assert [p.name for p in drop.iterdir()] == [later.name]
    report = run_once(project, "south", as_of=FLIGHT_DAYS[1])
    assert [(row["file"], row["status"]) for row in report["ingested"]] == [
        (later.name, "ingested")]


def test_a_second_run_on_the_same_pasture_is_refused(project):
    folder = project / "data" / "monitor" / "south"
    with MonitorStore.open(folder):
        with pytest.raises(PastureBusy, match="another monitoring run .*pid"):
            with MonitorStore.open(folder):
                pass
    with MonitorStore.open(folder):      # released when the first run ends
        pass


def test_a_registry_without_the_alias_is_a_clear_error(project):
    params = yaml.safe_load((project / PARAMS_FILE).read_text())
    params["monitor"]["alias"] = "production"
    (project / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))
    flight_file(inbox(project, "north"), FLIGHT_DAYS[0])
    with pytest.raises(InputError, match=r"models:/pasture-\*-delta1@production.*no registered "
                       "model of stride 1 has the alias 'production'"):
        run_once(project, "north", as_of=FLIGHT_DAYS[0])


#: Runs the monitor in a fresh process and kills it with SIGKILL where argv[3] says: after a
#: step (`after:<step>`) or inside one (`inside:<name>`: when that method, or the flow's
#: `move_out`, first returns, e.g. a flight's record committed but the file not yet moved out
#: of the inbox).
KILLED_RUN = textwrap.dedent("""
    import datetime, os, signal, sys
    from pathlib import Path
    from flows import monitor
    from adapters.monitor_store import MonitorStore, pasture_folder
    from adapters.params import load_params
    root, pasture, where, as_of = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    kind, name = where.split(":")
    owner = (MonitorStore if name in ("record_flight", "assimilated")
             else monitor if name == "move_out" else monitor.MonitorRun)
    original = getattr(owner, name)
    def killed(*args, **kwargs):
        original(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGKILL)
    setattr(owner, name, killed)
    params = load_params(root / "params.yaml")
    folder = pasture_folder(params, root, pasture)
    with MonitorStore.open(folder) as store:
        monitor.MonitorRun(pasture, datetime.date.fromisoformat(as_of), params, root, store,
                           folder / "inbox", log=lambda _: None).run_steps()
""")
KILL_POINTS = ["inside:record_flight", "inside:move_out", "inside:assimilated",
               "after:ingest", "after:assimilate", "after:forecast", "after:plan", "after:export",
               "after:publish"]


def outcome(project: Path, pasture: str) -> dict[str, object]:
    """The pasture's state and files, as a run leaves them."""
    folder = project / "data" / "monitor" / pasture
    with MonitorStore.open(folder) as store:
        digest = store.digest()
        published = store.publication(AS_OF.isoformat())
    files = sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                   if p.is_file() and p.name not in (".lock",) and "state.sqlite" not in p.name)
    plan = (folder / "missions" / AS_OF.isoformat() / "plan.csv").read_text()
    return {"digest": digest, "files": files, "plan": plan, "published": published is not None}


@pytest.mark.slow
def test_a_run_killed_at_any_step_and_run_again_ends_as_an_uninterrupted_run(project, tmp_path):
    params = yaml.safe_load((project / PARAMS_FILE).read_text())
    params["monitor"]["budget"]["days"] = 5           # leaves days to plan after 3 flights
    (project / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))
    flights = tmp_path / "flights"
    flights.mkdir()
    for day in FLIGHT_DAYS:
        flight_file(flights, day)
    (flights / "2020-06-02.laz").write_bytes(b"not a las file")

    def drop(pasture: str) -> None:
        for path in flights.iterdir():
            shutil.copy(path, inbox(project, pasture) / path.name)

    drop("reference")
    run_once(project, "reference")
    expected = outcome(project, "reference")
    assert "quarantine/2020-06-02.laz" in expected["files"]
    env = dict(os.environ) | {"PYTHONPATH": str(REPO_ROOT)}
    for point in KILL_POINTS:
        pasture = "killed-" + point.split(":")[1].strip("_")
        drop(pasture)
        log = tmp_path / f"{pasture}.log"
        with log.open("w") as output:        # not a pipe: the reader's worker outlives a kill
            killed = subprocess.Popen([sys.executable, "-c", KILLED_RUN, str(project), pasture,
                                       point, AS_OF.isoformat()], cwd=project, env=env,
                                      stdout=output, stderr=output, start_new_session=True)
            code = killed.wait(timeout=300)
        try:
            os.killpg(killed.pid, signal.SIGKILL)     # what the kill left behind
        except ProcessLookupError:
            pass
        assert code == -signal.SIGKILL, (point, log.read_text()[-2000:])
        run_once(project, pasture)
        got = outcome(project, pasture)
        assert got["digest"] == expected["digest"], point
        assert got["files"] == expected["files"], point
        assert got["plan"] == expected["plan"], point
        assert got["published"], point
    import mlflow

    runs = mlflow.search_runs(experiment_names=["pasture-monitor"], output_format="list")
    ours = {"reference", *("killed-" + point.split(":")[1].strip("_") for point in KILL_POINTS)}
    by_pasture = pd.Series([r.data.tags["monitor.pasture"] for r in runs
                            if r.data.tags["monitor.pasture"] in ours]).value_counts()
    assert set(by_pasture.index) == ours                # the store is the module's: its tests'
    assert (by_pasture == 1).all(), by_pasture        # each pasture's run logged once


def wait_for(check, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = check()
        if result:
            return result
        time.sleep(1.0)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@pytest.mark.slow
def test_a_real_prefect_server_serves_the_monitor_on_a_cron_schedule(project, tmp_path,
                                                                   prefect_api):
    import httpx

    flight_file(inbox(project, "north"), FLIGHT_DAYS[0])
    api = prefect_api
    home = tmp_path / "home"
    home.mkdir()
    env = project_environment(REPO_ROOT, home) | {
        "PREFECT_HOME": str(tmp_path / "prefect"), "PREFECT_API_URL": api,
        "MLFLOW_TRACKING_URI": os.environ["MLFLOW_TRACKING_URI"],
        "PASTURE_MLFLOW_ARTIFACT_ROOT": os.environ["PASTURE_MLFLOW_ARTIFACT_ROOT"]}
    served = None
    try:
        served = subprocess.Popen(
            [sys.executable, "-m", "flows.cli", "monitor", "serve", "--pasture", "north",
             "--cron", "0 6 * * *", "--root", str(project)], env=env, cwd=REPO_ROOT,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)

        def deployment() -> dict | None:
            response = httpx.get(f"{api}/deployments/name/pasture-monitor/monitor-north",
                                 timeout=5)
            return response.json() if response.status_code == 200 else None

        found = wait_for(deployment, 120, "the served deployment")
        crons = [entry["schedule"].get("cron") for entry in found["schedules"]]
        assert crons == ["0 6 * * *"] and all(e["active"] for e in found["schedules"])

        def created() -> dict | None:       # a loaded server may answer 5xx at first
            response = httpx.post(f"{api}/deployments/{found['id']}/create_flow_run",
                                  json={"parameters": {"as_of": FLIGHT_DAYS[0].isoformat()}},
                                  timeout=10)
            if response.status_code >= 500:
                return None
            response.raise_for_status()
            return response.json()

        run = wait_for(created, 60, "the flow run to be created")

        def finished() -> dict | None:
            state = httpx.get(f"{api}/flow_runs/{run['id']}", timeout=5).json()["state"]
            return state if state["type"] in ("COMPLETED", "FAILED", "CRASHED") else None

        state = wait_for(finished, 240, "the triggered monitoring run")
        assert state["type"] == "COMPLETED", state
        tasks = httpx.post(f"{api}/task_runs/filter", json={"flow_runs": {"id": {
            "any_": [run["id"]]}}}, timeout=10).json()
        assert sorted(t["name"].split()[0] for t in tasks) == sorted(
            ["ingest", "assimilate", "forecast", "plan", "export", "publish"])
        assert all(t["state"]["type"] == "COMPLETED" for t in tasks)
        artifacts = httpx.post(f"{api}/artifacts/filter", json={"artifacts": {"key": {
            "any_": ["monitor-north"]}}}, timeout=10).json()
        assert artifacts and "## Forecast" in artifacts[0]["data"]
    finally:
        if served is not None:
            os.killpg(served.pid, signal.SIGTERM)
            try:
                served.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(served.pid, signal.SIGKILL)
    with MonitorStore.open(project / "data" / "monitor" / "north") as store:
        assert store.last_flight_date() == FLIGHT_DAYS[0].isoformat()   # the run changed it
        assert store.forecast(FLIGHT_DAYS[0].isoformat()) is not None


def test_the_command_line_says_in_one_line_what_is_missing(project, capsys):
    from flows.cli import main

    params = yaml.safe_load((project / PARAMS_FILE).read_text())
    params["monitor"]["alias"] = "production"
    (project / PARAMS_FILE).write_text(yaml.safe_dump(params, sort_keys=False))
    for argv, expected in (
            (["--pasture", "north"], "no registered model of stride 1 has the alias "
             "'production'"),
            (["--pasture", "../elsewhere"], "'../elsewhere' is not a folder name for a pasture"),
            (["--pasture", "north", "--date", "2020-6-1"], "is not an ISO date")):
        assert main(["monitor", "run", "--root", str(project), *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and expected in err[0], err
    assert not (project / "data" / "monitor" / "north").exists()     # nothing started
