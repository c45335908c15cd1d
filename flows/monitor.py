"""The monitoring season of one pasture: each run takes the new flights of the pasture's drop
folder to the next forecast and the next deployment plan. `pasture monitor run` runs it once;
`pasture monitor serve --cron` schedules it on a Prefect server.

Steps (each a Prefect task, in order; `STEPS`):
1. `ingest`: every new file of `inbox/` once (by content hash), in flight-date order: read,
   placed on the plot, perceived with the `perceive` stage's domain code and quality gates,
   recorded with its heightmap, then moved to `archive/`. A bad file (unreadable, not on the
   plot, another CRS, no date, failing the gates, dated before the last ingested flight) goes
   to `quarantine/` with `<name>.reason.txt` and the run goes on. A file already seen (the same
   bytes under any name) is archived without a second record. Late flights are refused: the
   history is append-only, so a day once forecast past is never rewritten.
2. `assimilate`: each new flight into the daily nowcast, the days since the last flight
   forecast by the registered model, the flight's map fused with the day's prior
   (`pasture.monitoring.nowcast`).
3. `forecast`: the horizon after the run date with the model the registry's alias names
   (`models:/pasture-<model>-delta<d>@<monitor.alias>`), its spread calibrated by the version's
   `spread_scale` tag.
4. `plan`: the next deployments under the season's remaining budget (deployment days already
   flown in the season count), the policy by name; no budget left: nothing planned.
5. `export`: `missions/<date>/`: plan.csv, plan.geojson (WGS 84, where the CRS is known) or
   plan.local.json, forecast_mean.tif and forecast_std.tif, report.md, and each robot's tour
   of each day (`flight` in params.yaml; the plan step routed them): tours.json and, where the
   CRS is known, the ground-station missions `missions/<date>/robot<r>.plan` and `.waypoints`
   and tours.geojson (`flows.deployment`, as `pasture plan` writes them).
6. `publish`: an MLflow run (once per pasture and date) and, inside a Prefect run, the report
   as a markdown artifact.

Every step commits what it did in one transaction of the pasture's state
(`adapters.monitor_store`) and is computed from the state alone (seeds from the dates), so a run
killed at any point and started again ends in the same state as an uninterrupted one.
"""

from __future__ import annotations

import datetime
import json
import shutil
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE

from adapters import catalog
from adapters.georeference import Georeference, resolve
from adapters.ground_station import write_tour_files
from adapters.missions import PLAN_COLUMNS, plan_table, write_plan_files
from adapters.monitor_store import FlightRecord, MonitorStore, file_sha256
from adapters.params import Params, PlotParams, load_params
from adapters.pointclouds import SUFFIXES, BoundedReader, flight_date
from adapters.quiet import native_stdout_silenced
from adapters.tables import staged_outputs
from adapters.settings.perception import build_quality_gates
from adapters.settings.planning import build_objectives
from flows.deployment import fleet_airframes, route_plan
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.monitoring.nowcast import (
    BatchForecaster,
    Stride,
    assimilate_map,
    forecast_ahead,
    horizon_budget,
)
from pasture.perception.flight import process_flight
from pasture.perception.processing import PointCloudError
from pasture.registry import get_policy
from pasture.planning.problem import (
    Budget,
    Instance,
    Plan,
    PlanningError,
    Robots,
    shared_picks,
)
from pasture.planning.routing import Airframe, DayTour
from pasture.days import calendar_days

PARTIAL_SUFFIXES = (".part", ".tmp", ".crdownload")   # files still being copied in


@dataclass(frozen=True)
class RegisteredForecaster:
    forecast: BatchForecaster
    stride: Stride
    model: dict[str, str]             # uri, name, version


