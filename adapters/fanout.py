"""Map a function over items, past one process: the fan-out of Monte Carlo trials.

`map_items` runs in this process with one worker, on a local process pool with more, or on
any `concurrent.futures.Executor` given to it (a Dask `Client.get_executor()` spreads the
items over a cluster). The function and items must pickle: a module-level function and plain
data. A Prefect task-runner variant for flows is `flows.fanout.map_on_task_runner`.
`stream_items` yields the results in order as they come, for results too large to hold all at
once (a test year of whole-field forecasts); `submit_items` hands every item to the workers at
once, so they work while this process does something else.
"""

from __future__ import annotations

import multiprocessing
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import TypeVar

Item = TypeVar("Item")
Result = TypeVar("Result")


def map_items(function: Callable[[Item], Result], items: Iterable[Item], workers: int = 1,
              executor: Executor | None = None,
              done: Callable[[], None] | None = None, spawn: bool = False,
              cost: Callable[[Item], float] | None = None) -> list[Result]:
    """`function(item)` for every item, in the items' order; `done()` after each result
    (in order), e.g. a progress line. `spawn`: the local pool starts fresh interpreters rather
    than forking this one, where this process has started native thread pools (open3d's ray
    casting) that a forked worker would inherit locked and hang on. `cost`: an item's expected
    work; on a pool the dearest go out first (longest-processing-time order), so the last
    worker left is not the one that drew the largest item late."""
    items = list(items)
    order = list(range(len(items)))
    if cost is not None and (executor is not None or workers > 1):
        order.sort(key=lambda position: -cost(items[position]))

    def reported(results: Iterable[Result]) -> list[Result]:
        collected: list[Result | None] = [None] * len(items)
        for position, result in zip(order, results, strict=True):
            collected[position] = result
            if done is not None:
                done()
        return collected  # type: ignore[return-value]

    queued = [items[position] for position in order]
    if executor is not None:
        return reported(executor.map(function, queued))
    if workers <= 1:
        return reported(function(item) for item in queued)
    context = multiprocessing.get_context("spawn") if spawn else None
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return reported(pool.map(function, queued))


def stream_items(function: Callable[[Item], Result], items: Iterable[Item],
                 executor: Executor | None, ahead: int) -> Iterator[Result]:
    """`function(item)` for every item, yielded in the items' order: in this process without an
    `executor`, else with at most `ahead` items submitted and not yet yielded, so memory holds
    a few results however many items there are."""
    if executor is None:
        yield from (function(item) for item in items)
        return
    if ahead < 1:
        raise ValueError(f"ahead must be >= 1, got {ahead}")
    pending: deque = deque()
    for item in items:
        pending.append(executor.submit(function, item))
        if len(pending) >= ahead:
            yield pending.popleft().result()
    while pending:
        yield pending.popleft().result()


def submit_items(function: Callable[[Item], Result], items: Iterable[Item],
                 executor: Executor | None) -> Iterator[Result]:
    """Every item submitted to `executor` now, the results yielded in order when asked for;
    without an executor they are computed in this process when asked for."""
    if executor is None:
        return (function(item) for item in items)
    futures = [executor.submit(function, item) for item in items]
    return (future.result() for future in futures)
