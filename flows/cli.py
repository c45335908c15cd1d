"""The `pasture` command: run or schedule the pipeline flow, show the stage graph, the environment.

    pasture run [--force]            the DVC pipeline as a Prefect flow (temporary local API)
    pasture serve --cron "0 6 * * *" schedule it on a running `prefect server start`
    pasture stages                   the DVC stages in run order, with their upstream stages
    pasture env                      shell exports of the hermetic environment
    pasture profile paper            `dvc exp run -S` arguments of profiles/paper.yaml
    pasture plan --origin 2020-07-01 --days 6 --per-day 16 --out plans/0701
                                     a deployment plan and its forecast maps for a day
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from adapters import environment
from pasture.planning.policies import POLICIES

DEFAULT_API_URL = "http://127.0.0.1:4200/api"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="pasture", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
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
    plan.add_argument("--origin", required=True, help="last input day of the forecast, YYYY-MM-DD")
    plan.add_argument("--days", type=int, required=True, help="deployment days at most (l)")
    plan.add_argument("--per-day", type=int, required=True, help="picks a day at most (l_t)")
    plan.add_argument("--policy", default="intermittent",
                      choices=POLICIES.names())
    plan.add_argument("--w1", type=float, default=None,
                      help="waiting penalty (default: the first plan.paper.w1)")
    plan.add_argument("--team", type=Path, default=None,
                      help="CSV of robots (noise_mm, cost); default: a random team per params")
    plan.add_argument("--out", type=Path, required=True, help="folder for the plan files")
    args = parser.parse_args(argv)

    if args.command == "env":
        sys.stdout.write(environment.shell_exports())
        return 0
    if args.command == "profile":
        from adapters.profiles import set_arguments

        print(" ".join(set_arguments(Path("profiles") / f"{args.name}.yaml")))
        return 0
    if args.command == "plan":
        from pasture.errors import InputError
        from flows.deployment import describe, write_plan
        from adapters.params import ParamsError, load_params

        try:
            params = load_params()
            w1 = args.w1 if args.w1 is not None else params.plan.paper.w1[0]
            table = write_plan(params, args.origin, args.days, args.per_day, args.policy, w1,
                               args.team, args.out)
        except (InputError, ParamsError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(describe(table))
        return 0
    if args.command == "serve":
        # Schedules live in a Prefect server; a temporary per-process API cannot hold them.
        os.environ.setdefault("PREFECT_API_URL", DEFAULT_API_URL)
    from flows.pipeline import execution_order, pipeline, stage_dependencies

    if args.command == "stages":
        dependencies = stage_dependencies(Path(args.root))
        for stage in execution_order(dependencies):
            upstream = ", ".join(dependencies[stage]) or "-"
            print(f"{stage:24s} after: {upstream}")
        return 0
    if args.command == "run":
        pipeline(root=args.root, force=args.force, parallel=args.parallel)
        return 0
    pipeline.serve(name=args.name, cron=args.cron,
                   parameters={"root": str(Path(args.root).resolve())})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