@dataclass
class MonitorRun:
    """One run of one pasture on `as_of` (the run's day: the horizon starts the day after)."""

    pasture: str
    as_of: datetime.date
    params: Params
    root: Path
    store: MonitorStore
    inbox: Path
    log: Callable[[str], None] = print
    load_forecaster: Callable[[], RegisteredForecaster] | None = None
    _forecaster: RegisteredForecaster | None = field(default=None, init=False)
    report: dict[str, object] = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return self.store.folder

    @property
    def grid(self) -> FieldGrid:
        grid = self.params.synthesize.grid
        return FieldGrid(grid.rows, grid.cols, grid.extent_x_m, grid.extent_y_m)

    @property
    def day(self) -> str:
        return self.as_of.isoformat()

    def forecaster(self) -> RegisteredForecaster:
        if self._forecaster is None:
            loader = self.load_forecaster or (lambda: registered_forecaster(self.params))
            self._forecaster = loader()
            rows, cols = self.grid.shape
            field_shape = self._forecaster.model.get("field")
            if field_shape is not None and field_shape != f"{rows}x{cols}":
                raise InputError(self._forecaster.model["uri"], f"forecasts a {field_shape} "
                                 f"field; this pasture's grid is {rows}x{cols} "
                                 "(synthesize.grid)")
        return self._forecaster

    # --- 1. ingest ----------------------------------------------------------------------------
    def ingest(self) -> list[dict[str, object]]:
        """New files of the inbox to records (see the module docstring); returns one row per
        file handled."""
        self.inbox.mkdir(parents=True, exist_ok=True)
        handled, pending = [], []
        for path in sorted(p for p in self.inbox.iterdir() if p.is_file()):
            if path.name.startswith(".") or path.suffix.lower() in PARTIAL_SUFFIXES:
                continue
            sha = file_sha256(path)
            known = self.store.flight(sha)
            if known is not None:            # seen before (a re-drop, or a run killed here)
                self._move_out(path, known)
                handled.append({"file": path.name, "status": "already " + known.status,
                                "date": known.flight_date, "detail": known.file})
                continue
            pending.append((flight_date(path), path.name, path, sha))
        pending.sort(key=lambda item: (item[0] or datetime.date.max, item[1]))
        settings = self.params.perceive
        with BoundedReader(settings.read_timeout_s) as reader:
            for day, _, path, sha in pending:
                record, extras = self._perceive(reader, path, sha, day)
                self.store.record_flight(record, **extras)
                self._move_out(path, record)
                handled.append({"file": path.name, "status": record.status,
                                "date": record.flight_date, "detail": record.reason or ""})
                self.log(f"{path.name}: {record.status}"
                         + (f" ({record.reason})" if record.reason else ""))
        self.report["ingested"] = handled
        return handled

    def _perceive(self, reader: BoundedReader, path: Path, sha: str,
                  day: datetime.date | None) -> tuple[FlightRecord, dict[str, object]]:
        settings, name = self.params.perceive, path.name
        date = None if day is None else day.isoformat()

        def refuse(reason: str) -> tuple[FlightRecord, dict[str, object]]:
            return FlightRecord(sha, name, date, "quarantined", reason), {}

        if path.suffix.lower() not in SUFFIXES:
            return refuse(f"not a point cloud; expected {', '.join(SUFFIXES)}")
        if day is None:
            return refuse("no flight date: name the file with it (2020-07-01.laz) or set "
                          "the LAS header's creation date")
        last = self.store.last_flight_date()
        if last is not None and date < last:
            return refuse(f"flown {date}, before the last ingested flight ({last}); the "
                          "history is append-only, so late flights are refused")
        try:
            cloud = reader.read(path, settings.max_las_scale_m, settings.max_points)
            placed = resolve(self._plot(), self.grid, cloud.crs_wkt, str(path))
        except InputError as exc:
            return refuse(exc.problem)
        pasture_place = self.store.get_meta("georeference")
        if pasture_place is not None and not placed.same_place(
                Georeference.from_json(pasture_place)):
            first = Georeference.from_json(pasture_place)
            return refuse(f"placed in {placed.crs_name or 'local metres (no CRS)'}, but this "
                          f"pasture's flights are in {first.crs_name or 'local metres'}")
        statistic = self.params.monitor.statistic
        label = "max" if statistic == "max" else f"p{float(statistic):g}"
        try:
            with native_stdout_silenced():
                flight = process_flight(cloud.points, placed.frame, self.grid,
                                        {label: statistic}, build_quality_gates(settings.quality),
                                        fit=settings.fit, crop_margin_m=settings.crop_margin_m,
                                        ground_sigmas=settings.ground_sigmas)
        except PointCloudError as exc:
            return refuse(str(exc))
        if flight.failures and settings.on_bad_flight == "refuse":
            return refuse("failed the quality gates: " + "; ".join(flight.failures))
        quality = json.loads(json.dumps(asdict(flight.quality), default=float))
        return (FlightRecord(sha, name, date, "ingested",
                             "; ".join(flight.failures) or None),
                {"heightmap": flight.maps[label].processed_m * 1000, "statistic": label,
                 "quality": quality, "meta": {"georeference": placed.to_json()}})

    def _plot(self) -> PlotParams:
        """`perceive.plot`, its outline file found from the project root."""
        plot = self.params.perceive.plot
        if plot.outline is not None and not Path(plot.outline).is_absolute():
            return plot.model_copy(update={"outline": str(self.root / plot.outline)})
        return plot

    def _move_out(self, path: Path, record: FlightRecord) -> None:
        """The file into archive/ or quarantine/ (with its reason); a copy already there
        (the same bytes) just leaves the inbox."""
        if record.status == "ingested":
            target = self.folder / catalog.MONITOR_ARCHIVE / f"{record.sha256[:12]}-{record.file}"
        else:
            target = self.folder / catalog.MONITOR_QUARANTINE / record.file
            reason = target.with_name(target.name + ".reason.txt")
            reason.parent.mkdir(parents=True, exist_ok=True)
            reason.write_text(f"{record.reason}\nsha256 {record.sha256}\n")
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.exists() and file_sha256(target) == record.sha256:
            path.unlink()
            return
        if target.exists():                 # another file of that name: keep both
            target = target.with_name(f"{record.sha256[:12]}-{target.name}")
        shutil.move(str(path), target)

    # --- 2. assimilate ------------------------------------------------------------------------
    def assimilate(self) -> dict[str, object]:
        """Each ingested flight not yet in the nowcast, in date order, one commit each."""
        noise = self.params.monitor.flight_noise_mm
        done = []
        for sha, date, heightmap in self.store.unassimilated():
            forecaster = self.forecaster()
            first_day, mean, std, sources = assimilate_map(
                self.store.nowcast(), datetime.date.fromisoformat(date).toordinal(), heightmap,
                noise, forecaster.stride, forecaster.forecast, ordinal_calendar)
            self.store.assimilated(sha, first_day, mean, std, sources)
            done.append(date)
        self.report["assimilated"] = done
        return {"flights": done}

    # --- 3. forecast --------------------------------------------------------------------------
    def forecast(self) -> dict[str, object]:
        """The horizon after `as_of`, from the nowcast (forecast on from its last day)."""
        nowcast = self.store.nowcast()
        if nowcast is None:
            summary = {"status": "no flights ingested yet: nothing to forecast from"}
            self.report["forecast"] = summary
            return summary
        today = self.as_of.toordinal()
        if today < nowcast.last_day:
            raise InputError(str(self.folder), f"the run date {self.day} is before the last "
                             f"ingested flight ({datetime.date.fromordinal(nowcast.last_day)})")
        forecaster = self.forecaster()
        horizon = forecaster.stride.horizon_days
        [(mean, std)] = forecast_ahead([nowcast], today - nowcast.last_day + horizon,
                                       forecaster.stride, forecaster.forecast,
                                       ordinal_calendar)
        mean, std = mean[-horizon:], std[-horizon:]
        dates = [datetime.date.fromordinal(today + k).isoformat()
                 for k in range(1, horizon + 1)]
        self.store.save_forecast(self.day, dates, mean, std, forecaster.model)
        summary = {"status": "forecast", "model": forecaster.model["uri"],
                   "version": forecaster.model["version"], "first": dates[0],
                   "last": dates[-1], "mean_mm": round(float(mean.mean()), 2),
                   "mean_std_mm": round(float(std.mean()), 2),
                   "days_since_flight": today - nowcast.last_day}
        self.report["forecast"] = summary
        return summary

    # --- 4. plan ------------------------------------------------------------------------------
    def plan(self) -> dict[str, object]:
        settings = self.params.monitor
        stored = self.store.forecast(self.day)
        year = self.as_of.year
        start = datetime.date.fromisoformat(f"{year}-{settings.season.start}")
        end = datetime.date.fromisoformat(f"{year}-{settings.season.end}")
        flights = self.store.flights()
        ingested = flights[(flights["status"] == "ingested")
                           & flights["flight_date"].between(start.isoformat(), end.isoformat())]
        used = int(ingested["flight_date"].nunique())
        remaining = settings.budget.days - used
        summary: dict[str, object] = {"season": f"{start} to {end}",
                                      "budget_days": settings.budget.days,
                                      "days_flown": used, "days_left": max(remaining, 0),
                                      "policy": settings.policy, "picks": 0}
        picks = pd.DataFrame()
        if stored is None:
            summary["status"] = "no forecast: nothing to plan on"
        elif remaining <= 0:
            summary["status"] = (f"no budget left: {used} of {settings.budget.days} deployment "
                                 "days flown this season; nothing planned")
        else:
            dates, mean, std, _ = stored
            inside = [k for k, day in enumerate(dates)
                      if start.isoformat() <= day <= end.isoformat()]
            season_left = (end - max(self.as_of, start - datetime.timedelta(days=1))).days
            days = horizon_budget(remaining, len(inside), season_left)
            if days == 0:
                summary["status"] = "outside the season: nothing planned"
            else:
                picks, plan_summary = self._plan_horizon(mean[inside], std[inside],
                                                         [dates[k] for k in inside], days)
                summary |= plan_summary
        self.store.save_plan(self.day, summary, picks)
        self.report["plan"] = summary
        return summary

    def _plan_horizon(self, mean: np.ndarray, std: np.ndarray, dates: list[str],
                      days: int) -> tuple[pd.DataFrame, dict[str, object]]:
        settings = self.params.monitor
        per_day = settings.budget.per_day
        size = settings.robots or per_day
        robots = Robots(np.full(size, settings.robot_noise_mm), np.ones(size),
                        np.full(size, shared_picks(per_day, size)))
        cell_m = self.grid.square_cell_m
        try:
            instance = Instance(mean, std**2, robots, Budget(per_day, days), cell_m)
        except PlanningError as exc:
            raise InputError("params.yaml monitor", str(exc)) from None
        policy = get_policy(settings.policy)
        objectives = build_objectives(self.params.plan, self.params.plan.paper.w1[0])
        rng = np.random.default_rng([settings.seed, self.as_of.toordinal()])
        objective = objectives[policy.objective]
        plan: Plan = policy.plan(instance, objective, rng)
        table = plan_table(plan, mean, std, dates, robots, cell_m)
        tours, routing = route_plan(self.params.flight, self._fleet(size), table, instance, plan,
                                    objective)
        flown = sorted(set(table["date"]))
        return table, {"status": "planned", "picks": int(len(table)), "deployment_days":
                       flown, "horizon_days": len(dates), "days_allowed": days,
                       "routing": routing, "tours": [asdict(tour) for tour in tours]}

    def _fleet(self, robots: int) -> list[Airframe]:
        return fleet_airframes(self.params.flight, None, robots, self._georeference())

    def _georeference(self) -> Georeference:
        return Georeference.from_json(self.store.get_meta("georeference"))

    # --- 5. export ----------------------------------------------------------------------------
    def export(self) -> dict[str, object]:
        stored, planned = self.store.forecast(self.day), self.store.plan(self.day)
        folder = self.folder / catalog.MONITOR_MISSIONS / self.day
        if stored is None or planned is None:
            return {"status": "nothing to export"}
        dates, mean, std, _ = stored
        summary, picks = planned
        georeference = self._georeference()
        table = picks if len(picks) else pd.DataFrame(columns=PLAN_COLUMNS)
        write_tours = None
        if summary.get("tours"):
            tours = [DayTour(**(t | {"picks": tuple(t["picks"]), "dropped": tuple(t["dropped"])}))
                     for t in summary["tours"]]
            fleet = self._fleet(max(t.robot for t in tours) + 1)
            points = table[["x_m", "y_m"]].to_numpy(np.float64)

            def write_tours(out: Path) -> None:
                write_tour_files(out, tours, points, fleet.__getitem__,
                                 self.params.flight.height_m, georeference, summary["routing"])
        write_plan_files(table, folder, {"pasture": self.pasture, "as_of": self.day,
                                         "policy": summary["policy"]},
                         georeference, self.grid, (mean, std, dates), write_tours)
        with staged_outputs() as outputs:
            outputs.path(folder / "report.md").write_text(self.markdown())
        files = sorted(p.name for p in folder.iterdir())
        self.report["export"] = {"folder": str(folder), "files": files}
        return self.report["export"]

    # --- 6. publish ---------------------------------------------------------------------------
    def publish(self, artifact: bool = True) -> dict[str, object]:
        """The MLflow run of this pasture and date (made once: a rerun finds it) and, inside a
        Prefect run, the report as a markdown artifact."""
        run_id = self.store.publication(self.day)
        if run_id is None:
            run_id = self._mlflow_run()
            self.store.published(self.day, run_id)
        if artifact:
            from prefect.artifacts import create_markdown_artifact

            create_markdown_artifact(markdown=self.markdown(), key=artifact_key(self.pasture),
                                     description=f"Monitoring run of {self.pasture} on "
                                     f"{self.day}")
        return {"mlflow_run_id": run_id}

    def _mlflow_run(self) -> str:
        import mlflow

        from adapters.tracking import configure_tracking

        configure_tracking(f"{self.params.tracking.experiment}-monitor")
        tags = {"monitor.pasture": self.pasture, "monitor.as_of": self.day}
        found = mlflow.search_runs(filter_string=" and ".join(
            f"tags.`{k}` = '{v}'" for k, v in tags.items()), output_format="list")
        if found:                           # logged before a kill, not yet recorded
            return found[0].info.run_id
        forecast = self.store.forecast(self.day)
        planned = self.store.plan(self.day)
        flights = self.store.flights()
        with mlflow.start_run(run_name=f"monitor {self.pasture} {self.day}", tags=tags) as run:
            metrics = {"flights_ingested": int((flights["status"] == "ingested").sum()),
                       "flights_quarantined": int((flights["status"] == "quarantined").sum())}
            if forecast is not None:
                metrics |= {"forecast_mean_mm": float(forecast[1].mean()),
                            "forecast_mean_std_mm": float(forecast[2].mean())}
                mlflow.log_params({"model": forecast[3]["uri"],
                                   "model_version": forecast[3]["version"]})
            if planned is not None:
                metrics |= {"picks": float(planned[0]["picks"]),
                            "budget_days_left": float(planned[0]["days_left"])}
                mlflow.log_param("policy", planned[0]["policy"])
            mlflow.log_metrics(metrics)
            mlflow.log_text(self.markdown(), "report.md")
            return run.info.run_id

    def markdown(self) -> str:
        """The run's report: what was ingested, the forecast, the plan."""
        lines = [f"# Monitoring {self.pasture}: {self.day}", "", "## Flights", ""]
        flights = self.store.flights()
        if flights.empty:
            lines.append("No flights yet.")
        else:
            lines += ["| file | date | status | note |", "|---|---|---|---|"]
            lines += [f"| {r.file} | {r.flight_date or '-'} | {r.status} | {r.reason or ''} |"
                      for r in flights.itertuples()]
        forecast = self.store.forecast(self.day)
        lines += ["", "## Forecast", ""]
        if forecast is None:
            lines.append("No forecast (no flights to forecast from).")
        else:
            dates, mean, std, model = forecast
            lines += [f"Model `{model['uri']}` (version {model['version']}).", "",
                      "| date | mean (mm) | spread (mm) |", "|---|---|---|"]
            lines += [f"| {day} | {mean[k].mean():.1f} | {std[k].mean():.1f} |"
                      for k, day in enumerate(dates)]
        planned = self.store.plan(self.day)
        lines += ["", "## Plan", ""]
        if planned is None:
            lines.append("No plan.")
        else:
            summary, picks = planned
            lines.append(f"{summary.get('status')}; policy {summary['policy']}; "
                         f"{summary['days_flown']} of {summary['budget_days']} deployment days "
                         f"flown in the season {summary['season']}.")
            if len(picks):
                flown = pd.Series(0, index=sorted(set(picks["date"])))
                for tour in summary.get("tours", []):
                    flown[tour["date"]] += len(tour["picks"])
                per_day = picks.groupby("date").size()
                lines += ["", "| date | picks | flown (battery) |", "|---|---|---|"]
                lines += [f"| {day} | {count} | {flown[day]} |" for day, count in per_day.items()]
                routing = summary.get("routing")
                if routing:
                    lines += ["", f"Routing ({routing['router']}): {routing['picks_dropped']} of "
                              f"{routing['picks_planned']} picks dropped for the batteries; "
                              f"{routing['objective']} {routing['utility_planned']:g} planned, "
                              f"{routing['utility_flown']:g} flown."]
        return "\n".join(lines) + "\n"

    def run_steps(self) -> dict[str, object]:
        """Every step in order, without Prefect (no artifact)."""
        for name in STEPS:
            step = getattr(self, name)
            step(False) if name == "publish" else step()
        return self.report


