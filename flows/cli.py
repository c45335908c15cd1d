"""The `pasture` command: run or schedule the pipeline flow, show the stage graph, the environment.

    pasture run [--force]            the DVC pipeline as a Prefect flow (temporary local API)
    pasture serve --cron "0 6 * * *" schedule it on a running `prefect server start`
    pasture stages                   the DVC stages in run order, with their upstream stages
    pasture env                      shell exports of the hermetic environment
    pasture profile paper            `dvc exp run -S` arguments of profiles/paper.yaml
    pasture plan --origin 2020-07-01 --days 6 --per-day 16 --out plans/0701
                                     a deployment plan and its forecast maps for a day
    pasture trials --out trials.parquet
                                     the plan stage's trials as Prefect tasks on params' runner
    pasture monitor run --pasture north [--date 2020-07-01]
                                     one monitoring run: new flights -> forecast -> mission
    pasture monitor serve --pasture north --cron "0 6 * * *"
                                     schedule it on a running `prefect server start`
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import sys
from pathlib import Path
from typing import NoReturn

from adapters import environment
from pasture.errors import InputError
from pasture.registry import POLICIES

DEFAULT_API_URL = "http://127.0.0.1:4200/api"
ISO_DATE = re.compile(r"\d{4}-\d{2}-\d{2}")


class UsageError(Exception):
    """Bad command-line input: shown as one line, exit code 2."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (no usage block, no traceback)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message} (see `{self.prog} --help`)")


def iso_date(text: str) -> str:
    """`text` if it is a real calendar date written YYYY-MM-DD (01/07/2020 is refused: read
    day-first or month-first it is two different days)."""
    try:
        if not ISO_DATE.fullmatch(text):
            raise ValueError
        return datetime.date.fromisoformat(text).isoformat()
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an ISO date; expected YYYY-MM-DD, e.g. 2020-07-01") from None


def require_prefect_server() -> None:
    """Fail in one line, saying how to start one, when no Prefect server answers."""
    import httpx

    url = os.environ["PREFECT_API_URL"].rstrip("/")
    try:
        httpx.get(f"{url}/health", timeout=5.0).raise_for_status()
    except httpx.HTTPError as exc:
        raise UsageError(f"no Prefect server answers at {url} ({type(exc).__name__}); start "
                         "one with `make ui-prefect` (prefect server start --host 127.0.0.1) "
                         "or set PREFECT_API_URL") from None


