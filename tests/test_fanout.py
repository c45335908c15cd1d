"""The fan-out: a function mapped over items in order, in-process, on a process pool, on any
executor, and as Prefect tasks on a Prefect task runner."""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from adapters.fanout import map_items, stream_items, submit_items
from tests.conftest import REPO_ROOT, project_environment


def square_and_pid(item: int) -> tuple[int, int]:
    return item * item, os.getpid()


def test_map_items_keeps_the_order_in_process_and_on_a_pool():
    serial = map_items(square_and_pid, range(6))
    assert [value for value, _ in serial] == [0, 1, 4, 9, 16, 25]
    assert {pid for _, pid in serial} == {os.getpid()}
    pooled = map_items(square_and_pid, range(6), workers=2)
    assert [value for value, _ in pooled] == [0, 1, 4, 9, 16, 25]
    assert os.getpid() not in {pid for _, pid in pooled}


def test_map_items_runs_on_any_executor():
    with ThreadPoolExecutor(2) as executor:
        assert [v for v, _ in map_items(square_and_pid, [3, 1], executor=executor)] == [9, 1]


def test_map_items_sends_the_dearest_items_first_and_returns_them_in_order():
    sent: list[int] = []

    def record(item: int) -> int:
        sent.append(item)
        return item * 10

    with ThreadPoolExecutor(1) as executor:          # one worker: it runs them as sent
        results = map_items(record, [2, 7, 1, 5], executor=executor, cost=float)
    assert sent == [7, 5, 2, 1]
    assert results == [20, 70, 10, 50]
    sent.clear()
    assert map_items(record, [2, 7, 1], cost=float) == [20, 70, 10]   # in-process: as given
    assert sent == [2, 7, 1]


@pytest.mark.slow
def test_map_on_task_runner_runs_one_prefect_task_per_item(tmp_path, prefect_api):
    env = project_environment(REPO_ROOT, tmp_path / "home")
    (tmp_path / "home").mkdir()
    env |= {"PREFECT_HOME": str(tmp_path / "prefect"), "PREFECT_API_URL": prefect_api}
    code = ("from prefect.task_runners import ThreadPoolTaskRunner;"
            "from flows.fanout import map_on_task_runner;"
            "from tests.test_fanout import square_and_pid;"
            "print('RESULT', [v for v, _ in map_on_task_runner(square_and_pid, [1, 2, 3],"
            " ThreadPoolTaskRunner(max_workers=2))])")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "RESULT [1, 4, 9]" in result.stdout
    assert "square_and_pid" in result.stdout + result.stderr   # the tasks' run names


def test_stream_items_yields_in_order_with_few_items_in_flight():
    in_flight, most = 0, 0

    def track(item: int) -> int:
        nonlocal in_flight, most
        in_flight += 1
        most = max(most, in_flight)
        return item * item

    def consumed(results):
        nonlocal in_flight
        for value in results:
            in_flight -= 1
            yield value

    with ThreadPoolExecutor(1) as executor:        # one worker runs them in submission order
        assert list(consumed(stream_items(track, range(10), executor, ahead=3))) == [
            k * k for k in range(10)]
    assert most <= 3
    assert list(stream_items(square_and_pid, [2, 3], None, ahead=1)) == [
        (4, os.getpid()), (9, os.getpid())]
    with pytest.raises(ValueError, match="ahead must be >= 1"):
        list(stream_items(track, [1], executor=ThreadPoolExecutor(1), ahead=0))


def test_submit_items_hands_every_item_out_at_once_and_yields_in_order():
    started: list[int] = []

    def record(item: int) -> int:
        started.append(item)
        return -item

    with ThreadPoolExecutor(2) as executor:
        results = submit_items(record, [3, 1, 2], executor)
        executor.shutdown(wait=True)             # the work is done before anything is asked
        assert sorted(started) == [1, 2, 3]
        assert list(results) == [-3, -1, -2]
    started.clear()
    lazy = submit_items(record, [5, 6], None)     # in this process: only when asked
    assert started == []
    assert list(lazy) == [-5, -6] and started == [5, 6]
