"""Planning speed on the largest paper instance: 100 x 100 cells x 15 days, 12 days x 64 picks
a day = 768 picks, 768 robots.

Prints seconds for the exact greedy on the `paper` objective (running sums, one vectorised pass
over the 150,000 candidates per pick) and on `variance_reduction` (incremental patches, and
lazy), and as the baseline in the same process the floor of any exact greedy: one argmax pass
over the candidates per pick. Run: `python bench/planning.py`.
"""

from __future__ import annotations

import time

import numpy as np

from pasture.planning.greedy import greedy
from pasture.planning.objectives import PaperObjective, VarianceReduction
from pasture.registry import get_policy
from pasture.planning.problem import Budget, Instance, Robots


def largest_instance(seed: int = 0) -> Instance:
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 3, 100)
    smooth = 1 + 0.5 * np.sin(x)[:, None] * np.cos(2 * x)[None, :]
    variance = np.stack([(5 + t) ** 2 * smooth for t in range(15)]) * rng.uniform(0.9, 1.1,
                                                                                  (15, 100, 100))
    robots = Robots(rng.uniform(2, 8, 768), rng.uniform(0.5, 1.5, 768))
    return Instance(np.full_like(variance, 150.0), variance, robots, Budget(64, 12), 0.1)


PAPER = PaperObjective(w1=5.0, w2=0.1, w3=1.0, distance_floor_m=0.1, variance_scale_mm=10.0)
SUBMODULAR = VarianceReduction(footprint_m=1.0, tau_days=3.0, reference_mm=10.0,
                               emphasis_days=3.0)   # the default params.yaml


def timed(function, *args, **kwargs) -> tuple[float, object]:
    started = time.perf_counter()
    result = function(*args, **kwargs)
    return time.perf_counter() - started, result


def main() -> None:
    instance = largest_instance()
    floor_seconds, _ = timed(lambda: [np.argmax(instance.variance_mm2) for _ in range(768)])
    print(f"baseline: 768 argmax passes over 150,000 candidates: {floor_seconds:.3f} s")
    for name, objective, lazy in (("paper (exact running sums)", PAPER, False),
                                  ("variance_reduction (incremental)", SUBMODULAR, False),
                                  ("variance_reduction (lazy)", SUBMODULAR, True)):
        seconds, result = timed(greedy, instance, objective, lazy=lazy)
        print(f"{name:34s} {len(result.plan)} picks in {seconds:6.2f} s "
              f"(ratio {seconds / floor_seconds:5.1f} to the baseline), value "
              f"{objective.value(instance, result.plan):.1f}")
    for policy in ("heuristic", "random", "lawnmower"):
        seconds, plan = timed(get_policy(policy).plan, instance, PAPER,
                              np.random.default_rng(0))
        print(f"{policy:34s} {len(plan)} picks in {seconds:6.3f} s")


if __name__ == "__main__":
    main()
