"""The DVC pipeline as a Prefect flow: one task per DVC stage, each waiting for its upstream ones.

The stage graph is read from DVC (`dvc.yaml` is the only declaration of the DAG). Each stage's
task is submitted with `wait_for` the tasks of the stages directly upstream of it, so the
flow run's page draws the graph, a stage starts only once its upstream stages have completed,
and a failed stage fails the flow with nothing downstream of it started (stages independent of
it still finish).

DVC is asked once, at the start and in this process, which stages are not up to date
(`Repo.status()` on the same index as the graph, with each params file parsed once: quicker
than a `dvc status --json` process; its keys are the stages' addresses, `train@1-simvp` for a
matrix stage). A stage that is up to date and none of whose upstream stages ran is finished
without starting DVC (its task logs "<stage>: up to date"); any other stage, and every stage
with `force`, runs `dvc repro --single-item <stage>`, so DVC still decides whether it is up to
date, caches its outputs and writes `dvc.lock`. An upstream stage counts as having run unless
it was finished without DVC or DVC reported "didn't change, skipping" for it.

Stages run concurrently, at most `parallel` at a time (default: half the CPU cores, as each
training stage uses two threads); when more are ready than there are free slots, they start in
the order of `execution_order`. DVC releases its repo lock while a stage command runs and
`--wait-for-lock` queues the short locked phases.

Run it with `python -m flows.pipeline` (a temporary local Prefect API is started when none is
configured) or against the UI of `prefect server start`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from uuid import UUID

from prefect import flow, get_run_logger, task
from prefect.context import FlowRunContext, TaskRunContext
from prefect.futures import PrefectFuture, wait


def read_pipeline(root: Path) -> tuple[dict[str, list[str]], set[str]]:
    """The DVC project at `root`: each pipeline stage with the stages directly upstream of it,
    and the stages that are not up to date (what `dvc status` lists), from one index of the
    repo built under its lock (as `dvc status` does)."""
    from dvc.repo import Repo, lock_repo
    from dvc.stage import PipelineStage

    with Repo(str(root)) as repo, lock_repo(repo), _params_files_read_once():
        graph = repo.index.graph          # an edge runs from a stage to one it depends on
        stages = [node for node in graph.nodes if isinstance(node, PipelineStage)]
        names = {stage.addressing: _address(stage, root) for stage in stages}
        dependencies = {
            _address(stage, root): sorted(
                _address(upstream, root) for upstream in graph.successors(stage)
                if isinstance(upstream, PipelineStage)
            )
            for stage in stages
        }
        changed = {names[key] for key in repo.status() if key in names}
    return dependencies, changed


def _address(stage, root: Path) -> str:
    """The stage's address as `dvc repro` in `root` takes it: `train@1-simvp` in `dvc.yaml`,
    `sub/dvc.yaml:name` in another file (DVC's own `addressing` is relative to the process's
    working directory, not to the repo)."""
    relative = os.path.relpath(stage.dvcfile.path, root)
    return stage.name if relative == "dvc.yaml" else f"{relative}:{stage.name}"


@contextmanager
def _params_files_read_once() -> Iterator[None]:
    """DVC parses a params file once per stage that depends on it (17 times `params.yaml`,
    two thirds of `dvc status` here): parse each once, for the `with` block only."""
    import copy

    from dvc.dependency import param

    load_path = getattr(param, "load_path", None)
    if load_path is None:                 # another DVC: its own way
        yield
        return
    parsed: dict[tuple, object] = {}

    def load_once(path, fs, **kwargs):
        key = (path, id(fs), tuple(sorted(kwargs.items())))
        if key not in parsed:
            parsed[key] = load_path(path, fs, **kwargs)
        return copy.deepcopy(parsed[key])

    param.load_path = load_once
    try:
        yield
    finally:
        param.load_path = load_path


def stage_dependencies(root: Path) -> dict[str, list[str]]:
    """Each pipeline stage of the DVC project at `root` and all the stages upstream of it."""
    import networkx as nx
    from dvc.repo import Repo
    from dvc.stage import PipelineStage

    with Repo(str(root)) as repo:
        graph = repo.index.graph
        stages = [node for node in graph.nodes if isinstance(node, PipelineStage)]
        return {
            _address(stage, root): sorted(
                _address(upstream, root)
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


class StageSlots:
    """At most `limit` stages running DVC at once. A free slot goes to the first stage in
    `order` that is ready (its upstream stages finished, itself not started), not to whichever
    thread asks first, so stages start in the same order from run to run."""

    def __init__(self, limit: int, order: list[str], dependencies: dict[str, list[str]]):
        self._free = limit
        self._order = order
        self._dependencies = dependencies
        self._finished: set[str] = set()
        self._gone: set[str] = set()        # started, failed or never to run
        self._condition = threading.Condition()

    def _first_ready(self) -> str | None:
        for stage in self._order:
            if (stage not in self._gone and stage not in self._finished
                    and self._finished.issuperset(self._dependencies[stage])):
                return stage
        return None

    @contextmanager
    def slot(self, stage: str) -> Iterator[None]:
        with self._condition:
            self._condition.wait_for(lambda: self._free > 0 and self._first_ready() == stage)
            self._free -= 1
            self._gone.add(stage)
            self._condition.notify_all()     # the next ready stage may take another slot
        succeeded = False
        try:
            yield
            succeeded = True
        finally:
            with self._condition:
                self._free += 1
                if succeeded:
                    self._finished.add(stage)
                self._condition.notify_all()

    def finish(self, stage: str) -> None:
        """`stage` completed without a slot (it was up to date)."""
        with self._condition:
            self._finished.add(stage)
            self._condition.notify_all()

    def forget(self, stage: str) -> None:
        """`stage`'s task is over however it ended (a failed upstream stage, a crash): a stage
        that did not finish is no longer waited for, and nothing downstream of it is ready."""
        with self._condition:
            self._gone.add(stage)
            self._condition.notify_all()


_SLOTS: dict[UUID, StageSlots] = {}       # by flow run; the tasks run in the flow's process


def _stage_environment() -> dict[str, str]:
    """The flow's environment with this interpreter's bin first, so stages find `python`."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _run_dvc(stage: str, root: str, force: bool) -> bool:
    """`dvc repro --single-item <stage>`, its output forwarded line by line to the run log;
    False where DVC found the stage unchanged and ran nothing."""
    logger = get_run_logger()
    command = [sys.executable, "-m", "dvc", "--wait-for-lock", "repro", "--single-item", stage]
    if force:
        command.append("--force")
    process = subprocess.Popen(
        command, cwd=root, env=_stage_environment(), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
    )
    assert process.stdout is not None
    unchanged = False
    for line in process.stdout:
        if line.strip():
            logger.info("%s", line.rstrip())
            unchanged = unchanged or f"'{stage}' didn't change, skipping" in line
    code = process.wait()
    if code != 0:
        raise RuntimeError(f"DVC stage '{stage}' failed with exit code {code} (see its log)")
    return not unchanged


