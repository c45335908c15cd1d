"""The DVC pipeline as a Prefect flow: one task per DVC stage, in the order DVC itself reports.

The stage graph is read from DVC (`dvc.yaml` is the only declaration of the DAG); each task runs
`dvc repro --single-item <stage>`, so DVC still decides whether a stage is up to date, caches
its outputs and writes `dvc.lock`. Independent stages run concurrently, at most `parallel` at a
time (default: half the CPU cores, as each training stage uses two threads): DVC releases its
repo lock while a stage command runs and `--wait-for-lock` queues the short locked phases.

Run it with `python -m flows.pipeline` (a temporary local Prefect API is started when none is
configured) or against the UI of `prefect server start`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from prefect import flow, get_run_logger, task


def stage_dependencies(root: Path) -> dict[str, list[str]]:
    """Each pipeline stage of the DVC project at `root` and the stages upstream of it."""
    import networkx as nx
    from dvc.repo import Repo
    from dvc.stage import PipelineStage

    with Repo(str(root)) as repo:
        graph = repo.index.graph
        stages = [node for node in graph.nodes if isinstance(node, PipelineStage)]
        return {
            stage.addressing: sorted(
                upstream.addressing
                for upstream in nx.descendants(graph, stage)
                if isinstance(upstream, PipelineStage)
            )
            for stage in stages
        }


def execution_order(dependencies: dict[str, list[str]]) -> list[str]:
    """A deterministic topological order (alphabetical among stages that are ready together)."""
    remaining = {stage: set(upstream) for stage, upstream in dependencies.items()}
    order: list[str] = []
    while remaining:
        ready = sorted(stage for stage, upstream in remaining.items() if not upstream)
        if not ready:
            raise ValueError(f"the stage graph has a cycle among {sorted(remaining)}")
        for stage in ready:
            order.append(stage)
            del remaining[stage]
        for upstream in remaining.values():
            upstream.difference_update(ready)
    return order


def _stage_environment() -> dict[str, str]:
    """The flow's environment with this interpreter's bin first, so stages find `python`."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@task(task_run_name="{stage}")
def reproduce_stage(stage: str, root: str, force: bool = False) -> str:
    """`dvc repro --single-item <stage>`, its output forwarded line by line to the run log."""
    logger = get_run_logger()
    command = [sys.executable, "-m", "dvc", "--wait-for-lock", "repro", "--single-item", stage]
    if force:
        command.append("--force")
    process = subprocess.Popen(
        command, cwd=root, env=_stage_environment(), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )
    assert process.stdout is not None
    for line in process.stdout:
        if line.strip():
            logger.info("%s", line.rstrip())
    code = process.wait()
    if code != 0:
        raise RuntimeError(f"DVC stage '{stage}' failed with exit code {code} (see its log)")
    return stage


def default_parallel() -> int:
    return max(1, (os.cpu_count() or 2) // 2)


@flow(name="pasture-pipeline")
def pipeline(root: str = ".", force: bool = False, parallel: int = 0) -> list[str]:
    """Reproduce every stage of the DVC pipeline at `root`, at most `parallel` at once (0: half
    the CPU cores); returns the stages in run order. A failed stage fails the flow and nothing
    downstream of it starts."""
    logger = get_run_logger()
    root = str(Path(root).resolve())
    dependencies = stage_dependencies(Path(root))
    order = execution_order(dependencies)
    limit = parallel or default_parallel()
    logger.info("DVC stages in order: %s (at most %d at once)", ", ".join(order), limit)
    pending, running, finished = list(order), {}, set()
    while pending or running:
        for stage in [s for s in pending if set(dependencies[s]) <= finished]:
            if len(running) >= limit:
                break
            running[stage] = reproduce_stage.submit(stage, root, force)
            pending.remove(stage)
        done = [stage for stage, future in running.items() if future.state.is_final()]
        for stage in done:
            running.pop(stage).result()  # raises if the stage failed
            finished.add(stage)
        if not done:
            time.sleep(0.2)
    return order


if __name__ == "__main__":
    pipeline()
