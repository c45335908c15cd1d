"""What a monitoring run of a pasture tells, read from its state: the markdown report (what
was ingested, the forecast, the plan) and the MLflow run that logs it with its figures."""

from __future__ import annotations

import pandas as pd

from adapters.monitor_store import MonitorStore
from adapters.tracking import configure_tracking


def artifact_key(pasture: str) -> str:
    """The report's Prefect artifact key (lowercase letters, digits and dashes only)."""
    cleaned = "".join(ch if ch.isalnum() else "-" for ch in pasture.lower()).strip("-")
    return f"monitor-{cleaned or 'pasture'}"


def monitor_report(store: MonitorStore, pasture: str, day: str) -> str:
    """The run's report: what was ingested, the forecast, the plan."""
    lines = [f"# Monitoring {pasture}: {day}", "", "## Flights", ""]
    flights = store.flights()
    if flights.empty:
        lines.append("No flights yet.")
    else:
        lines += ["| file | date | status | note |", "|---|---|---|---|"]
        lines += [f"| {r.file} | {r.flight_date or '-'} | {r.status} | {r.reason or ''} |"
                  for r in flights.itertuples()]
    forecast = store.forecast(day)
    lines += ["", "## Forecast", ""]
    if forecast is None:
        lines.append("No forecast (no flights to forecast from).")
    else:
        dates, mean, std, model = forecast
        lines += [f"Model `{model['uri']}` (version {model['version']}).", "",
                  "| date | mean (mm) | spread (mm) |", "|---|---|---|"]
        lines += [f"| {date} | {mean[k].mean():.1f} | {std[k].mean():.1f} |"
                  for k, date in enumerate(dates)]
    planned = store.plan(day)
    lines += ["", "## Plan", ""]
    if planned is None:
        lines.append("No plan.")
    else:
        lines += _plan_lines(*planned)
    return "\n".join(lines) + "\n"


def _plan_lines(summary: dict[str, object], picks: pd.DataFrame) -> list[str]:
    lines = [f"{summary.get('status')}; policy {summary['policy']}; "
             f"{summary['days_flown']} of {summary['budget_days']} deployment days "
             f"flown in the season {summary['season']}."]
    if len(picks):
        flown = pd.Series(0, index=sorted(set(picks["date"])))
        for tour in summary.get("tours", []):
            flown[tour["date"]] += len(tour["picks"])
        per_day = picks.groupby("date").size()
        lines += ["", "| date | picks | flown (battery) |", "|---|---|---|"]
        lines += [f"| {date} | {count} | {flown[date]} |" for date, count in per_day.items()]
        routing = summary.get("routing")
        if routing:
            lines += ["", f"Routing ({routing['router']}): {routing['picks_dropped']} of "
                      f"{routing['picks_planned']} picks dropped for the batteries; "
                      f"{routing['objective']} {routing['utility_planned']:g} planned, "
                      f"{routing['utility_flown']:g} flown."]
    return lines


def log_monitor_run(store: MonitorStore, experiment: str, pasture: str, day: str) -> str:
    """The MLflow run of the pasture and day (in `<experiment>-monitor`), its id: the counts,
    the forecast's model and means, the plan's policy and picks, the report. A run logged
    before a kill, its id not yet stored, is found by its tags instead of logged twice."""
    import mlflow

    configure_tracking(f"{experiment}-monitor")
    tags = {"monitor.pasture": pasture, "monitor.as_of": day}
    found = mlflow.search_runs(filter_string=" and ".join(
        f"tags.`{k}` = '{v}'" for k, v in tags.items()), output_format="list")
    if found:
        return found[0].info.run_id
    forecast, planned, flights = store.forecast(day), store.plan(day), store.flights()
    with mlflow.start_run(run_name=f"monitor {pasture} {day}", tags=tags) as run:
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
        mlflow.log_text(monitor_report(store, pasture, day), "report.md")
        return run.info.run_id