STEPS = ("ingest", "assimilate", "forecast", "plan", "export", "publish")


def artifact_key(pasture: str) -> str:
    """Prefect artifact keys allow lowercase letters, digits and dashes."""
    cleaned = "".join(ch if ch.isalnum() else "-" for ch in pasture.lower()).strip("-")
    return f"monitor-{cleaned or 'pasture'}"


def ordinal_calendar(days: np.ndarray) -> np.ndarray:
    """365-day calendar days of proleptic ordinals (`datetime.date.toordinal`)."""
    return calendar_days(pd.to_datetime([datetime.date.fromordinal(int(d)) for d in days]))


def aliased_version(params: Params):
    """The registry's model version of stride `monitor.delta` holding `monitor.alias` (the
    newest where several models do); a clear error naming what was looked for without it."""
    import mlflow

    from adapters.model_registry import registered_name
    from adapters.tracking import configure_tracking

    settings = params.monitor
    configure_tracking(params.tracking.experiment)
    client = mlflow.MlflowClient()
    holders = []
    for model in params.train.models:
        name = registered_name(model, settings.delta)
        try:
            holders.append(client.get_model_version_by_alias(name, settings.alias))
        except mlflow.exceptions.MlflowException:
            continue
    if not holders:
        raise InputError(f"models:/pasture-*-delta{settings.delta}@{settings.alias}",
                         f"no registered model of stride {settings.delta} has the alias "
                         f"{settings.alias!r} (tracking store {mlflow.get_tracking_uri()}); "
                         "`dvc repro evaluate` sets `champion`, or set monitor.alias")
    return max(holders, key=lambda v: int(v.version))