def main(argv: list[str] | None = None) -> int:
    """The command line; bad input of any kind ends with one line on stderr and exit 2."""
    try:
        return _main(argv)
    except (UsageError, InputError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog="pasture", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True,
                                     parser_class=OneLineParser)
    run = commands.add_parser("run", help="run the pipeline flow once")
    run.add_argument("--force", action="store_true", help="rerun stages that are up to date")
    run.add_argument("--root", default=".", help="the DVC project (default: here)")
    run.add_argument("--parallel", type=int, default=0,
                     help="stages at once (default: half the CPU cores)")
    serve = commands.add_parser("serve", help="serve the flow on a cron schedule")
    serve.add_argument("--cron", default="0 6 * * *", help="cron schedule (default 06:00 daily)")
    serve.add_argument("--root", default=".", help="the DVC project (default: here)")
    serve.add_argument("--name", default="pasture-pipeline-scheduled", help="deployment name")
    stages = commands.add_parser("stages", help="list the DVC stages in run order")
    stages.add_argument("--root", default=".")
    commands.add_parser("env", help="print the hermetic environment as shell exports")
    profile = commands.add_parser("profile", help="print `dvc exp run -S` args of a profile")
    profile.add_argument("name", help="a file profiles/<name>.yaml")
    plan = commands.add_parser("plan", help="write a deployment plan for a forecast")
    plan.add_argument("--origin", required=True, type=iso_date,
                      help="last input day of the forecast, YYYY-MM-DD")
    plan.add_argument("--days", type=int, required=True, help="deployment days at most (l)")
    plan.add_argument("--per-day", type=int, required=True, help="picks a day at most (l_t)")
    plan.add_argument("--policy", default=None, choices=POLICIES.names(),
                      help="default: monitor.policy, the placement the monitoring flow flies "
                           "(the one that measured best: metrics/plan.json captured_share)")
    plan.add_argument("--w1", type=float, default=None,
                      help="waiting penalty (default: the first plan.paper.w1)")
    plan.add_argument("--team", type=Path, default=None,
                      help="CSV of robots (noise_mm, cost; optional picks_per_day, and "
                           "speed_m_s, hover_s, battery_s over params' flight); default: a "
                           "random team per params")
    plan.add_argument("--robots", type=int, default=None,
                      help="size of the random team, its robots sharing each day's picks on "
                           "their tours (default: per-day x days robots, one pick each)")
    plan.add_argument("--out", type=Path, required=True, help="folder for the plan files")
    trials = commands.add_parser("trials", help="the plan stage's trials as a Prefect flow on "
                                 "the runner of params.yaml (runner: kind dask: a Dask cluster)")
    trials.add_argument("--out", type=Path, required=True,
                        help="parquet file for the trial rows (as data/plan/trials.parquet)")
    monitor = commands.add_parser("monitor", help="the monitoring season of one pasture")
    monitor_commands = monitor.add_subparsers(dest="monitor_command", required=True,
                                              parser_class=OneLineParser)
    monitor_run = monitor_commands.add_parser("run", help="one monitoring run now")
    monitor_serve = monitor_commands.add_parser("serve", help="monitoring runs on a schedule")
    for sub in (monitor_run, monitor_serve):
        sub.add_argument("--pasture", required=True, help="the pasture (its folder name)")
        sub.add_argument("--inbox", default=None,
                         help="drop folder of new flights (default: <monitor.folder>/<pasture>/"
                         "inbox)")
        sub.add_argument("--root", default=".", help="the project (default: here)")
    monitor_run.add_argument("--date", type=iso_date, default=None,
                             help="the run's day, YYYY-MM-DD (default: today)")
    monitor_serve.add_argument("--cron", default="0 6 * * *",
                               help="cron schedule (default 06:00 daily)")
    monitor_serve.add_argument("--name", default=None,
                               help="deployment name (default: monitor-<pasture>)")
    args = parser.parse_args(argv)

    if args.command == "env":
        sys.stdout.write(environment.shell_exports())
        return 0
    if args.command == "profile":
        from adapters.profiles import set_arguments

        print(" ".join(set_arguments(Path("profiles") / f"{args.name}.yaml")))
        return 0
    if args.command == "plan":
        from flows.deployment import describe, write_plan
        from adapters.params import ParamsError, load_params

        try:
            params = load_params()
        except ParamsError as exc:
            raise UsageError(str(exc)) from None
        w1 = args.w1 if args.w1 is not None else params.plan.paper.w1[0]
        policy = args.policy or params.monitor.policy
        table = write_plan(params, args.origin, args.days, args.per_day, policy, w1,
                           args.team, args.out, team_size=args.robots)
        print(describe(table))
        return 0
    if args.command == "trials":
        from adapters.params import ParamsError, load_params
        from flows.trials import plan_trials

        try:
            params = load_params()
        except ParamsError as exc:
            raise UsageError(str(exc)) from None
        table = plan_trials(params, args.out)
        print(f"{params.plan.trials} trials ({len(table)} rows) on runner "
              f"{params.runner.kind}: {args.out}")
        return 0
    if args.command == "monitor":
        return _monitor(args)
    if args.command == "serve":
        # Schedules live in a Prefect server; a temporary per-process API cannot hold them.
        os.environ.setdefault("PREFECT_API_URL", DEFAULT_API_URL)
        require_prefect_server()
    from flows.pipeline import execution_order, pipeline, stage_dependencies

    if args.command == "stages":
        dependencies = stage_dependencies(Path(args.root))
        for stage in execution_order(dependencies):
            upstream = ", ".join(dependencies[stage]) or "-"
            print(f"{stage:24s} after: {upstream}")
        return 0
    if args.command == "run":
        if not args.force and not os.environ.get("PREFECT_API_URL"):
            # no server to record a run in: with nothing to do, say so rather than start a
            # temporary Prefect server (about 12 s) for a flow that would skip every stage
            from flows.pipeline import read_pipeline

            dependencies, stale = read_pipeline(Path(args.root).resolve())
            if not stale:
                print(f"pasture run: all {len(dependencies)} stages are up to date: nothing to "
                      "run (set PREFECT_API_URL to record the run in a Prefect server)")
                return 0
        pipeline(root=args.root, force=args.force, parallel=args.parallel)
        return 0
    pipeline.serve(name=args.name, cron=args.cron,
                   parameters={"root": str(Path(args.root).resolve())})
    return 0


def _monitor(args: argparse.Namespace) -> int:
    """`pasture monitor run|serve`: inputs checked here, so a bad one is one line."""
    from adapters.params import ParamsError, load_params
    from adapters.monitor_forecaster import aliased_version
    from adapters.monitor_store import pasture_folder
    from flows.monitor import monitor

    root = Path(args.root).resolve()
    try:
        params = load_params(root / "params.yaml")
    except ParamsError as exc:
        raise UsageError(str(exc)) from None
    pasture_folder(params, root, args.pasture)
    aliased_version(params)                  # no model to forecast with: say so before a run
    parameters = {"pasture": args.pasture, "root": str(root),
                  "inbox": str(Path(args.inbox).resolve()) if args.inbox else None}
    if args.monitor_command == "run":
        report = monitor(as_of=args.date, **parameters)
        print(json.dumps({key: report.get(key) for key in ("ingested", "forecast", "plan")},
                         default=str))
        return 0
    os.environ.setdefault("PREFECT_API_URL", DEFAULT_API_URL)
    require_prefect_server()
    monitor.serve(name=args.name or f"monitor-{args.pasture}", cron=args.cron,
                  parameters=parameters)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
