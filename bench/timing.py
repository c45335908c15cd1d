"""What the bench scripts share: a work's best time over repeats (`python bench/<name>.py` puts
this folder first on the import path)."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_of(repeats: int, work: Callable[[], object]) -> float:
    """The fewest seconds `work()` took in `repeats` runs (the least disturbed by the machine)."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        work()
        times.append(time.perf_counter() - started)
    return min(times)