def registered_forecaster(params: Params) -> RegisteredForecaster:
    """The aliased model (`aliased_version`) as a `BatchForecaster` with its version's
    calibrated spread (tag `spread_scale`; uncalibrated where `evaluate` has not scored it)."""
    import mlflow

    settings = params.monitor
    version = aliased_version(params)
    uri = f"models:/{version.name}@{settings.alias}"
    model = mlflow.pyfunc.load_model(uri)
    config = model.unwrap_python_model().config
    scale = np.asarray(json.loads(version.tags.get("spread_scale", "null"))
                       or [1.0] * config["alpha"], np.float64)[:, None, None]
    base_seed = settings.seed

    def forecast(inputs_mm: np.ndarray, days_of_year: np.ndarray) -> tuple[np.ndarray,
                                                                         np.ndarray]:
        seed = base_seed + int(np.asarray(days_of_year)[:, 0].sum())    # from the dates only
        out = model.predict({"heights_mm": np.asarray(inputs_mm, np.float64),
                             "days_of_year": np.asarray(days_of_year, np.int64)},
                            params={"samples": settings.mc_samples,
                                    "chunk": settings.mc_samples, "seed": seed})
        return out["mean_mm"], out["std_mm"] * scale

    return RegisteredForecaster(forecast, Stride(config["alpha"], config["delta"]),
                                {"uri": uri, "name": version.name, "version": version.version,
                                 "field": f"{config['rows']}x{config['cols']}"})