@task(task_run_name="{stage}")
def reproduce_stage(stage: str, root: str, force: bool = False, up_to_date: bool = False,
                    upstream: dict[str, bool] | None = None) -> bool:
    """Bring `stage` up to date; True where DVC ran it. `up_to_date`: DVC's status at the
    flow's start; `upstream`: whether each stage directly upstream ran (their futures)."""
    context = TaskRunContext.get()
    slots = _SLOTS.get(context.task_run.flow_run_id) if context and context.task_run else None
    ran = [name for name, did_run in (upstream or {}).items() if did_run]
    if up_to_date and not force and not ran:
        get_run_logger().info("%s: up to date", stage)
        if slots is not None:
            slots.finish(stage)
        return False
    if slots is None:
        return _run_dvc(stage, root, force)
    with slots.slot(stage):
        return _run_dvc(stage, root, force)


def default_parallel() -> int:
    return max(1, (os.cpu_count() or 2) // 2)


@flow(name="pasture-pipeline")
def pipeline(root: str = ".", force: bool = False, parallel: int = 0) -> list[str]:
    """Reproduce every stage of the DVC pipeline at `root`, at most `parallel` at once (0: half
    the CPU cores); returns the stages in submission order. A failed stage fails the flow and
    nothing downstream of it starts."""
    logger = get_run_logger()
    root = str(Path(root).resolve())
    dependencies, changed = read_pipeline(Path(root))
    order = execution_order(dependencies)
    limit = parallel or default_parallel()
    logger.info("DVC stages in order: %s (at most %d at once); not up to date: %s",
                ", ".join(order), limit, ", ".join(s for s in order if s in changed) or "none")
    flow_run = FlowRunContext.get().flow_run
    slots = _SLOTS[flow_run.id] = StageSlots(limit, order, dependencies)
    futures: dict[str, PrefectFuture[bool]] = {}
    try:
        for stage in order:
            upstream = {name: futures[name] for name in dependencies[stage]}
            futures[stage] = reproduce_stage.submit(
                stage, root, force, stage not in changed, upstream,
                wait_for=list(upstream.values()),
            )
            futures[stage].add_done_callback(lambda _, stage=stage: slots.forget(stage))
        wait(list(futures.values()))
        for stage in order:
            futures[stage].result()   # raises for the first failed stage, upstream ones first
    finally:
        del _SLOTS[flow_run.id]
    return order


if __name__ == "__main__":
    pipeline()
