"""The pipeline flow when nothing changed, against `dvc status` (the baseline) on one project.

Copies this working tree into a temporary folder, as a clone of it would hold it (the DVC cache
is this repository's, so `dvc checkout` restores the outputs without running a stage, and the
outputs DVC does not cache are copied from here; the copy has its own hermetic state), checks
that `dvc status` finds everything up to date there, starts a Prefect server of its own (as `make ui-prefect`
does) and prints the best seconds over `--repeats` of `dvc status` and of the flow
(`flows.pipeline` of this working tree, each in a new process as `python -m flows.pipeline`),
and their ratio. `--ephemeral` also times one flow run with no Prefect server configured
(Prefect then starts a temporary one, as `pasture run` does). Nothing in this repository is
written but the DVC cache, and only if a stage ran, which the bench reports as an error.
Run: `python bench/pipeline_flow.py [--repeats 3] [--ephemeral] [--project COPY]`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adapters import environment
from timing import best_of

REPO = Path(__file__).resolve().parent.parent  # this working tree, wherever run from


def copy_environment(copy: Path) -> dict[str, str]:
    """This shell's environment with the copy's hermetic settings instead of this repo's."""
    env = {key: value for key, value in os.environ.items()
           if not key.startswith(("PREFECT_", "MLFLOW_", "DVC_", "PASTURE_"))}
    env.update(environment.hermetic_environment(copy))
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    Path(env["SQLITE_TMPDIR"]).mkdir(parents=True, exist_ok=True)  # else SQLite uses /var/tmp
    return env


def up_to_date_copy(folder: Path) -> tuple[Path, dict[str, str]]:
    """This working tree's files (tracked and untracked-not-ignored: what a clone of it would
    hold) in a new git repo under `folder`, its DVC outputs restored from this repository."""
    copy = folder / "pasture"
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard",
                             "-z"], cwd=REPO, check=True, capture_output=True).stdout
    for relative in filter(None, listed.decode().split("\0")):
        if (REPO / relative).is_file():
            (copy / relative).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / relative, copy / relative)
    subprocess.run(["git", "init", "-q"], cwd=copy, check=True)
    env = copy_environment(copy)
    dvc = [sys.executable, "-m", "dvc"]
    for command in (["cache", "dir", "--local", str(REPO / ".dvc" / "cache")],
                    ["config", "--local", "cache.type", "reflink,copy"]):
        subprocess.run(dvc + command, cwd=copy, env=env, check=True)
    subprocess.run(dvc + ["checkout", "-q"], cwd=copy, env=env)  # what is missing: below
    copy_uncached_outputs(copy)
    return copy, env


def require_up_to_date(project: Path, env: dict[str, str]) -> None:
    status = subprocess.run([sys.executable, "-m", "dvc", "status", "--json"], cwd=project,
                            env=env, check=True, capture_output=True, text=True)
    if json.loads(status.stdout) != {}:
        raise SystemExit(f"{project} is not up to date (is this working tree? `dvc status`; "
                         f"or time a project that is with --project): "
                         f"{status.stdout.strip()[:500]}")


def copy_uncached_outputs(copy: Path) -> None:
    """The outputs DVC does not cache (`cache: false`: plots, metrics), copied from here."""
    from dvc.repo import Repo

    with Repo(str(copy)) as repo:
        paths = [Path(out.fs_path).relative_to(copy) for stage in repo.index.stages
                 for out in stage.outs if not out.use_cache]
    for relative in paths:
        source, target = REPO / relative, copy / relative
        if source.is_dir() and not target.exists():
            shutil.copytree(source, target)
        elif source.is_file() and not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def start_prefect_server(folder: Path, env: dict[str, str]) -> tuple[subprocess.Popen, str]:
    import httpx

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    api = f"http://127.0.0.1:{port}/api"
    server = subprocess.Popen(
        [sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1", "--port",
         str(port)], env=env | {"PREFECT_HOME": str(folder / "prefect-server")}, cwd=folder,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 180
    while True:
        try:
            if httpx.get(f"{api}/health", timeout=2).status_code == 200:
                return server, api
        except httpx.HTTPError:
            pass
        if server.poll() is not None or time.monotonic() > deadline:
            os.killpg(server.pid, signal.SIGTERM)
            raise SystemExit("the Prefect server did not start")
        time.sleep(0.5)


def run_flow(copy: Path, env: dict[str, str]) -> None:
    """The flow of this working tree on the copy, in a new process; fails if a stage ran."""
    code = (f"import sys; sys.path.insert(0, {str(REPO)!r}); "
            f"from flows.pipeline import pipeline; pipeline(root={str(copy)!r})")
    result = subprocess.run([sys.executable, "-c", code], cwd=copy, env=env,
                            capture_output=True, text=True)
    output = result.stdout + result.stderr
    if result.returncode != 0 or "Running stage" in output:
        raise SystemExit(f"the flow failed or ran a stage:\n{output[-3000:]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ephemeral", action="store_true")
    parser.add_argument("--project", type=Path, help="an up-to-date copy of this project to "
                        "time instead of a new copy of this working tree (never this one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        if args.project is None:
            copy, env = up_to_date_copy(folder)
        else:
            copy = args.project.resolve()
            if copy == REPO:
                raise SystemExit("--project: a copy, not this working tree")
            env = copy_environment(copy)
        require_up_to_date(copy, env)
        status = [sys.executable, "-m", "dvc", "status"]
        baseline = best_of(args.repeats, lambda: subprocess.run(
            status, cwd=copy, env=env, check=True, capture_output=True))
        server, api = start_prefect_server(folder, env)
        try:
            flow = best_of(args.repeats, lambda: run_flow(copy, env | {"PREFECT_API_URL": api}))
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=60)
        print(f"pipeline_flow: dvc status {baseline:.1f} s, flow up to date {flow:.1f} s "
              f"(a running Prefect server), ratio {flow / baseline:.2f}")
        if args.ephemeral:
            ephemeral = best_of(1, lambda: run_flow(copy, env))
            print(f"pipeline_flow: flow up to date with a temporary Prefect server "
                  f"{ephemeral:.1f} s, ratio {ephemeral / baseline:.2f}")


if __name__ == "__main__":
    main()