def pasture_folder(params: Params, root: Path, pasture: str) -> Path:
    if not pasture or any(ch in pasture for ch in "/\\") or pasture.startswith("."):
        raise InputError("--pasture", f"{pasture!r} is not a folder name for a pasture")
    return root / params.monitor.folder / pasture


# --- the Prefect flow -------------------------------------------------------------------------
RETRIES = {"assimilate": 2, "forecast": 2, "export": 1, "publish": 2}   # where a retry can help:
# the registry or the tracking store busy, a full disk freed; perceiving a file never changes


def transient(task, task_run, state) -> bool:
    """Retry a failed step unless the input was at fault (a retry would fail alike)."""
    try:
        state.result()
    except InputError:
        return False
    except Exception:
        return True
    return True


@task(cache_policy=NO_CACHE, retry_delay_seconds=5, retry_condition_fn=transient)
def run_step(run: MonitorRun, name: str) -> object:
    step = getattr(run, name)
    return step(True) if name == "publish" else step()


@flow(name="pasture-monitor")
def monitor(pasture: str, as_of: str | None = None, inbox: str | None = None,
            root: str = ".") -> dict[str, object]:
    """One monitoring run of `pasture` on `as_of` (default today): see flows/monitor.py."""
    logger = get_run_logger()
    base = Path(root).resolve()
    params = load_params(base / catalog.PARAMS_FILE)
    day = datetime.date.fromisoformat(as_of) if as_of else datetime.date.today()
    folder = pasture_folder(params, base, pasture)
    with MonitorStore.open(folder) as store:
        run = MonitorRun(pasture, day, params, base, store,
                         Path(inbox) if inbox else folder / catalog.MONITOR_INBOX,
                         log=logger.info)
        for name in STEPS:
            step = run_step.with_options(name=name, task_run_name=f"{name} {day}",
                                         retries=RETRIES.get(name, 0))
            result = step(run, name)
            logger.info("%s: %s", name, json.dumps(result, default=str)[:2000])
        return run.report
