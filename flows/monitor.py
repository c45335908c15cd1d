"""The monitoring season of one pasture: each run takes the new flights of the pasture's drop
folder to the next forecast and the next deployment plan. `pasture monitor run` runs it once;
`pasture monitor serve --cron` schedules it on a Prefect server.

Steps (each a Prefect task, in order; `STEPS`):
1. `ingest`: every new file of `inbox/` once (by content hash), in flight-date order: read,
   placed on the plot, perceived with the `perceive` stage's domain code and quality gates
   (`adapters.monitor_inbox`), recorded with its heightmap, then moved to `archive/`. A bad
   file (unreadable, not on the plot, another CRS, no date, failing the gates, dated before the
   last ingested flight) goes to `quarantine/` with `<name>.reason.txt` and the run goes on. A
   file already seen (the same bytes under any name, in this inbox too) is archived without a
   second record; an empty one is quarantined. Late flights are refused: the history is
   append-only, so a day once forecast past is never rewritten. A flight dated after the run's
   date stays in the inbox (`held`) for the first run on or after its day.
2. `assimilate`: each new flight into the daily nowcast, the days since the last flight
   forecast by the registered model, the flight's map fused with the day's prior
   (`pasture.monitoring.nowcast`).
3. `forecast`: the horizon after the run date with the model the registry's alias names
   (`models:/pasture-<model>-delta<d>@<monitor.alias>`), its spread calibrated by the version's
   `spread_scale` tag.
4. `plan`: the next deployments under the season's remaining budget (deployment days already
   flown in the season count: `pasture.monitoring.budget`), the policy by name
   (`pasture.planning.deployment`); no budget left: nothing planned.
5. `export`: `missions/<date>/`: plan.csv, plan.geojson (WGS 84, where the CRS is known) or
   plan.local.json, forecast_mean.tif and forecast_std.tif, report.md, and each robot's tour
   of each day (`flight` in params.yaml; the plan step routed them): tours.json and, where the
   CRS is known, the ground-station missions `missions/<date>/robot<r>.plan` and `.waypoints`
   and tours.geojson (`flows.deployment`, as `pasture plan` writes them).
6. `publish`: an MLflow run (once per pasture and date) and, inside a Prefect run, the report
   as a markdown artifact (`adapters.monitor_report`).

Every step commits what it did in one transaction of the pasture's state
(`adapters.monitor_store`) and is computed from the state alone (seeds from the dates), so a run
killed at any point and started again ends in the same state as an uninterrupted one.
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from prefect import flow, get_run_logger, task
from prefect.cache_policies import NO_CACHE

from adapters import catalog
from adapters.georeference import Georeference
from adapters.ground_station import write_tour_files
from adapters.missions import PLAN_COLUMNS, write_plan_files
from adapters.monitor_forecaster import RegisteredForecaster, on_grid, registered_forecaster
from adapters.monitor_inbox import dropped_files, move_out, plot_under, read_flight
from adapters.monitor_report import artifact_key, log_monitor_run, monitor_report
from adapters.monitor_store import (MonitorStore, file_sha256, ordinal_calendar_days,
                                    pasture_folder)
from adapters.params import Params, load_params
from adapters.pointclouds import BoundedReader, flight_date
from adapters.tables import staged_outputs
from adapters.settings.planning import build_objectives
from flows.deployment import fleet_airframes, plan_and_route
from pasture.errors import InputError
from pasture.grid import FieldGrid
from pasture.monitoring.budget import season_budget
from pasture.monitoring.nowcast import assimilate_map, forecast_ahead
from pasture.planning.problem import Budget, Robots, shared_picks
from pasture.planning.routing import Airframe, DayTour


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
            self._forecaster = on_grid(loader(), self.grid)
        return self._forecaster

    # --- 1. ingest ----------------------------------------------------------------------------
    def ingest(self) -> list[dict[str, object]]:
        """New files of the inbox to records (see the module docstring); returns one row per
        file handled."""
        handled, pending = [], []
        for path in dropped_files(self.inbox):
            sha = file_sha256(path)
            known = self.store.flight(sha)
            if known is not None:            # seen before (a re-drop, or a run killed here)
                move_out(self.folder, path, known)
                handled.append({"file": path.name, "status": "already " + known.status,
                                "date": known.flight_date, "detail": known.file})
                continue
            pending.append((flight_date(path), path.name, path, sha))
        pending.sort(key=lambda item: (item[0] or datetime.date.max, item[1]))
        settings = self.params.perceive
        with BoundedReader(settings.read_timeout_s) as reader:
            for day, _, path, sha in pending:
                if day is not None and day > self.as_of:   # not flown yet on the run's date
                    handled.append({"file": path.name, "status": "held", "date": day.isoformat(),
                                    "detail": f"dated after the run's date {self.day}: left "
                                              "in the inbox until a run on or after its day"})
                    self.log(f"{path.name}: dated {day}, after {self.day}: held in the inbox")
                    continue
                earlier = self.store.flight(sha)   # the same bytes twice in this inbox
                if earlier is not None:
                    move_out(self.folder, path, earlier)
                    handled.append({"file": path.name, "status": "already " + earlier.status,
                                    "date": earlier.flight_date,
                                    "detail": f"the same bytes as {earlier.file}"})
                    self.log(f"{path.name}: the same bytes as {earlier.file}, not read again")
                    continue
                record, extras = read_flight(reader, path, sha, day, self.store,
                                             plot_under(self.params.perceive.plot, self.root),
                                             self.grid, settings, self.params.monitor.statistic)
                self.store.record_flight(record, **extras)
                move_out(self.folder, path, record)
                handled.append({"file": path.name, "status": record.status,
                                "date": record.flight_date, "detail": record.reason or ""})
                self.log(f"{path.name}: {record.status}"
                         + (f" ({record.reason})" if record.reason else ""))
        self.report["ingested"] = handled
        return handled

    # --- 2. assimilate ------------------------------------------------------------------------
    def assimilate(self) -> dict[str, object]:
        """Each ingested flight not yet in the nowcast, in date order, one commit each."""
        noise = self.params.monitor.flight_noise_mm
        done = []
        for sha, date, heightmap in self.store.unassimilated():
            forecaster = self.forecaster()
            first_day, mean, std, sources = assimilate_map(
                self.store.nowcast(), datetime.date.fromisoformat(date).toordinal(), heightmap,
                noise, forecaster.stride, forecaster.forecast, ordinal_calendar_days)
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
                                       ordinal_calendar_days)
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
        flights = self.store.flights()
        budget = season_budget(self.as_of, settings.season.start, settings.season.end,
                               settings.budget.days,
                               flights.loc[flights["status"] == "ingested", "flight_date"])
        summary: dict[str, object] = {"season": f"{budget.start} to {budget.end}",
                                      "budget_days": budget.days, "days_flown": budget.flown,
                                      "days_left": max(budget.left, 0),
                                      "policy": settings.policy, "picks": 0}
        picks = pd.DataFrame()
        if stored is None:
            summary["status"] = "no forecast: nothing to plan on"
        elif budget.left <= 0:
            summary["status"] = (f"no budget left: {budget.flown} of {budget.days} deployment "
                                 "days flown this season; nothing planned")
        else:
            dates, mean, std, _ = stored
            inside, days = budget.allowance(self.as_of, dates)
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
        table, tours, routing = plan_and_route(
            self.params.flight, self._fleet(size), (mean, std, dates), robots,
            Budget(per_day, days), self.grid.square_cell_m, settings.policy,
            build_objectives(self.params.plan, self.params.plan.paper.w1[0]),
            np.random.default_rng([settings.seed, self.as_of.toordinal()]),
            "params.yaml monitor")
        return table, {"status": "planned", "picks": int(len(table)), "deployment_days":
                       sorted(set(table["date"])), "horizon_days": len(dates),
                       "days_allowed": days, "routing": routing,
                       "tours": [asdict(tour) for tour in tours]}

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
        write_plan_files(table, folder, {"pasture": self.pasture, "as_of": self.day,
                                         "policy": summary["policy"]},
                         georeference, self.grid, (mean, std, dates),
                         self._tour_writer(summary, table, georeference))
        with staged_outputs() as outputs:
            outputs.path(folder / "report.md").write_text(
                monitor_report(self.store, self.pasture, self.day))
        files = sorted(p.name for p in folder.iterdir())
        self.report["export"] = {"folder": str(folder), "files": files}
        return self.report["export"]

    def _tour_writer(self, summary: dict[str, object], table: pd.DataFrame,
                     georeference: Georeference) -> Callable[[Path], None] | None:
        """What writes the files of the tours the plan step routed (none: no tours)."""
        if not summary.get("tours"):
            return None
        tours = [DayTour(**(t | {"picks": tuple(t["picks"]), "dropped": tuple(t["dropped"])}))
                 for t in summary["tours"]]
        fleet = self._fleet(max(t.robot for t in tours) + 1)
        points = table[["x_m", "y_m"]].to_numpy(np.float64)
        return lambda folder: write_tour_files(folder, tours, points, fleet.__getitem__,
                                               self.params.flight.height_m, georeference,
                                               summary["routing"])

    # --- 6. publish ---------------------------------------------------------------------------
    def publish(self, artifact: bool = True) -> dict[str, object]:
        """The MLflow run of this pasture and date (made once: a rerun finds it) and, inside a
        Prefect run, the report as a markdown artifact."""
        run_id = self.store.publication(self.day)
        if run_id is None:
            run_id = log_monitor_run(self.store, self.params.tracking.experiment, self.pasture,
                                     self.day)
            self.store.published(self.day, run_id)
        if artifact:
            from prefect.artifacts import create_markdown_artifact

            create_markdown_artifact(markdown=monitor_report(self.store, self.pasture, self.day),
                                     key=artifact_key(self.pasture),
                                     description=f"Monitoring run of {self.pasture} on "
                                     f"{self.day}")
        return {"mlflow_run_id": run_id}

    def run_steps(self) -> dict[str, object]:
        """Every step in order, without Prefect (no artifact)."""
        for name in STEPS:
            step = getattr(self, name)
            step(False) if name == "publish" else step()
        return self.report


STEPS = ("ingest", "assimilate", "forecast", "plan", "export", "publish")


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
